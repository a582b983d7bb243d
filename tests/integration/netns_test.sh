#!/usr/bin/env bash
# Two "hosts" on one machine: network namespaces A (10.77.0.1/24) and B (10.77.0.2/24)
# joined by a veth pair, each with only lo and its veth end. A runs the Fast DDS Discovery
# Server and modalab-ingestd; B runs `modalab-acquire simulate lumped3 --run ns1 --seconds 2`,
# then `modalab runs --json` and `modalab export`. Every participant is a CLIENT of the
# server at 10.77.0.1 over UDPv4 only (deploy/qos/modalab-discovery-client.xml with that
# address put in), as in deploy/compose.yml. Checks the run and the exported CSV (4 channels
# x 4096 samples) and that the samples crossed the veth link both ways (into the store,
# back out to the export): no shared memory, although both namespaces share /dev/shm.
#
# usage: netns_test.sh INGESTD ACQUIRE MODALAB QOS_DIR
# Exit 0 pass, 1 fail, 2 usage, 77 skipped (creating network namespaces or a veth pair is
# not permitted here: not root, or a container without CAP_NET_ADMIN/CAP_SYS_ADMIN).
# Domain 52, its own partition, namespaces, store and temporary directory; the processes
# and namespaces it creates are removed on every exit path.
# MODALAB_TEST_KEEP=1 keeps the temporary directory (logs, store, profile, CSV).
set -euo pipefail

if [ $# -ne 4 ]; then
  echo "usage: $0 MODALAB-INGESTD MODALAB-ACQUIRE MODALAB QOS_DIR" >&2
  exit 2
fi
INGESTD=$(realpath "$1") ACQUIRE=$(realpath "$2") MODALAB=$(realpath "$3") QOS_DIR=$(realpath "$4")
DOMAIN=52
PARTITION="netns-test-$$-$RANDOM"
RUN=ns1
LIFETIME=100  # no process of this test outlives it by more than this, whatever happens
NS_A="modalab-a-$$" NS_B="modalab-b-$$"
VETH_A="mlva$$" VETH_B="mlvb$$"  # interface names: at most 15 characters
ADDR_A=10.77.0.1 ADDR_B=10.77.0.2 PORT=11811  # fresh namespaces: the port is free

# Only the profile file given here may configure Fast DDS.
unset FASTRTPS_DEFAULT_PROFILES_FILE FASTDDS_DEFAULT_PROFILES_FILE FASTDDS_ENVIRONMENT_FILE \
      ROS_DISCOVERY_SERVER ROS_SUPER_CLIENT MODALAB_DOMAIN MODALAB_PARTITION MODALAB_STORE

WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-netns-test.XXXXXX")
cd "$WORK"  # Fast DDS also reads ./DEFAULT_FASTRTPS_PROFILES.xml: none here

namespaces=() veth_made=""
remove_namespaces() {
  local ns
  # Deleting a namespace deletes the veth end in it, and so the pair.
  for ns in "${namespaces[@]}"; do ip netns del "$ns" 2>/dev/null || log "could not delete netns $ns"; done
  namespaces=()
  # A pair not yet moved out of this namespace.
  if [ -n "$veth_made" ] && ip link show "$VETH_A" >/dev/null 2>&1; then ip link del "$VETH_A" 2>/dev/null || true; fi
}

pids=() sigs=() names=()
log() { echo "netns_test: $*" >&2; }
skip() { log "SKIP: $*"; exit 77; }
fail() { log "FAIL: $*"; exit 1; }

stop_all() {
  local i pid n
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    pid=${pids[i]}
    kill "-${sigs[i]}" "$pid" 2>/dev/null || true
    n=0
    while kill -0 "$pid" 2>/dev/null && [ "$n" -lt 50 ]; do sleep 0.1; n=$((n + 1)); done
    if kill -0 "$pid" 2>/dev/null; then
      log "${names[i]} (pid $pid) ignored SIG${sigs[i]}: killing it"
      pkill -KILL -P "$pid" 2>/dev/null || true
      kill -KILL "$pid" 2>/dev/null || true
    fi
    wait "$pid" 2>/dev/null || true
  done
  pids=() sigs=() names=()
}

cleanup() {
  local rc=$?
  trap - EXIT INT TERM HUP
  if [ -n "$fg_pid" ]; then
    kill -TERM "$fg_pid" 2>/dev/null || true
    wait "$fg_pid" 2>/dev/null || true
  fi
  stop_all
  remove_namespaces
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 77 ]; then
    for f in "$WORK"/*.log "$WORK"/*.err; do
      [ -e "$f" ] || continue
      echo "----- $(basename "$f") (last 40 lines)" >&2
      tail -n 40 "$f" >&2
    done
  fi
  if [ -n "${MODALAB_TEST_KEEP:-}" ]; then log "kept $WORK"; else rm -rf "$WORK"; fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
trap 'exit 129' HUP

# start NAME STOP-SIGNAL CMD...: runs CMD in the background under `timeout` (which also
# makes it receive signals normally: a background job of a script ignores SIGINT).
start() {
  local name=$1 sig=$2
  shift 2
  timeout -k 5 "$LIFETIME" "$@" >"$WORK/$name.log" 2>&1 &
  pids+=($!) sigs+=("$sig") names+=("$name")
}

# run LOG SECONDS CMD...: runs CMD to its end (at most SECONDS) with its output in LOG and
# returns its exit status. In the background with `wait`, so that a signal to this script
# is handled at once and stops CMD too, instead of waiting for CMD to finish.
fg_pid=""
run() {
  local logf=$1 secs=$2 rc=0
  shift 2
  timeout -k 5 "$secs" "$@" >"$logf" 2>"$logf.err" &
  fg_pid=$!
  wait "$fg_pid" || rc=$?
  fg_pid=""
  return "$rc"
}

# wait_for SECONDS PID DESCRIPTION CMD...: polls CMD until it succeeds; fails when PID dies.
wait_for() {
  local secs=$1 pid=$2 what=$3 n
  shift 3
  for ((n = 0; n < secs * 10; n++)); do
    "$@" && return 0
    kill -0 "$pid" 2>/dev/null || fail "$what: the process exited first"
    sleep 0.1
  done
  fail "$what: not within $secs s"
}

in_a() { ip netns exec "$NS_A" "$@"; }
in_b() { ip netns exec "$NS_B" "$@"; }
link_bytes() { in_a cat "/sys/class/net/$VETH_A/statistics/$1_bytes"; }

for f in "$INGESTD" "$ACQUIRE" "$MODALAB"; do [ -x "$f" ] || fail "$f is not an executable"; done
command -v fast-discovery-server >/dev/null ||
  fail "fast-discovery-server not found (Debian package fastdds-tools, deploy/install-deps.sh)"
command -v ip >/dev/null || skip "no ip command (Debian package iproute2)"

# 1. The two hosts. Anything refused here means this machine does not let us: skip.
ip netns add "$NS_A" 2>"$WORK/netns.err" || skip "ip netns add is not permitted: $(head -n1 "$WORK/netns.err")"
namespaces+=("$NS_A")
ip netns add "$NS_B" 2>"$WORK/netns.err" || skip "ip netns add is not permitted: $(head -n1 "$WORK/netns.err")"
namespaces+=("$NS_B")
in_a true 2>"$WORK/netns.err" || skip "ip netns exec is not permitted: $(head -n1 "$WORK/netns.err")"
ip link add "$VETH_A" type veth peer name "$VETH_B" 2>"$WORK/netns.err" ||
  skip "no veth pair: $(head -n1 "$WORK/netns.err")"
veth_made=1
ip link set "$VETH_A" netns "$NS_A" && ip link set "$VETH_B" netns "$NS_B" ||
  skip "cannot move the veth ends into the namespaces"
ip -n "$NS_A" addr add "$ADDR_A/24" dev "$VETH_A"
ip -n "$NS_B" addr add "$ADDR_B/24" dev "$VETH_B"
for ns in "$NS_A" "$NS_B"; do ip -n "$ns" link set lo up; done
ip -n "$NS_A" link set "$VETH_A" up
ip -n "$NS_B" link set "$VETH_B" up
log "namespaces $NS_A ($ADDR_A) and $NS_B ($ADDR_B)"

# 2. The profile every participant uses, naming the server in A.
src="$QOS_DIR/modalab-discovery-client.xml"
grep -q '<address>172.28.77.10</address>' "$src" && grep -q '<port>11811</port>' "$src" ||
  fail "$src no longer names the server as 172.28.77.10:11811: update this test"
sed -e "s|<address>172.28.77.10</address>|<address>$ADDR_A</address>|" \
    -e "s|<port>11811</port>|<port>$PORT</port>|" "$src" >"$WORK/client.xml"
export MODALAB_QOS="$WORK/client.xml"
dds=(--domain "$DOMAIN" --partition "$PARTITION")

# 3. Host A: the Discovery Server (UDPv4 only) and the ingest service.
start discovery INT ip netns exec "$NS_A" fast-discovery-server -i 0 -l "$ADDR_A" -p "$PORT" \
  -x "modalab_discovery_server@$WORK/client.xml"
server_up() { [ -n "$(in_a ss -Hlun "sport = :$PORT")" ] && grep -q "Server is running" "$WORK/discovery.log"; }
wait_for 10 "${pids[-1]}" "discovery server in $NS_A" server_up
grep -q "Participant Type: *SERVER" "$WORK/discovery.log" || fail "the server is not a SERVER"
start ingestd TERM ip netns exec "$NS_A" "$INGESTD" "${dds[@]}" --store "$WORK/store.db"
wait_for 15 "${pids[-1]}" "modalab-ingestd ready" grep -q "ready on domain" "$WORK/ingestd.log"

# 4. Host B: the run, then the CLI, all through the server in A.
rx0=$(link_bytes rx) tx0=$(link_bytes tx)
rc=0
run "$WORK/acquire.log" 60 ip netns exec "$NS_B" "$ACQUIRE" "${dds[@]}" \
  simulate lumped3 --run "$RUN" --seconds 2 --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab-acquire in $NS_B exited $rc"
rx1=$(link_bytes rx)

rc=0
run "$WORK/runs.json" 30 ip netns exec "$NS_B" "$MODALAB" "${dds[@]}" runs --json --timeout 10 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab runs --json in $NS_B exited $rc"
runs=$(tr -d ' \t\r\n' <"$WORK/runs.json")
[ "$(grep -o '"run_id":"[^"]*"' <<<"$runs")" = "\"run_id\":\"$RUN\"" ] ||
  fail "runs --json does not list exactly run $RUN: $(grep -o '"run_id":"[^"]*"' <<<"$runs" | tr '\n' ' ')"
grep -q '"samples":4096[,}]' <<<"$runs" || fail "run $RUN does not have 4096 samples"
grep -Eq '"sample_rate_hz":2048(\.0*)?[,}]' <<<"$runs" || fail "run $RUN is not at 2048 Hz"
[ "$(grep -o '"index":' <<<"$runs" | wc -l)" -eq 4 ] || fail "run $RUN does not have 4 channels"

tx1=$(link_bytes tx)
rc=0
run "$WORK/export.json" 40 ip netns exec "$NS_B" "$MODALAB" "${dds[@]}" export "$RUN" --format csv \
  -o "$WORK/$RUN.csv" --timeout 15 --json || rc=$?
[ "$rc" -eq 0 ] || fail "modalab export in $NS_B exited $rc"
tx2=$(link_bytes tx)
summary=$(tr -d ' \t\r\n' <"$WORK/export.json")
grep -q '"channels":4[,}]' <<<"$summary" && grep -q '"samples":4096[,}]' <<<"$summary" ||
  fail "export summary: $summary"
awk -F, -v fs=2048 '
  /^#/ || /^[ \t\r]*$/ { next }
  !header { header = 1; if ($1 != "time_s" || NF != 5) bad = "header " $0; next }
  {
    rows++
    if (NF != 5) { bad = "row " rows " has " NF " fields"; exit }
    for (i = 1; i <= NF; i++)
      if ($i !~ /^-?[0-9]+(\.[0-9]*)?([eE][-+]?[0-9]+)?$/) { bad = "row " rows ": " $i; exit }
    if (($1 - (rows - 1) / fs) > 1e-9 || ((rows - 1) / fs - $1) > 1e-9) { bad = "row " rows " time " $1; exit }
  }
  END {
    if (bad == "" && rows != 4096) bad = rows " rows"
    if (bad != "") { print "CSV: " bad > "/dev/stderr"; exit 1 }
  }' "$WORK/$RUN.csv" || fail "$RUN.csv is not 4 channels x 4096 samples at 2048 Hz"

# 5. The samples (4 x 4096 float32 = 64 KiB) went B -> A over the link, and back A -> B.
payload=$((4 * 4096 * 4))
log "veth in $NS_A: $((rx1 - rx0)) bytes in during acquire, $((tx2 - tx1)) bytes out during export"
[ $((rx1 - rx0)) -gt "$payload" ] || fail "only $((rx1 - rx0)) bytes reached $NS_A during acquire"
[ $((tx2 - tx1)) -gt "$payload" ] || fail "only $((tx2 - tx1)) bytes left $NS_A during export"

log "PASS: run $RUN streamed from $NS_B, stored in $NS_A and exported back over UDP through the discovery server"
