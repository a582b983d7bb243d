#!/usr/bin/env bash
# bench/run_all.sh: the whole benchmark matrix of docs/benchmarks.md, ~15-20 minutes on
# 2 cores: machine facts, bench_stage_costs, bench/dds_throughput.sh, then
# bench/ingest_throughput.sh. Prints the tables; every case is also a JSON line in --out.
# A benchmark: it prints figures and never fails on them.
#
# Usage: bench/run_all.sh [--out bench-results.jsonl] [--seconds 30] [--dds-seconds 8]
set -u -o pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
out="bench-results-$(date +%Y%m%d-%H%M%S).jsonl"
seconds=30
dds_seconds=8
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --dds-seconds) dds_seconds=$2; shift 2 ;;
    -h|--help) sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "run_all.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
dir=/work/tmp/modalab-bench
mkdir -p "$dir"
echo "# machine: $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')), $(free -g | awk '/^Mem:/{print $2}') GiB RAM, kernel $(uname -r)"
echo "# disk of $dir: $(findmnt -n -o SOURCE,FSTYPE -T "$dir"); uptime: $(uptime)"
echo "# sequential write with fsync: $(dd if=/dev/zero of="$dir/dd.tmp" bs=1M count=512 conv=fsync 2>&1 | tail -1 | sed 's/.*, //')," \
     "4 KiB O_DSYNC writes: $(dd if=/dev/zero of="$dir/dd.tmp" bs=4k count=200 oflag=dsync 2>&1 | tail -1 | awk -F', ' '{printf "%.2f ms each", $3 * 1000 / 200}')"
rm -f "$dir/dd.tmp"
echo
echo "## stage costs ($(uptime | sed 's/.*load/load/'))"
printf '%-6s %-8s %-20s %10s %10s %10s %8s\n' KiB side stage "cpu ms/blk" "wall ms" "MB/s/core" "ch/core"
for ch in 512 1024; do
  "$root/build/bin/bench_stage_costs" --channels "$ch" --blocks $((128 * 512 / ch)) --dir "$dir" --json |
    tee -a "$out" |
    jq -r '[(.block_kib|tostring), .side, .stage, (.cpu_ms_per_block*1000|round/1000|tostring),
            (.wall_ms_per_block*1000|round/1000|tostring), (.mb_per_s_per_core|round|tostring),
            (.channels_per_core|round|tostring)] | @tsv' |
    awk -F'\t' '{printf "%-6s %-8s %-20s %10s %10s %10s %8s\n", $1, $2, $3, $4, $5, $6, $7}'
done
echo
echo "## DDS alone"
"$here/dds_throughput.sh" --seconds "$dds_seconds" --out "$out"
echo
echo "## acquire -> DDS -> ingestd -> SQLite"
"$here/ingest_throughput.sh" --seconds "$seconds" --out "$out"
