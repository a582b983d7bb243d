# modalab in containers, the whole lab (docs/deploy.md): two redundant Discovery Servers,
# two stands each with its ingest shard (partitions stand1, stand2, a store volume each),
# every analysis service twice (partition lab: the instances share the requests, each
# served once, and take over from one that dies), and an acquisition client per stand
# streaming 30 s of the simulated lumped3 rig.
#
#   docker compose -f deploy/compose.yml up --build        (Ctrl-C stops it)
#   docker compose -f deploy/compose.yml run --rm modalab runs --all
#   docker compose -f deploy/compose.yml run --rm modalab fit run:stand1-demo --method ssi
#   docker compose -f deploy/compose.yml run --rm modalab status
#   docker compose -f deploy/compose.yml run --rm -v "$PWD:/out" modalab \
#       export stand2-demo --format csv -o /out/stand2-demo.csv
#   docker compose -f deploy/compose.yml down               (add -v to delete the stores)
#
# A bridge network carries no multicast between containers, so no participant uses
# Simple discovery: each is a CLIENT of both servers (profile
# deploy/qos/modalab-discovery-client.xml, UDPv4 only), which it names by the fixed
# addresses 172.28.77.10 and .11:11811 given here: change the subnet, the addresses and
# the profile together. Either server alone keeps the lab discovering.

name: modalab

x-modalab-env: &modalab-env
  MODALAB_QOS: /usr/local/share/modalab/qos/modalab-discovery-client.xml
  MODALAB_DOMAIN: "${MODALAB_DOMAIN:-0}"

x-modalab-image: &modalab-image
  image: modalab:${MODALAB_TAG:-latest}
  build:
    context: ..
    dockerfile: deploy/docker/Dockerfile
  # A minimal init as PID 1 forwards the stop signal and reaps children.
  init: true

x-discovery: &discovery
  <<: *modalab-image
  # SIGINT is its clean shutdown; SIGTERM kills it without one.
  stop_signal: SIGINT
  restart: unless-stopped

# An ingest shard: healthy once the service answers a client through the servers.
x-ingest: &ingest
  <<: *modalab-image
  command: ["modalab-ingestd", "--store", "/var/lib/modalab/modalab.db"]
  depends_on:
    discovery: {condition: service_started}
    discovery-2: {condition: service_started}
  healthcheck:
    test: ["CMD", "modalab", "runs", "--timeout", "5"]
    interval: 5s
    timeout: 10s
    start_period: 10s
    retries: 3
  restart: unless-stopped
  stop_grace_period: 20s
  networks: [modalab]

# An analysis service instance in partition lab: healthy once its status (published when
# it is ready) is seen over DDS from its own container. All of them share one results
# store (volume `results`, as `modalab up` shares one file): result ids are unique across
# the instances, and `modalab reduce fit:ID` finds a fit whichever modald stored it.
x-analysis: &analysis
  <<: *modalab-image
  volumes: ["results:/var/lib/modalab"]
  environment:
    <<: *modalab-env
    MODALAB_PARTITION: lab
  depends_on:
    discovery: {condition: service_started}
    discovery-2: {condition: service_started}
  healthcheck:
    test: ["CMD-SHELL", "modalab status --json --wait 3 | tr -d ' ' | grep -q \"\\\"host\\\":\\\"$$(hostname)\\\"\""]
    interval: 10s
    timeout: 10s
    start_period: 10s
    retries: 3
  restart: unless-stopped
  stop_grace_period: 20s
  networks: [modalab]

x-acquire: &acquire
  <<: *modalab-image
  # Exits 0 once its shard has stored every block (5 if none is acknowledged in 60 s).
  restart: "no"
  networks: [modalab]

services:
  discovery:
    <<: *discovery
    command: ["fast-discovery-server", "-i", "0", "-l", "172.28.77.10", "-p", "11811",
              "-x", "modalab_discovery_server@/usr/local/share/modalab/qos/modalab-discovery-client.xml"]
    networks:
      modalab:
        ipv4_address: 172.28.77.10
  discovery-2:
    <<: *discovery
    command: ["fast-discovery-server", "-i", "1", "-l", "172.28.77.11", "-p", "11811",
              "-x", "modalab_discovery_server@/usr/local/share/modalab/qos/modalab-discovery-client.xml"]
    networks:
      modalab:
        ipv4_address: 172.28.77.11

  ingestd-stand1:
    <<: *ingest
    hostname: ingestd-stand1
    environment:
      <<: *modalab-env
      MODALAB_PARTITION: stand1
    volumes: ["store-stand1:/var/lib/modalab"]
  ingestd-stand2:
    <<: *ingest
    hostname: ingestd-stand2
    environment:
      <<: *modalab-env
      MODALAB_PARTITION: stand2
    volumes: ["store-stand2:/var/lib/modalab"]

  modald-1: {<<: *analysis, hostname: modald-1, command: ["modalab-modald"]}
  modald-2: {<<: *analysis, hostname: modald-2, command: ["modalab-modald"]}
  synthd-1: {<<: *analysis, hostname: synthd-1, command: ["modalab-synthd"]}
  synthd-2: {<<: *analysis, hostname: synthd-2, command: ["modalab-synthd"]}
  reduced-1: {<<: *analysis, hostname: reduced-1, command: ["modalab-reduced"]}
  reduced-2: {<<: *analysis, hostname: reduced-2, command: ["modalab-reduced"]}
  servod-1: {<<: *analysis, hostname: servod-1, command: ["modalab-servod"]}
  servod-2: {<<: *analysis, hostname: servod-2, command: ["modalab-servod"]}

  acquire-stand1:
    <<: *acquire
    hostname: rig-stand1
    command: ["modalab-acquire", "simulate", "lumped3", "--run", "stand1-demo",
              "--seconds", "30", "--fs", "2048", "--realtime", "--timeout", "60"]
    environment:
      <<: *modalab-env
      MODALAB_PARTITION: stand1
    depends_on:
      ingestd-stand1: {condition: service_healthy}
  acquire-stand2:
    <<: *acquire
    hostname: rig-stand2
    command: ["modalab-acquire", "simulate", "lumped3", "--run", "stand2-demo",
              "--seconds", "30", "--fs", "2048", "--realtime", "--timeout", "60"]
    environment:
      <<: *modalab-env
      MODALAB_PARTITION: stand2
    depends_on:
      ingestd-stand2: {condition: service_healthy}

  # The lab CLI, in partition lab (the analysis services'); runs are found on any shard.
  modalab:
    <<: *modalab-image
    entrypoint: ["modalab"]
    command: ["status"]
    environment:
      <<: *modalab-env
      MODALAB_PARTITION: lab
    profiles: [tools]
    networks: [modalab]

networks:
  modalab:
    driver: bridge
    ipam:
      config:
        - subnet: 172.28.77.0/24
          # Dynamic addresses from the upper half only, so no container can take the
          # discovery servers' fixed 172.28.77.10 and .11 before they start.
          ip_range: 172.28.77.128/25
          gateway: 172.28.77.1

volumes:
  store-stand1:
  store-stand2:
  results:
