#!/usr/bin/env bash
# Large runs (issue 17): a run larger than the analysis host's memory, fitted piece by
# piece. Records the lumped5 rig (5 masses, random force; docs/rigs.md) at FS Hz for SECONDS
# through modalab-ingestd, then fits it by polymax with a modalab-modald that has a store
# of its own, so every sample crosses DDS from the shard, one "read_run" range per piece.
# Prints the run's size, the acquisition and fit times, the peak RSS of modald, ingestd and
# the CLI (/usr/bin/time -v), and the modes found beside the chain's exact ones. A
# benchmark: it prints figures and never fails on them.
#
#   bench/large_run.sh [BUILD_DIR] [SECONDS] [FS]
#   (defaults: build, 22000 s, 8192 Hz: 6 channels × 4 bytes × 180 M samples = 4.33 GB)
#   WORK=DIR keeps the store there (default a temporary directory, removed at the end).
set -euo pipefail
BUILD=$(realpath "${1:-build}")
SECONDS_RUN=${2:-22000}
FS=${3:-8192}
BIN="$BUILD/bin"
for b in modalab modalab-ingestd modalab-modald modalab-acquire; do
  [ -x "$BIN/$b" ] || { echo "no $BIN/$b: build first" >&2; exit 2; }
done
[ -x /usr/bin/time ] || { echo "/usr/bin/time not found (Debian package time)" >&2; exit 2; }
KEEP=${WORK:+1}
WORK=${WORK:-$(mktemp -d "${TMPDIR:-/tmp}/modalab-large-run.XXXXXX")}
mkdir -p "$WORK"
DOMAIN=$((150 + $$ % 50))
PART="large-$$"
DDS=(--domain "$DOMAIN" --partition "$PART")
pids=()
# Stops the services: /usr/bin/time ignores SIGINT while its child runs, so the child is told.
stop_services() {
  for p in "${pids[@]}"; do pkill -INT -P "$p" 2>/dev/null || true; done
  wait "${pids[@]}" 2>/dev/null || true
  pids=()
}
cleanup() {
  stop_services
  [ -n "$KEEP" ] || rm -rf "$WORK"
}
trap cleanup EXIT

# Peak RSS (MB) of a /usr/bin/time -v report.
peak_mb() { awk -F: '/Maximum resident set size/ { printf "%.0f", $2 / 1024 }' "$1"; }

/usr/bin/time -v -o "$WORK/ingestd.time" "$BIN/modalab-ingestd" "${DDS[@]}" --store "$WORK/shard.db" \
  >"$WORK/ingestd.log" 2>&1 &
pids+=($!)
/usr/bin/time -v -o "$WORK/modald.time" "$BIN/modalab-modald" "${DDS[@]}" --store "$WORK/modald.db" \
  >"$WORK/modald.log" 2>&1 &
pids+=($!)
sleep 2

bytes=$(awk -v s="$SECONDS_RUN" -v fs="$FS" 'BEGIN { printf "%.0f", s * fs * 6 * 4 }')
echo "recording lumped5 at $FS Hz for $SECONDS_RUN s: 6 channels, $(awk -v b="$bytes" 'BEGIN { printf "%.2f GB (%.2f GiB)", b / 1e9, b / 2^30 }') of samples"
t0=$(date +%s.%N)
"$BIN/modalab-acquire" "${DDS[@]}" simulate lumped5 --run big --seconds "$SECONDS_RUN" --fs "$FS" --noise 2 \
  --block-ms 100 --timeout 120 --quiet
t1=$(date +%s.%N)
echo "acquired and stored in $(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.0f", b - a }') s; store file $(du -h "$WORK/shard.db" | cut -f1)"

echo "fitting run:big (polymax, band 10-400 Hz) by a modald with its own store ..."
t0=$(date +%s.%N)
/usr/bin/time -v -o "$WORK/cli.time" "$BIN/modalab" "${DDS[@]}" fit run:big --method polymax --band 10:400 \
  --timeout 600 --json >"$WORK/fit.json" 2>"$WORK/fit.err" || { echo "the fit failed:"; tail -5 "$WORK/fit.err"; exit 1; }
t1=$(date +%s.%N)
fit_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.0f", b - a }')
stop_services

echo
echo "| what | figure |"
echo "|---|---|"
echo "| run | $(awk -v b="$bytes" 'BEGIN { printf "%.2f GB", b / 1e9 }') ($SECONDS_RUN s × $FS Hz × 6 channels, float32) |"
echo "| fit, wall time | $fit_s s |"
echo "| modald peak RSS | $(peak_mb "$WORK/modald.time") MB |"
echo "| ingestd peak RSS | $(peak_mb "$WORK/ingestd.time") MB |"
echo "| modalab (CLI) peak RSS | $(peak_mb "$WORK/cli.time") MB |"
echo
# The fit beside the chain's exact modes: the eigenvalues of its state matrix, the chain
# as docs/rigs.md states it (m_i = 1 + 0.25 i kg, k_i = 4e5 (1 + 0.1 i) N/m from mass i - 1
# or ground, c = 8 N s/m per spring, 20 N s/m more at the free end).
/usr/bin/python3 - "$WORK/fit.json" <<'EOF' || echo "(numpy not available: exact modes not computed)"
import json, sys
import numpy as np
fit = json.loads([l for l in open(sys.argv[1]) if l.startswith("{")][-1])
n = 5
M = np.diag([1 + 0.25 * i for i in range(n)])
K = np.zeros((n, n)); C = np.zeros((n, n))
for i in range(n):
    k = 4e5 * (1 + 0.1 * i)
    K[i, i] += k; C[i, i] += 8
    if i > 0:
        K[i - 1, i - 1] += k; K[i - 1, i] -= k; K[i, i - 1] -= k
        C[i - 1, i - 1] += 8; C[i - 1, i] -= 8; C[i, i - 1] -= 8
C[n - 1, n - 1] += 20
Mi = np.linalg.inv(M)
A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
lam = sorted([l for l in np.linalg.eigvals(A) if l.imag > 0], key=abs)
print(f"segment {fit['segment']['length']} samples ({fit['segment']['reason']}), {fit['averages']} averages, "
      f"{fit['samples_used']} samples per channel")
print("| mode | exact f, Hz | fitted f, Hz | error | exact ζ | fitted ζ | error |")
print("|---|---|---|---|---|---|---|")
for k, l in enumerate(lam):
    f, z = abs(l) / (2 * np.pi), -l.real / abs(l)
    m = min(fit["modes"], key=lambda m: abs(m["frequency_hz"] - f)) if fit["modes"] else None
    if m is None:
        print(f"| {k + 1} | {f:.4f} | - | - | {z:.5f} | - | - |"); continue
    print(f"| {k + 1} | {f:.4f} | {m['frequency_hz']:.4f} | {100 * (m['frequency_hz'] - f) / f:+.3f} % "
          f"| {z:.5f} | {m['damping_ratio']:.5f} | {100 * (m['damping_ratio'] - z) / z:+.1f} % |")
print(f"{len(fit['modes'])} modes fitted; stage seconds: {fit['seconds']}")
EOF
