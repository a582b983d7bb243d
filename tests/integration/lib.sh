# shellcheck shell=bash
# Shared by the multi-process test scripts (discovery_server_test.sh, netns_test.sh,
# cyclone_interop.sh); sourced, not run: `source "$(dirname "$0")/lib.sh"` before the script
# changes directory. It offers:
#  - log MESSAGE, fail MESSAGE (exit 1): to stderr, prefixed with the script's name;
#  - deploy_test_args, unset_dds_environment: the arguments and environment of a test;
#  - start NAME STOP-SIGNAL CMD..., stop_all: background processes that never outlive the
#    script (the script sets LIFETIME, in seconds, and WORK, its temporary directory);
#  - run OUT SECONDS CMD...: a command to its end, interruptible by a signal to the script;
#  - wait_for SECONDS PID WHAT CMD...: polls a condition while a process lives;
#  - cleanup_on_exit [CMD]: stops everything, runs CMD, shows the logs after a failure and
#    removes WORK, on every exit path;
#  - client_profile, check_runs_json, check_export: the discovery-client profile and the
#    checks of the lumped3 run (2 s at 2048 Hz, 4 channels) that both deploy tests make.
# It only defines functions and variables; the script keeps `set -euo pipefail` its own.

lib_script_name=$(basename "$0" .sh)
log() { echo "$lib_script_name: $*" >&2; }
fail() { log "FAIL: $*"; exit 1; }

# deploy_test_args "$@": the deploy tests' four arguments as absolute paths in INGESTD,
# ACQUIRE, MODALAB and QOS_DIR (the directory of deploy/qos); exit 2 (usage) otherwise.
deploy_test_args() {
  if [ $# -ne 4 ]; then
    echo "usage: $0 MODALAB-INGESTD MODALAB-ACQUIRE MODALAB QOS_DIR" >&2
    exit 2
  fi
  # shellcheck disable=SC2034  # for the script that sources this
  INGESTD=$(realpath "$1") ACQUIRE=$(realpath "$2") MODALAB=$(realpath "$3") QOS_DIR=$(realpath "$4")
}

# unset_dds_environment: no variable of the caller's environment configures Fast DDS or
# chooses modalab's domain, partition or store: only what the test gives may.
unset_dds_environment() {
  unset FASTRTPS_DEFAULT_PROFILES_FILE FASTDDS_DEFAULT_PROFILES_FILE FASTDDS_ENVIRONMENT_FILE \
        ROS_DISCOVERY_SERVER ROS_SUPER_CLIENT MODALAB_DOMAIN MODALAB_PARTITION MODALAB_STORE
}

# What start began: pid, the signal that stops it, and its name (for stop_all's messages).
pids=() sigs=() names=()

# start NAME STOP-SIGNAL CMD...: runs CMD in the background under `timeout` (which also
# makes it receive signals normally: a background job of a script ignores SIGINT).
# Its stdout and stderr go to $WORK/NAME.log; with SEPARATE_STDOUT=1 (for a process whose
# stdout is parsed, and must not be interleaved with its messages) stdout goes to
# $WORK/NAME.out and stderr to $WORK/NAME.err.
start() {
  local name=$1 sig=$2
  shift 2
  if [ -n "${SEPARATE_STDOUT:-}" ]; then
    timeout -k 5 "$LIFETIME" "$@" >"$WORK/$name.out" 2>"$WORK/$name.err" &
  else
    timeout -k 5 "$LIFETIME" "$@" >"$WORK/$name.log" 2>&1 &
  fi
  pids+=($!) sigs+=("$sig") names+=("$name")
}

# stop_all: every started process its STOP-SIGNAL, newest first; SIGKILL to it and its
# children when it is still there 5 s later. Says which ones exited other than 0.
stop_all() {
  local i pid n st
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    pid=${pids[i]}
    kill "-${sigs[i]}" "$pid" 2>/dev/null || true  # `timeout` passes it on to its command
    n=0
    while kill -0 "$pid" 2>/dev/null && [ "$n" -lt 50 ]; do sleep 0.1; n=$((n + 1)); done
    if kill -0 "$pid" 2>/dev/null; then
      log "${names[i]} (pid $pid) ignored SIG${sigs[i]}: killing it"
      pkill -KILL -P "$pid" 2>/dev/null || true
      kill -KILL "$pid" 2>/dev/null || true
    fi
    st=0
    wait "$pid" 2>/dev/null || st=$?
    [ "$st" -eq 0 ] || log "${names[i]} exited $st when stopped"
  done
  pids=() sigs=() names=()
}

# forget PID: a started process this script has waited for leaves the list stop_all stops.
forget() {
  local i
  for i in "${!pids[@]}"; do
    if [ "${pids[i]}" = "$1" ]; then unset 'pids[i]' 'sigs[i]' 'names[i]'; fi
  done
  pids=("${pids[@]}") sigs=("${sigs[@]}") names=("${names[@]}")
}

# run OUT SECONDS CMD...: runs CMD to its end (at most SECONDS) with its stdout in OUT and
# its stderr in OUT.err (NAME.err for an OUT named NAME.out), and returns its exit status.
# In the background with `wait`, so that a signal to this script is handled at once and
# stops CMD too, instead of waiting for CMD to finish.
fg_pid=""
run() {
  local out=$1 secs=$2 rc=0
  shift 2
  timeout -k 5 "$secs" "$@" >"$out" 2>"${out%.out}.err" &
  fg_pid=$!
  wait "$fg_pid" || rc=$?
  fg_pid=""
  return "$rc"
}

# wait_for SECONDS PID WHAT CMD...: polls CMD until it succeeds; fails when PID exits first.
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

# cleanup_on_exit [CMD...]: from now on, every exit (and INT, TERM, HUP, as exit 128 + the
# signal) stops the running command and the started processes, then runs CMD (the
# script's own clean-up), prints the last 40 lines of every log in WORK when the exit
# status is neither 0 nor 77 (skipped), and removes WORK unless MODALAB_TEST_KEEP is set.
cleanup_extra=()
cleanup_on_exit() {
  cleanup_extra=("$@")
  trap lib_cleanup EXIT
  trap 'exit 130' INT
  trap 'exit 143' TERM
  trap 'exit 129' HUP
}
lib_cleanup() {
  local rc=$? f
  trap - EXIT INT TERM HUP
  if [ -n "$fg_pid" ]; then
    kill -TERM "$fg_pid" 2>/dev/null || true
    wait "$fg_pid" 2>/dev/null || true
  fi
  stop_all
  if [ "${#cleanup_extra[@]}" -gt 0 ]; then "${cleanup_extra[@]}"; fi
  if [ "$rc" -ne 0 ] && [ "$rc" -ne 77 ]; then
    for f in "$WORK"/*.log "$WORK"/*.err "$WORK"/*.out; do
      [ -e "$f" ] || continue
      echo "----- $(basename "$f") (last 40 lines)" >&2
      tail -n 40 "$f" >&2
    done
  fi
  if [ -n "${MODALAB_TEST_KEEP:-}" ]; then log "kept $WORK"; else rm -rf "$WORK"; fi
  exit "$rc"
}

# client_profile ADDRESS PORT OUT: the shipped discovery-client profile aimed at the one
# server at ADDRESS:PORT, written to OUT.
client_profile() { client_profile_servers "$3" "$1:$2"; }

# check_runs_json RUN FILE: FILE, the output of `modalab runs --json`, lists exactly run
# RUN, with 4 channels and 4096 samples at 2048 Hz (lumped3 for 2 s); fails otherwise.
check_runs_json() {
  local run=$1 runs
  runs=$(tr -d ' \t\r\n' <"$2")
  [ "$(grep -o '"run_id":"[^"]*"' <<<"$runs")" = "\"run_id\":\"$run\"" ] ||
    fail "runs --json does not list exactly run $run: $(grep -o '"run_id":"[^"]*"' <<<"$runs" | tr '\n' ' ')"
  grep -q '"samples":4096[,}]' <<<"$runs" || fail "run $run does not have 4096 samples"
  grep -Eq '"sample_rate_hz":2048(\.0*)?[,}]' <<<"$runs" || fail "run $run is not at 2048 Hz"
  [ "$(grep -o '"index":' <<<"$runs" | wc -l)" -eq 4 ] || fail "run $run does not have 4 channels"
}

# check_export SUMMARY CSV: SUMMARY, the --json output of `modalab export --format csv`,
# says 4 channels and 4096 samples, and CSV is a header (time_s and 4 channels) and 4096
# rows of 5 numbers whose time steps by 1/2048 s; fails otherwise.
check_export() {
  local summary
  summary=$(tr -d ' \t\r\n' <"$1")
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
    }' "$2" || fail "$(basename "$2") is not 4 channels x 4096 samples at 2048 Hz"
}

# make_two_hosts: two "hosts" on this machine: network namespaces NS_A (ADDR_A =
# 10.77.0.1/24) and NS_B (ADDR_B = 10.77.0.2/24) joined by a veth pair VETH_A/VETH_B,
# each with only lo and its veth end up. Exits 77 (skipped) when this machine does not
# permit it (not root, or a container without CAP_NET_ADMIN/CAP_SYS_ADMIN). Register
# remove_two_hosts with cleanup_on_exit first. Helpers: in_a CMD, in_b CMD, link_bytes
# rx|tx (bytes through VETH_A), partition / heal (both veth ends down / up).
NS_A="modalab-a-$$" NS_B="modalab-b-$$"
VETH_A="mlva$$" VETH_B="mlvb$$"  # interface names: at most 15 characters
ADDR_A=10.77.0.1 ADDR_B=10.77.0.2
two_hosts_namespaces=() two_hosts_veth=""
remove_two_hosts() {
  local ns
  # Deleting a namespace deletes the veth end in it, and so the pair.
  for ns in "${two_hosts_namespaces[@]}"; do ip netns del "$ns" 2>/dev/null || log "could not delete netns $ns"; done
  two_hosts_namespaces=()
  # A pair not yet moved out of this namespace.
  if [ -n "$two_hosts_veth" ] && ip link show "$VETH_A" >/dev/null 2>&1; then ip link del "$VETH_A" 2>/dev/null || true; fi
}
in_a() { ip netns exec "$NS_A" "$@"; }
in_b() { ip netns exec "$NS_B" "$@"; }
link_bytes() { in_a cat "/sys/class/net/$VETH_A/statistics/$1_bytes"; }
partition() { ip -n "$NS_A" link set "$VETH_A" down && ip -n "$NS_B" link set "$VETH_B" down; }
heal() { ip -n "$NS_A" link set "$VETH_A" up && ip -n "$NS_B" link set "$VETH_B" up; }
make_two_hosts() {
  local err="$WORK/netns.err"
  command -v ip >/dev/null || { log "SKIP: no ip command (Debian package iproute2)"; exit 77; }
  ip netns add "$NS_A" 2>"$err" || { log "SKIP: ip netns add is not permitted: $(head -n1 "$err")"; exit 77; }
  two_hosts_namespaces+=("$NS_A")
  ip netns add "$NS_B" 2>"$err" || { log "SKIP: ip netns add is not permitted: $(head -n1 "$err")"; exit 77; }
  two_hosts_namespaces+=("$NS_B")
  in_a true 2>"$err" || { log "SKIP: ip netns exec is not permitted: $(head -n1 "$err")"; exit 77; }
  ip link add "$VETH_A" type veth peer name "$VETH_B" 2>"$err" || { log "SKIP: no veth pair: $(head -n1 "$err")"; exit 77; }
  two_hosts_veth=1
  ip link set "$VETH_A" netns "$NS_A" && ip link set "$VETH_B" netns "$NS_B" ||
    { log "SKIP: cannot move the veth ends into the namespaces"; exit 77; }
  ip -n "$NS_A" addr add "$ADDR_A/24" dev "$VETH_A"
  ip -n "$NS_B" addr add "$ADDR_B/24" dev "$VETH_B"
  local ns
  for ns in "$NS_A" "$NS_B"; do ip -n "$ns" link set lo up; done
  heal
  log "namespaces $NS_A ($ADDR_A) and $NS_B ($ADDR_B)"
}

# start_lab_in_a STORE: host A of make_two_hosts as deploy/compose.yml runs it: the Fast
# DDS Discovery Server on ADDR_A:PORT (UDPv4 only) and modalab-ingestd on STORE, every
# participant a client of that server (MODALAB_QOS = $WORK/client.xml, also made here).
# Needs INGESTD, PORT, DOMAIN, PARTITION; sets dds=(--domain ... --partition ...).
start_lab_in_a() {
  for f in "$INGESTD" "$ACQUIRE" "$MODALAB"; do [ -x "$f" ] || fail "$f is not an executable"; done
  command -v fast-discovery-server >/dev/null ||
    fail "fast-discovery-server not found (Debian package fastdds-tools, deploy/install-deps.sh)"
  client_profile "$ADDR_A" "$PORT" "$WORK/client.xml"
  export MODALAB_QOS="$WORK/client.xml"
  dds=(--domain "$DOMAIN" --partition "$PARTITION")
  start discovery INT ip netns exec "$NS_A" fast-discovery-server -i 0 -l "$ADDR_A" -p "$PORT" \
    -x "modalab_discovery_server@$WORK/client.xml"
  server_up() { [ -n "$(in_a ss -Hlun "sport = :$PORT")" ] && grep -q "Server is running" "$WORK/discovery.log"; }
  wait_for 10 "${pids[-1]}" "discovery server in $NS_A" server_up
  grep -q "Participant Type: *SERVER" "$WORK/discovery.log" || fail "the server is not a SERVER"
  start ingestd TERM ip netns exec "$NS_A" "$INGESTD" "${dds[@]}" --store "$1"
  wait_for 15 "${pids[-1]}" "modalab-ingestd ready" grep -q "ready on domain" "$WORK/ingestd.log"
}

# make_lab_hosts N: N "hosts" on this machine: network namespaces $(ns 1)..$(ns N) at
# $(host_addr K) = 10.78.0.K/24, each with lo and one veth end, the other ends on one
# bridge in a namespace of its own (the "switch"). Exits 77 when not permitted, as
# make_two_hosts. Register remove_lab_hosts with cleanup_on_exit first. Helpers: ns K,
# host_addr K, host_bytes K rx|tx (bytes through host K's veth end).
lab_hosts_namespaces=()
LAB_SWITCH="modalab-sw-$$"
ns() { echo "modalab-h$1-$$"; }
host_addr() { echo "10.78.0.$1"; }
host_bytes() { ip netns exec "$(ns "$1")" cat "/sys/class/net/mlh$1-$$/statistics/$2_bytes"; }
remove_lab_hosts() {
  local n
  for n in "${lab_hosts_namespaces[@]}"; do ip netns del "$n" 2>/dev/null || log "could not delete netns $n"; done
  lab_hosts_namespaces=()
}
make_lab_hosts() {
  local err="$WORK/netns.err" k host_if switch_if
  command -v ip >/dev/null || { log "SKIP: no ip command (Debian package iproute2)"; exit 77; }
  ip netns add "$LAB_SWITCH" 2>"$err" || { log "SKIP: ip netns add is not permitted: $(head -n1 "$err")"; exit 77; }
  lab_hosts_namespaces+=("$LAB_SWITCH")
  ip netns exec "$LAB_SWITCH" true 2>"$err" || { log "SKIP: ip netns exec is not permitted: $(head -n1 "$err")"; exit 77; }
  ip -n "$LAB_SWITCH" link add br0 type bridge 2>"$err" || { log "SKIP: no bridge: $(head -n1 "$err")"; exit 77; }
  ip -n "$LAB_SWITCH" link set br0 up
  for ((k = 1; k <= $1; k++)); do
    ip netns add "$(ns "$k")"
    lab_hosts_namespaces+=("$(ns "$k")")
    host_if="mlh$k-$$" switch_if="mls$k-$$"  # at most 15 characters
    ip link add "$host_if" type veth peer name "$switch_if" 2>"$err" || { log "SKIP: no veth pair: $(head -n1 "$err")"; exit 77; }
    ip link set "$host_if" netns "$(ns "$k")"
    ip link set "$switch_if" netns "$LAB_SWITCH"
    ip -n "$LAB_SWITCH" link set "$switch_if" master br0 up
    ip -n "$(ns "$k")" addr add "$(host_addr "$k")/24" dev "$host_if"
    ip -n "$(ns "$k")" link set lo up
    ip -n "$(ns "$k")" link set "$host_if" up
  done
  log "$1 hosts $(ns 1)..$(ns "$1") at $(host_addr 1)..$(host_addr "$1") on a bridge"
}

# client_profile_servers OUT ADDRESS:PORT [ADDRESS:PORT]: the shipped discovery-client
# profile aimed at one server (id 0) or two (ids 0 and 1), written to OUT. Each server's
# address and port are replaced inside its own <RemoteServer> block (by its GUID prefix),
# so two servers may share an address on different ports.
client_profile_servers() {
  local out=$1 src="$QOS_DIR/modalab-discovery-client.xml"
  local a0=${2%:*} p0=${2##*:} a1="" p1=""
  grep -q '<address>172.28.77.10</address>' "$src" && grep -q '<address>172.28.77.11</address>' "$src" ||
    fail "$src no longer names the servers 172.28.77.10 and .11: update this test"
  local second='/<RemoteServer prefix="44.53.01/,/<\/RemoteServer>/d'  # only server 0: block 1 removed
  if [ $# -ge 3 ]; then
    a1=${3%:*} p1=${3##*:}
    second="/<RemoteServer prefix=\"44.53.01/,/<\\/RemoteServer>/{s|<address>172.28.77.11</address>|<address>$a1</address>|;s|<port>11811</port>|<port>$p1</port>|}"
  fi
  sed -e "/<RemoteServer prefix=\"44.53.00/,/<\\/RemoteServer>/{s|<address>172.28.77.10</address>|<address>$a0</address>|;s|<port>11811</port>|<port>$p0</port>|}" \
      -e "$second" "$src" >"$out"
}
