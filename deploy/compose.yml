# modalab in containers: a Discovery Server, the ingest service with its store on a
# named volume, and an acquisition client streaming 30 s of the simulated lumped3 rig
# (docs/deploy.md).
#
#   docker compose -f deploy/compose.yml up --build        (Ctrl-C stops it)
#   docker compose -f deploy/compose.yml run --rm modalab runs
#   docker compose -f deploy/compose.yml run --rm -v "$PWD:/out" modalab \
#       export compose-demo --format csv -o /out/compose-demo.csv
#   docker compose -f deploy/compose.yml down               (add -v to delete the store)
#
# A bridge network carries no multicast between containers, so no participant uses
# Simple discovery: each is a CLIENT of the `discovery` server (profile
# deploy/qos/modalab-discovery-client.xml, UDPv4 only). That profile names the server
# by the fixed address 172.28.77.10:11811 given here: change the subnet, the address
# and the profile together.

name: modalab

x-modalab-env: &modalab-env
  MODALAB_QOS: /usr/local/share/modalab/qos/modalab-discovery-client.xml
  MODALAB_DOMAIN: "${MODALAB_DOMAIN:-0}"
  MODALAB_PARTITION: "${MODALAB_PARTITION:-}"

x-modalab-image: &modalab-image
  image: modalab:${MODALAB_TAG:-latest}
  build:
    context: ..
    dockerfile: deploy/docker/Dockerfile
  # A minimal init as PID 1 forwards the stop signal and reaps children.
  init: true

services:
  discovery:
    <<: *modalab-image
    command: ["fast-discovery-server", "-i", "0", "-l", "172.28.77.10", "-p", "11811",
              "-x", "modalab_discovery_server@/usr/local/share/modalab/qos/modalab-discovery-client.xml"]
    # SIGINT is its clean shutdown; SIGTERM kills it without one.
    stop_signal: SIGINT
    restart: unless-stopped
    networks:
      modalab:
        ipv4_address: 172.28.77.10

  ingestd:
    <<: *modalab-image
    hostname: ingestd
    command: ["modalab-ingestd", "--store", "/var/lib/modalab/modalab.db"]
    environment: *modalab-env
    volumes:
      - modalab-store:/var/lib/modalab
    depends_on:
      discovery:
        condition: service_started
    # Healthy once the service answers a client through the Discovery Server.
    healthcheck:
      test: ["CMD", "modalab", "runs", "--timeout", "5"]
      interval: 5s
      timeout: 10s
      start_period: 10s
      retries: 3
    restart: unless-stopped
    stop_grace_period: 20s
    networks: [modalab]

  acquire:
    <<: *modalab-image
    hostname: rig1
    command: ["modalab-acquire", "simulate", "lumped3", "--run", "compose-demo",
              "--seconds", "30", "--fs", "2048", "--realtime", "--timeout", "60"]
    environment: *modalab-env
    depends_on:
      ingestd:
        condition: service_healthy
    # Exits 0 once ingestd has stored every block (5 if none is acknowledged in 60 s).
    restart: "no"
    networks: [modalab]

  # The lab CLI on the same network, for `docker compose run --rm modalab ...`.
  modalab:
    <<: *modalab-image
    entrypoint: ["modalab"]
    command: ["status"]
    environment: *modalab-env
    profiles: [tools]
    networks: [modalab]

networks:
  modalab:
    driver: bridge
    ipam:
      config:
        - subnet: 172.28.77.0/24
          # Dynamic addresses from the upper half only, so no container can take the
          # discovery server's fixed 172.28.77.10 before it starts.
          ip_range: 172.28.77.128/25
          gateway: 172.28.77.1

volumes:
  modalab-store:
