#!/usr/bin/env bash
# A network partition between two "hosts" for 30 s under a real-time stream (issue 15).
# Namespaces A (Discovery Server, modalab-ingestd) and B (modalab-acquire) joined by a
# veth pair, as in netns_test.sh. B streams `simulate lumped3 --seconds 40 --realtime`;
# 8 s in, both veth ends go down (the cable pulled) for 30 s, then up again. While cut,
# nothing more reaches the store and the acquisition keeps its blocks and waits (its
# --timeout is 90 s); once healed, discovery finds the peers again through the server
# and the run completes by itself. Then the stored run is checked whole (every block
# once, no gap) and bit-exact against the same rig run again in A without any network
# (the rigs are deterministic: same rig, seed and rate, same samples).
#
# usage: netns_partition_test.sh INGESTD ACQUIRE MODALAB QOS_DIR
# Exit 0 pass, 1 fail, 2 usage, 77 skipped (no network namespaces here). Domain 53.
# MODALAB_TEST_KEEP=1 keeps the temporary directory.
set -euo pipefail
source "$(dirname "$0")/lib.sh"

deploy_test_args "$@"
DOMAIN=53
PARTITION="netns-partition-$$-$RANDOM"
LIFETIME=170
PORT=11811
CUT_AT=8 CUT_FOR=30 SECONDS_OF_RUN=40

unset_dds_environment
WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-netns-partition.XXXXXX")
cd "$WORK"
cleanup_on_exit remove_two_hosts

make_two_hosts
STORE="$WORK/store.db"
start_lab_in_a "$STORE"

# Samples of run RUN stored contiguously from sample 0, read from the store file (no DDS).
stored_samples() { sqlite3 -readonly "$STORE" "SELECT contiguous_samples FROM runs WHERE run_id = '$1'" 2>/dev/null; }
command -v sqlite3 >/dev/null || fail "sqlite3 not found (Debian package sqlite3, deploy/install-deps.sh)"

SEPARATE_STDOUT=1 start acquire INT ip netns exec "$NS_B" "$ACQUIRE" "${dds[@]}" \
  simulate lumped3 --run cut1 --seconds "$SECONDS_OF_RUN" --realtime --timeout 90 --json
acquire_pid=${pids[-1]}
sleep "$CUT_AT"
kill -0 "$acquire_pid" 2>/dev/null || fail "modalab-acquire ended before the cut"
partition
log "link cut at ${CUT_AT} s"
sleep 2
at_cut=$(stored_samples cut1) rx_cut=$(link_bytes rx)
[ -n "$at_cut" ] && [ "$at_cut" -gt 0 ] || fail "nothing of cut1 was stored before the cut"
sleep $((CUT_FOR - 3))
before_heal=$(stored_samples cut1) rx_heal=$(link_bytes rx)
kill -0 "$acquire_pid" 2>/dev/null || fail "modalab-acquire gave up during the partition"
[ "$before_heal" = "$at_cut" ] || fail "the store grew from $at_cut to $before_heal samples while the link was down"
[ "$rx_heal" = "$rx_cut" ] || fail "$((rx_heal - rx_cut)) bytes crossed a link that was down"
heal
log "link up again after ${CUT_FOR} s; $at_cut samples stored at the cut"

rc=0
wait "$acquire_pid" || rc=$?
forget "$acquire_pid"
[ "$rc" -eq 0 ] || fail "modalab-acquire exited $rc after the partition healed"
grep -q '"window_full":true' "$WORK/acquire.out" || fail "the cut did not reach back to the acquisition (window never full)"
total=$((SECONDS_OF_RUN * 2048))
[ "$(stored_samples cut1)" = "$total" ] || fail "cut1 holds $(stored_samples cut1) samples, not $total"

# The same rig again in A, no network involved, and the two runs compared value by value.
rc=0
run "$WORK/ref.out" 60 ip netns exec "$NS_A" "$ACQUIRE" "${dds[@]}" simulate lumped3 --run ref1 --seconds "$SECONDS_OF_RUN" --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "the reference run exited $rc"
for r in cut1 ref1; do
  rc=0
  run "$WORK/export-$r.out" 60 "$MODALAB" export "$r" --store "$STORE" --format csv -o "$WORK/$r.csv" || rc=$?
  [ "$rc" -eq 0 ] || fail "export of $r exited $rc"
  grep -v '^#' "$WORK/$r.csv" >"$WORK/$r.values"
done
[ "$(wc -l <"$WORK/cut1.values")" -eq $((total + 1)) ] || fail "cut1.csv has $(wc -l <"$WORK/cut1.values") lines"
cmp -s "$WORK/cut1.values" "$WORK/ref1.values" || fail "cut1 differs from the same rig run without a network: $(cmp "$WORK/cut1.values" "$WORK/ref1.values" | head -1)"
blocks=$(( (total + 101) / 102 ))
counts=$(sqlite3 -readonly "$STORE" "SELECT count(*), count(DISTINCT sequence), max(sequence) FROM blocks WHERE run_id = 'cut1'")
[ "$counts" = "$blocks|$blocks|$((blocks - 1))" ] || fail "cut1's blocks (count|distinct|max) are $counts, not $blocks|$blocks|$((blocks - 1))"
log "PASS: cut1 ($total samples) streamed across a 30 s partition, stored whole, identical to the rig run without network"
