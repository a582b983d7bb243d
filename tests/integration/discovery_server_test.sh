#!/usr/bin/env bash
# The compose topology (deploy/compose.yml) as plain processes on this machine: a Fast DDS
# Discovery Server on 127.0.0.1, modalab-ingestd and modalab-acquire as its CLIENTs over
# UDPv4 only (deploy/qos/modalab-discovery-client.xml with the server's address and port
# put in), then `modalab runs --json` and `modalab export` through the same server.
# Checks that run ds1 (lumped3, 2 s at 2048 Hz) is stored and exported with 4 channels x
# 4096 samples, and that a client whose server is absent finds nobody: the profile must
# not fall back to multicast discovery, which containers do not have.
#
# usage: discovery_server_test.sh INGESTD ACQUIRE MODALAB QOS_DIR
# Exit 0 pass, 1 fail, 2 usage. Domain 51, its own partition, server, store and
# temporary directory; every process it starts is stopped on every exit path.
# MODALAB_TEST_KEEP=1 keeps the temporary directory (logs, store, profiles, CSV).
set -euo pipefail

if [ $# -ne 4 ]; then
  echo "usage: $0 MODALAB-INGESTD MODALAB-ACQUIRE MODALAB QOS_DIR" >&2
  exit 2
fi
INGESTD=$(realpath "$1") ACQUIRE=$(realpath "$2") MODALAB=$(realpath "$3") QOS_DIR=$(realpath "$4")
DOMAIN=51
PARTITION="ds-test-$$-$RANDOM"
RUN=ds1
LIFETIME=100  # no process of this test outlives it by more than this, whatever happens

# Only the profile file given here may configure Fast DDS.
unset FASTRTPS_DEFAULT_PROFILES_FILE FASTDDS_DEFAULT_PROFILES_FILE FASTDDS_ENVIRONMENT_FILE \
      ROS_DISCOVERY_SERVER ROS_SUPER_CLIENT MODALAB_DOMAIN MODALAB_PARTITION MODALAB_STORE

WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-ds-test.XXXXXX")
cd "$WORK"  # Fast DDS also reads ./DEFAULT_FASTRTPS_PROFILES.xml: none here

pids=() sigs=() names=()
log() { echo "discovery_server_test: $*" >&2; }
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
  if [ "$rc" -ne 0 ]; then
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

udp_port_bound() { [ -n "$(ss -Hlun "sport = :$1")" ]; }

# A UDP port nobody listens on, outside the ports Fast DDS derives from small domain ids.
pick_port() {
  local p n
  for ((n = 0; n < 50; n++)); do
    p=$((40000 + RANDOM % 5000))
    udp_port_bound "$p" || { echo "$p"; return 0; }
  done
  fail "no free UDP port found"
}

# client_profile ADDRESS PORT OUT: the shipped discovery-client profile aimed at ADDRESS:PORT.
client_profile() {
  local src="$QOS_DIR/modalab-discovery-client.xml"
  grep -q '<address>172.28.77.10</address>' "$src" && grep -q '<port>11811</port>' "$src" ||
    fail "$src no longer names the server as 172.28.77.10:11811: update this test"
  sed -e "s|<address>172.28.77.10</address>|<address>$1</address>|" \
      -e "s|<port>11811</port>|<port>$2</port>|" "$src" >"$3"
}

command -v fast-discovery-server >/dev/null ||
  fail "fast-discovery-server not found (Debian package fastdds-tools, deploy/install-deps.sh)"
for f in "$INGESTD" "$ACQUIRE" "$MODALAB"; do [ -x "$f" ] || fail "$f is not an executable"; done

# 0. The client profile keeps modalab.xml's writer and reader profiles verbatim.
profiles_of() { sed -n '/<data_writer profile_name="samples_writer"/,$p' "$1"; }
if ! diff <(profiles_of "$QOS_DIR/modalab.xml") \
          <(profiles_of "$QOS_DIR/modalab-discovery-client.xml") >"$WORK/profiles.diff"; then
  cat "$WORK/profiles.diff" >&2
  fail "the data_writer/data_reader profiles of modalab-discovery-client.xml differ from modalab.xml"
fi

# 1. The Discovery Server, UDPv4 only, on a free port (retried if another process takes it).
for attempt in 1 2 3; do
  PORT=$(pick_port)
  client_profile 127.0.0.1 "$PORT" "$WORK/client.xml"
  start discovery INT fast-discovery-server -i 0 -l 127.0.0.1 -p "$PORT" \
    -x "modalab_discovery_server@$WORK/client.xml"
  ds_pid=${pids[-1]}
  for ((n = 0; n < 100; n++)); do
    udp_port_bound "$PORT" && grep -q "Server is running" "$WORK/discovery.log" && break
    kill -0 "$ds_pid" 2>/dev/null || break
    sleep 0.1
  done
  udp_port_bound "$PORT" && kill -0 "$ds_pid" 2>/dev/null && break
  log "discovery server on port $PORT did not come up (attempt $attempt)"
  stop_all
  [ "$attempt" -lt 3 ] || fail "no discovery server"
done
grep -q "Participant Type: *SERVER" "$WORK/discovery.log" || fail "the server is not a SERVER"
log "discovery server on 127.0.0.1:$PORT"
export MODALAB_QOS="$WORK/client.xml"
dds=(--domain "$DOMAIN" --partition "$PARTITION")

# 2. The ingest service.
start ingestd TERM "$INGESTD" "${dds[@]}" --store "$WORK/store.db"
wait_for 15 "${pids[-1]}" "modalab-ingestd ready" grep -q "ready on domain" "$WORK/ingestd.log"

# 3. Negative control: a client of a server that is not there finds nobody, so the ingest
#    service never acknowledges and modalab-acquire gives up with exit 5.
NO_SERVER_PORT=$(pick_port)
client_profile 127.0.0.1 "$NO_SERVER_PORT" "$WORK/no-server.xml"
rc=0
MODALAB_QOS="$WORK/no-server.xml" run "$WORK/orphan.log" 30 "$ACQUIRE" "${dds[@]}" \
  simulate lumped3 --run ds-orphan --seconds 1 --quiet --timeout 3 || rc=$?
[ "$rc" -eq 5 ] || fail "acquire without a discovery server exited $rc, expected 5 (multicast fallback?)"

# 4. The run, through the server.
rc=0
run "$WORK/acquire.log" 60 "$ACQUIRE" "${dds[@]}" simulate lumped3 --run "$RUN" --seconds 2 \
  --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab-acquire exited $rc"

# 5. modalab runs --json through the server: exactly run ds1, 4 channels, 4096 samples at 2048 Hz.
rc=0
run "$WORK/runs.json" 30 "$MODALAB" "${dds[@]}" runs --json --timeout 10 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab runs --json exited $rc"
runs=$(tr -d ' \t\r\n' <"$WORK/runs.json")
[ "$(grep -o '"run_id":"[^"]*"' <<<"$runs")" = "\"run_id\":\"$RUN\"" ] ||
  fail "runs --json does not list exactly run $RUN: $(grep -o '"run_id":"[^"]*"' <<<"$runs" | tr '\n' ' ')"
grep -q '"samples":4096[,}]' <<<"$runs" || fail "run $RUN does not have 4096 samples"
grep -Eq '"sample_rate_hz":2048(\.0*)?[,}]' <<<"$runs" || fail "run $RUN is not at 2048 Hz"
[ "$(grep -o '"index":' <<<"$runs" | wc -l)" -eq 4 ] || fail "run $RUN does not have 4 channels"

# 6. modalab export through the server, and the CSV itself: header + 4096 rows of 1 + 4 numbers.
rc=0
run "$WORK/export.json" 40 "$MODALAB" "${dds[@]}" export "$RUN" --format csv -o "$WORK/$RUN.csv" \
  --timeout 15 --json || rc=$?
[ "$rc" -eq 0 ] || fail "modalab export exited $rc"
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

log "PASS: run $RUN stored and exported through the discovery server (4 channels x 4096 samples)"
