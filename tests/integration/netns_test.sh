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
# log, fail, deploy_test_args, start, stop_all, run, wait_for, cleanup_on_exit, ...
source "$(dirname "$0")/lib.sh"

deploy_test_args "$@"
DOMAIN=52
PARTITION="netns-test-$$-$RANDOM"
RUN=ns1
LIFETIME=100  # no process of this test outlives it by more than this, whatever happens
PORT=11811  # fresh namespaces: the port is free

# Only the profile file given here may configure Fast DDS.
unset_dds_environment

WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-netns-test.XXXXXX")
cd "$WORK"  # Fast DDS also reads ./DEFAULT_FASTRTPS_PROFILES.xml: none here

cleanup_on_exit remove_two_hosts

# 1. The two hosts (skipped when this machine does not let us make them).
make_two_hosts

# 2. Host A: the Discovery Server and the ingest service; every participant its client.
start_lab_in_a "$WORK/store.db"

# 3. Host B: the run, then the CLI, all through the server in A.
rx0=$(link_bytes rx) tx0=$(link_bytes tx)
rc=0
run "$WORK/acquire.log" 60 ip netns exec "$NS_B" "$ACQUIRE" "${dds[@]}" \
  simulate lumped3 --run "$RUN" --seconds 2 --quiet --timeout 20 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab-acquire in $NS_B exited $rc"
rx1=$(link_bytes rx)

rc=0
run "$WORK/runs.json" 30 ip netns exec "$NS_B" "$MODALAB" "${dds[@]}" runs --json --timeout 10 || rc=$?
[ "$rc" -eq 0 ] || fail "modalab runs --json in $NS_B exited $rc"
check_runs_json "$RUN" "$WORK/runs.json"

tx1=$(link_bytes tx)
rc=0
run "$WORK/export.json" 40 ip netns exec "$NS_B" "$MODALAB" "${dds[@]}" export "$RUN" --format csv \
  -o "$WORK/$RUN.csv" --timeout 15 --json || rc=$?
[ "$rc" -eq 0 ] || fail "modalab export in $NS_B exited $rc"
tx2=$(link_bytes tx)
check_export "$WORK/export.json" "$WORK/$RUN.csv"

# 4. The samples (4 x 4096 float32 = 64 KiB) went B -> A over the link, and back A -> B.
payload=$((4 * 4096 * 4))
log "veth in $NS_A: $((rx1 - rx0)) bytes in during acquire, $((tx2 - tx1)) bytes out during export"
[ $((rx1 - rx0)) -gt "$payload" ] || fail "only $((rx1 - rx0)) bytes reached $NS_A during acquire"
[ $((tx2 - tx1)) -gt "$payload" ] || fail "only $((tx2 - tx1)) bytes left $NS_A during export"

log "PASS: run $RUN streamed from $NS_B, stored in $NS_A and exported back over UDP through the discovery server"
