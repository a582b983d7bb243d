#!/usr/bin/env bash
# A security handshake that never finishes (docs/dds.md "A security handshake that never
# finishes"), made on purpose: in a network namespace of its own (only lo), a secured
# modalab-ingestd and then `modalab runs`, UDPv4 only, with every datagram to the discovery
# (metatraffic unicast) port of the CLI's first participant dropped by a tc filter on lo.
# That participant discovers ingestd by its multicast announcements, but the handshake
# messages to it never arrive: the CLI must join again as a new participant 5 s after the
# discovery, and (the filter removed then) list the runs. Then, with the filter kept, the
# same partner stalls again: it must not join a third time, must say so, and fail (its
# request unanswered). Last, with a --timeout shorter than a stall, the CLI must not wait
# past it for the handshake (nor join again): exit 5 within its timeouts.
#
# usage: netns_handshake_test.sh INGESTD ACQUIRE MODALAB QOS_DIR
# Exit 0 pass, 1 fail, 2 usage, 77 skipped (no network namespace or tc here: not root).
# Domain 55, its own namespace, keystore, store and temporary directory.
# MODALAB_TEST_KEEP=1 keeps the temporary directory (logs, keystore, profile).
set -euo pipefail
# log, fail, deploy_test_args, start, stop_all, run, wait_for, cleanup_on_exit, ...
source "$(dirname "$0")/lib.sh"

deploy_test_args "$@"
DOMAIN=55
PARTITION="handshake-test-$$-$RANDOM"
LIFETIME=150
# The discovery (metatraffic unicast) port of participant id N: 7400 + 250 domain + 10 + 2 N.
meta_port() { echo $((7400 + 250 * DOMAIN + 10 + 2 * $1)); }

unset_dds_environment
WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-handshake-test.XXXXXX")
cd "$WORK"

NS="modalab-hs-$$"
made_ns=""
remove_ns() { if [ -n "$made_ns" ]; then ip netns del "$NS" 2>/dev/null || log "could not delete netns $NS"; fi; }
cleanup_on_exit remove_ns

# 1. The namespace, its lo with multicast (SIMPLE discovery) and a filter that can drop.
command -v ip >/dev/null || { log "SKIP: no ip command (Debian package iproute2)"; exit 77; }
command -v tc >/dev/null || { log "SKIP: no tc command (Debian package iproute2)"; exit 77; }
ip netns add "$NS" 2>"$WORK/netns.err" || { log "SKIP: ip netns add is not permitted: $(head -n1 "$WORK/netns.err")"; exit 77; }
made_ns=1
in_ns() { ip netns exec "$NS" "$@"; }
in_ns true 2>"$WORK/netns.err" || { log "SKIP: ip netns exec is not permitted: $(head -n1 "$WORK/netns.err")"; exit 77; }
ip -n "$NS" link set lo up
ip -n "$NS" link set lo multicast on
ip -n "$NS" route add 224.0.0.0/4 dev lo
# Egress of lo through htb: class 1:1 passes (the default), class 1:2 ends in a pfifo of
# length 0, which drops all it gets (no tc action modules needed, which this kernel lacks).
{ in_ns tc qdisc add dev lo root handle 1: htb default 1 &&
  in_ns tc class add dev lo parent 1: classid 1:1 htb rate 10gbit &&
  in_ns tc class add dev lo parent 1: classid 1:2 htb rate 10gbit &&
  in_ns tc qdisc add dev lo parent 1:2 handle 20: pfifo limit 0; } 2>"$WORK/tc.err" ||
  { log "SKIP: tc htb/pfifo is not available here: $(grep -v Warning "$WORK/tc.err" | head -n1)"; exit 77; }
# drop_ports P...: every UDP datagram to one of these ports is dropped (and only those).
drop_ports() {
  in_ns tc filter del dev lo parent 1: 2>/dev/null || true
  local p
  for p in "$@"; do
    in_ns tc filter add dev lo parent 1: protocol ip prio 1 u32 \
      match ip protocol 17 0xff match ip dport "$p" 0xffff flowid 1:2 ||
      { log "SKIP: no u32 classifier"; exit 77; }
  done
}

# 2. UDPv4 only (shared memory would carry the handshake past the filter): the profile of
# deploy/qos/modalab.xml without its SHM transport.
sed '/<userTransports>/,/<\/userTransports>/{/modalab_shm/d}' "$QOS_DIR/modalab.xml" >"$WORK/udp.xml"
grep -q '<transport_id>modalab_shm</transport_id>' <(sed -n '/<userTransports>/,/<\/userTransports>/p' "$WORK/udp.xml") &&
  fail "the SHM transport is still in the profile"
export MODALAB_QOS="$WORK/udp.xml"
# Fast DDS's own warnings and the participants' discoveries, in the logs.
export MODALAB_FASTDDS_LOG=warning

KS="$WORK/keystore"
"$MODALAB" security init "$KS" --lab handshake-lab >"$WORK/security.log" 2>&1 ||
  fail "modalab security init failed: $(cat "$WORK/security.log")"
dds=(--domain "$DOMAIN" --partition "$PARTITION" --keystore "$KS")

# 3. The secured ingest service, participant id 0 (the namespace is fresh).
start ingestd INT ip netns exec "$NS" "$INGESTD" "${dds[@]}" --identity ingestd --store "$WORK/store.db"
ingest_pid=${pids[-1]}
wait_for 20 "$ingest_pid" "ingestd ready" grep -q "ready on domain" "$WORK/ingestd.log"
# Fast DDS numbers the participants of a process from 0 and moves a participant whose
# ports are taken to the next free ones: ingestd, alone here, has id 0's ports.
[ -n "$(in_ns ss -Hlun "sport = :$(meta_port 0)")" ] ||
  fail "ingestd is not participant id 0 (nothing listens on port $(meta_port 0))"

# 4. The CLI's first participant never hears the handshake. Once it says it joins again,
# the filter goes (Fast DDS gives the new participant the same port: its own id counter
# moves on, but the port is the first free one), and the new participant, a new GUID,
# finishes its handshake and lists the runs. The first one's handshake never finished:
# ingestd authorized only the second.
drop_ports "$(meta_port 1)"
start_s=$SECONDS
SEPARATE_STDOUT=1 start runs INT ip netns exec "$NS" "$MODALAB" "${dds[@]}" --identity operator runs --json --timeout 15
runs_pid=${pids[-1]}
wait_for 20 "$runs_pid" "the CLI joining again" \
  grep -q "did not finish within 5 s; joining domain $DOMAIN again as a new participant (attempt 2 of 3)" "$WORK/runs.err"
joined_after=$((SECONDS - start_s))
drop_ports
rc=0
wait "$runs_pid" || rc=$?
forget "$runs_pid"
[ "$rc" -eq 0 ] || fail "modalab runs exited $rc after joining again (see runs.err)"
grep -q '"runs": \[' "$WORK/runs.out" || fail "modalab runs printed no list of runs: $(head -c 200 "$WORK/runs.out")"
if grep -q "attempt 3 of 3\|going on without it" "$WORK/runs.err"; then fail "the second join stalled too"; fi
mapfile -t cli < <(sed -n "s/.*participant \([0-9a-f.]*\) (id .*) on domain $DOMAIN\$/\1/p" "$WORK/runs.err")
[ "${#cli[@]}" -eq 2 ] || fail "modalab runs did not make exactly two participants (${#cli[@]})"
grep -q "participant ${cli[0]} authorized" "$WORK/ingestd.log" && fail "ingestd authorized the first join"
grep -q "participant ${cli[1]} authorized" "$WORK/ingestd.log" || fail "ingestd did not authorize the second join"
log "a stalled handshake: joined again after $joined_after s, listed the runs in $((SECONDS - start_s)) s"

# 5. The filter kept: the same partner stalls again, so the CLI does not join a third time
# (a partner that never finishes, e.g. one whose permissions were refused, would otherwise
# delay every newcomer), goes on, and its request times out. --timeout 16: the two stalls
# (5 s after each discovery) end within it.
drop_ports "$(meta_port 1)"
rc=0
run "$WORK/runs2.out" 60 ip netns exec "$NS" "$MODALAB" "${dds[@]}" --identity operator runs --json --timeout 16 || rc=$?
[ "$rc" -ne 0 ] || fail "modalab runs succeeded although its port was dropped throughout"
grep -q "(attempt 2 of 3)" "$WORK/runs2.err" || fail "modalab runs did not join again"
grep -q "did not finish within 5 s again; going on without it" "$WORK/runs2.err" ||
  fail "modalab runs did not say the handshake stalled again"
if grep -q "(attempt 3 of 3)" "$WORK/runs2.err"; then fail "modalab runs joined a third time for the same partner"; fi
log "the same partner stalled twice: one join again, then exit $rc: $(grep -v Warning "$WORK/runs2.err" | tail -n1)"

# 6. The filter kept, --timeout 3: the handshake wait ends at the command's deadline, before
# a stall could be declared (5 s), so no join again; the wait for the service gets what is
# left of the 3 s (IngestClient::left), and the command exits 5. Without the deadline it
# joined again at ~5.5 s and took ~16 s; with the deadline on the handshake alone, ~7 s (3 s
# more for the match).
rc=0
t0=$(date +%s.%N)
run "$WORK/runs3.out" 60 ip netns exec "$NS" "$MODALAB" "${dds[@]}" --identity operator runs --json --timeout 3 || rc=$?
took=$(LC_ALL=C awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
[ "$rc" -eq 5 ] || fail "modalab runs --timeout 3 exited $rc, not 5 (see runs3.err)"
if grep -q "(attempt 2 of 3)" "$WORK/runs3.err"; then fail "modalab runs --timeout 3 joined again past its timeout"; fi
LC_ALL=C awk -v t="$took" 'BEGIN { exit !(t <= 6.0) }' || fail "modalab runs --timeout 3 took $took s (a wait ignored --timeout)"
log "--timeout 3 with the handshake stalled: exit 5 after $took s, no join again"

kill -0 "$ingest_pid" 2>/dev/null || fail "ingestd died"
log "PASS"
