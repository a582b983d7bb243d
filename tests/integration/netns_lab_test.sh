#!/usr/bin/env bash
# A lab of three "hosts" (issue 17): network namespaces A, B, C (10.78.0.1-3/24) on one
# bridge, two redundant Fast DDS Discovery Servers (A and B; every participant a CLIENT
# of both, deploy/qos/modalab-discovery-client.xml), UDPv4 only:
#  A: a Discovery Server, modalab-ingestd for stand partition S (the shard), modald;
#  B: the second Discovery Server, modald;       C: modald, the acquisition client.
# Every modald is in the analysis partition L, not S: it finds the run on A's shard over DDS.
#  1. A run streamed from C is stored on A's shard; with only B's modald up, it is fitted
#     on B (the samples cross the link into B, the result is stored in B's store).
#  2. 30 fit requests from 3 clients (one per host, 10 each): every one answered (exit 0)
#     and stored exactly once across the three modald stores, each instance serving some.
#  3. kill -9 of the instance serving a long fit: another takes it over, the client gets
#     one reply, and exactly one more result is stored.
#  4. The Discovery Server on A killed: the lab keeps working through B's: a new run is
#     acquired and stored, listed by `runs --all`, and fitted by a new client.
#
# usage: netns_lab_test.sh INGESTD ACQUIRE MODALAB QOS_DIR (modalab-modald beside INGESTD)
# Exit 0 pass, 1 fail, 2 usage, 77 skipped (network namespaces not permitted here).
# Domain 54, its own partitions, namespaces, stores and temporary directory; everything it
# creates is removed on every exit path. MODALAB_TEST_KEEP=1 keeps the directory.
set -euo pipefail
source "$(dirname "$0")/lib.sh"

deploy_test_args "$@"
MODALD="$(dirname "$INGESTD")/modalab-modald"
[ -x "$MODALD" ] || fail "$MODALD is not an executable"
DOMAIN=54
STAND="netns-lab-stand-$$" ANALYSIS="netns-lab-analysis-$$"
LIFETIME=280
PORT=11811

unset_dds_environment
WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-netns-lab.XXXXXX")
cd "$WORK"

cleanup_on_exit remove_lab_hosts
make_lab_hosts 3  # NS_1..NS_3 = A, B, C at 10.78.0.1..3
A=1 B=2 C=3

# Two Discovery Servers, ids 0 (on A) and 1 (on B); every participant a client of both.
client_profile_servers "$WORK/client.xml" "$(host_addr $A):$PORT" "$(host_addr $B):$PORT"
export MODALAB_QOS="$WORK/client.xml"
command -v fast-discovery-server >/dev/null || fail "fast-discovery-server not found (fastdds-tools)"
start discovery-a INT ip netns exec "$(ns $A)" fast-discovery-server -i 0 -l "$(host_addr $A)" -p "$PORT" \
  -x "modalab_discovery_server@$WORK/client.xml"
wait_for 10 "${pids[-1]}" "discovery server on A" grep -q "Server is running" "$WORK/discovery-a.log"
start discovery-b INT ip netns exec "$(ns $B)" fast-discovery-server -i 1 -l "$(host_addr $B)" -p "$PORT" \
  -x "modalab_discovery_server@$WORK/client.xml"
wait_for 10 "${pids[-1]}" "discovery server on B" grep -q "Server is running" "$WORK/discovery-b.log"
stand=(--domain "$DOMAIN" --partition "$STAND")
lab=(--domain "$DOMAIN" --partition "$ANALYSIS")

start ingestd TERM ip netns exec "$(ns $A)" "$INGESTD" "${stand[@]}" --store "$WORK/a-ingest.db"
wait_for 15 "${pids[-1]}" "modalab-ingestd ready" grep -q "ready on domain" "$WORK/ingestd.log"
start_modald() {  # HOST: modald on host HOST with its own store
  start "modald-$1" TERM ip netns exec "$(ns "$1")" "$MODALD" "${lab[@]}" --store "$WORK/modald-$1.db" --log-level debug
  wait_for 15 "${pids[-1]}" "modald on host $1 ready" grep -q "ready on domain" "$WORK/modald-$1.log"
}
# Results stored in host H's modald store (the store is read while modald runs: WAL).
stored() { "$MODALAB" store check "$WORK/modald-$1.db" --json | tr -d ' \n' | grep -o '"results_intact":[0-9]*' | cut -d: -f2; }
total_stored() { local n=0 h; for h in "$@"; do n=$((n + $(stored "$h"))); done; echo "$n"; }
fit() {  # OUT HOST RUN [ARGS...]: one fit request from host HOST
  local out=$1 host=$2 runid=$3
  shift 3
  run "$out" 150 ip netns exec "$(ns "$host")" "$MODALAB" "${lab[@]}" fit "run:$runid" --method ssi --band 10:400 --json \
    --timeout 60 "$@"
}

# 1. The run from C into A's shard; fitted on B, whose modald alone is up.
rc=0
run "$WORK/acquire-r1.log" 60 ip netns exec "$(ns $C)" "$ACQUIRE" "${stand[@]}" simulate lumped3 --run r1 --seconds 10 \
  --fs 1024 --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "acquire r1 on host C exited $rc"
start_modald $B
rx0=$(host_bytes $B rx)
rc=0
fit "$WORK/fit-on-b.out" $B r1 || rc=$?
[ "$rc" -eq 0 ] || fail "fit run:r1 served on B exited $rc"
rx1=$(host_bytes $B rx)
payload=$((4 * 10240 * 4))
[ $((rx1 - rx0)) -gt "$payload" ] || fail "only $((rx1 - rx0)) bytes reached host B: the run did not cross the link"
[ "$(stored $B)" -eq 1 ] || fail "B's store holds $(stored $B) results, expected 1"
grep -q '"result_id": *"fit-1"' "$WORK/fit-on-b.out" || fail "the fit on B did not reply fit-1: $(head -c 300 "$WORK/fit-on-b.out")"
log "1: run r1 stored on A, fitted on B ($((rx1 - rx0)) bytes into B)"

# 2. Three instances, 30 requests from three clients.
start_modald $A
start_modald $C
sleep 2  # the claims topics of the three instances matched
client_loop() {  # HOST: ten requests one after the other; the exit statuses in HOST.rcs
  local h=$1 k
  for k in $(seq 1 10); do
    local r=0
    fit "$WORK/client-$h-$k.out" "$h" r1 || r=$?
    echo "$r" >>"$WORK/client-$h.rcs"
  done
}
client_loop $A & c1=$!
client_loop $B & c2=$!
client_loop $C & c3=$!
wait "$c1" "$c2" "$c3"
for h in $A $B $C; do
  bad=$(grep -vc '^0$' "$WORK/client-$h.rcs" || true)
  [ "$bad" -eq 0 ] || fail "client on host $h: $bad of 10 requests did not exit 0 ($(tr '\n' ' ' <"$WORK/client-$h.rcs"))"
done
n=$(total_stored $A $B $C)
[ "$n" -eq 31 ] || fail "30 requests (and the one of step 1) stored $n results across the three stores"
for h in $A $B $C; do [ "$(stored "$h")" -ge 1 ] || fail "the instance on host $h served none"; done
[ "$(stored $B)" -ge 2 ] || fail "the instance on host B served none of the 30"
log "2: 30 requests stored once each: A $(stored $A), B $(($(stored $B) - 1)), C $(stored $C)"

# 3. A long fit (48 channels, orders to 240); kill -9 the instance that serves it.
rc=0
run "$WORK/acquire-wide.log" 90 ip netns exec "$(ns $C)" "$ACQUIRE" "${stand[@]}" simulate synthetic:48 --run wide --seconds 60 \
  --fs 2048 --quiet --timeout 30 || rc=$?
[ "$rc" -eq 0 ] || fail "acquire wide exited $rc"
declare -A serving_before
for h in $A $B $C; do serving_before[$h]=$(grep -c "serving request" "$WORK/modald-$h.log" || true); done
before=$(total_stored $A $B $C)
SEPARATE_STDOUT=1 start long TERM ip netns exec "$(ns $C)" "$MODALAB" "${lab[@]}" fit run:wide --method ssi --order 2:240 \
  --block-rows 100 --band 10:400 --json --timeout 120
long_pid=${pids[-1]}
victim=""
for ((n = 0; n < 300; n++)); do
  for h in $A $B $C; do
    if [ "$(grep -c "serving request" "$WORK/modald-$h.log" || true)" -gt "${serving_before[$h]}" ]; then victim=$h; fi
  done
  [ -z "$victim" ] || break
  sleep 0.1
done
[ -n "$victim" ] || fail "no instance said it serves the long fit"
sleep 0.5
# The service itself (the pid started is `timeout`'s, which would not pass SIGKILL on).
pkill -KILL -f -- "--store $WORK/modald-$victim.db" || fail "no modald process of host $victim to kill"
log "3: killed the instance on host $victim serving the long fit"
rc=0
for ((n = 0; n < 1800; n++)); do kill -0 "$long_pid" 2>/dev/null || break; sleep 0.1; done
wait "$long_pid" || rc=$?
forget "$long_pid"
[ "$rc" -eq 0 ] || fail "the long fit's client exited $rc after the kill"
[ "$(grep -c '"result_id"' "$WORK/long.out")" -eq 1 ] || fail "the client printed $(grep -c '"result_id"' "$WORK/long.out") replies"
survivors=()
for h in $A $B $C; do [ "$h" = "$victim" ] || survivors+=("$h"); done
after=$(total_stored $A $B $C)
[ "$after" -eq $((before + 1)) ] || fail "the long fit stored $((after - before)) results, expected 1"
took=0
for h in "${survivors[@]}"; do grep -q "taking over request" "$WORK/modald-$h.log" && took=$((took + 1)); done
[ "$took" -eq 1 ] || fail "$took surviving instances say they took the request over, expected 1"
log "3: taken over, one reply, one result stored"

# 4. The Discovery Server on A killed: new participants discover each other through B's.
pkill -KILL -f -- "fast-discovery-server -i 0 -l $(host_addr $A)" || fail "no discovery server on A to kill"
sleep 5  # beyond the 4 s lease: A's server is gone for every client
rc=0
run "$WORK/acquire-r2.log" 60 ip netns exec "$(ns $C)" "$ACQUIRE" "${stand[@]}" simulate lumped3 --run r2 --seconds 10 \
  --fs 1024 --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "acquire r2 after the discovery server on A was killed exited $rc"
rc=0
run "$WORK/runs-all.out" 30 ip netns exec "$(ns $B)" "$MODALAB" "${lab[@]}" runs --all --json --timeout 15 || rc=$?
[ "$rc" -eq 0 ] || fail "runs --all after the kill exited $rc"
tr -d ' \n' <"$WORK/runs-all.out" | grep -q '"run_id":"r2"' || fail "runs --all does not list r2"
rc=0
fit "$WORK/fit-r2.out" "${survivors[0]}" r2 || rc=$?
[ "$rc" -eq 0 ] || fail "fit run:r2 after the kill exited $rc"
log "4: discovery server on A killed; run r2 acquired, listed and fitted through the one on B"

log "PASS: three hosts, two discovery servers: exactly once, takeover, a run fitted across hosts, a server lost"
