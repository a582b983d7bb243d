#!/usr/bin/env bash
# bench/dds_throughput.sh: raw DDS throughput of SampleBlocks between two processes on
# this host, no store (bench_dds_throughput, docs/benchmarks.md). A benchmark: it prints
# figures and never fails on them.
#
# Blocks are C channels x 512 float32 samples (10 ms at 51.2 kHz): 64 KiB = 32 ch,
# 256 KiB = 128 ch, 1 MiB = 512 ch, 2 MiB = 1024 ch, 4 MiB = 2048 ch. For each transport
# profile and block size the subscriber starts first, then the publisher writes as fast
# as RELIABLE KEEP_ALL (256 in flight) allows for --seconds. Profiles (MODALAB_QOS):
#   default      deploy/qos/modalab.xml: SHM (32 MiB segment) + UDPv4 (4 MiB buffers)
#   udp          bench/qos/udp-only.xml
#   shm          bench/qos/shm-only.xml (32 MiB segment)
#   shm512k      bench/qos/shm-default-segment.xml: SHM at Fast DDS's default 512 KiB
#                segment + UDPv4 (what the builtin transports give), 256 KiB and 1 MiB
#   shm512k-only bench/qos/shm-default-segment-only.xml: the same SHM without UDPv4
# then "paced" cases: the default profile at 100 blocks/s (the real-time rate of 10 ms
# blocks) for 1 MiB and 2 MiB, i.e. 512 and 1024 channels at 51.2 kHz, for latency and
# CPU when DDS is not saturated.
#
# Columns: MB/s and blocks/s as the subscriber received them (first to last block),
# complete = every sequence 0..N-1 arrived once, in order, and the end marker too;
# latency = receive time - sent_time_ns (median, p99, max); cpu % (100 = one core) of
# the publisher and the subscriber while streaming; refused = write() calls that found
# the writer's history full for its whole max_blocking_time (1 s); others % = the rest
# of the machine's busy time meanwhile (load of other work); load = 1-min load average
# before the case.
#
# Usage: bench/dds_throughput.sh [--seconds 8] [--out results.jsonl] [--repeat 1]
#          [--profiles "default udp shm shm512k shm512k-only paced"]
#          [--kib "64 256 1024 2048 4096"] [--bin build/bin] [--domain 220]
set -u -o pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
seconds=8
out=""
repeat=1
profiles="default udp shm shm512k shm512k-only paced"
kib_list="64 256 1024 2048 4096"
bin="$root/build/bin"
domain=220
samples=512

while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --profiles) profiles=$2; shift 2 ;;
    --kib) kib_list=$2; shift 2 ;;
    --bin) bin=$2; shift 2 ;;
    --domain) domain=$2; shift 2 ;;
    -h|--help) sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "dds_throughput.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
command -v jq >/dev/null || { echo "dds_throughput.sh: needs jq" >&2; exit 2; }
exe="$bin/bench_dds_throughput"
for i in $(seq 1 120); do [ -x "$exe" ] && break; sleep 1; done
[ -x "$exe" ] || { echo "dds_throughput.sh: no $exe (cmake --build build --target bench_dds_throughput)" >&2; exit 2; }

qos_of() {
  case "$1" in
    default|paced) echo "$root/deploy/qos/modalab.xml" ;;
    udp) echo "$here/qos/udp-only.xml" ;;
    shm) echo "$here/qos/shm-only.xml" ;;
    shm512k) echo "$here/qos/shm-default-segment.xml" ;;
    shm512k-only) echo "$here/qos/shm-default-segment-only.xml" ;;
    *) echo "dds_throughput.sh: unknown profile $1" >&2; exit 2 ;;
  esac
}
kib_of_profile() {
  case "$1" in
    shm512k|shm512k-only) echo "256 1024" ;;
    paced) echo "1024 2048" ;;
    *) echo "$kib_list" ;;
  esac
}

work=$(mktemp -d /tmp/modalab-dds-bench.XXXXXX)
sub_pid=""
cleanup() {
  [ -n "$sub_pid" ] && kill -INT "$sub_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

ncpu=$(nproc)
clk=$(getconf CLK_TCK)
machine_busy() { awk '/^cpu /{print $2+$3+$4+$7+$8+$9}' /proc/stat; }
echo "# dds_throughput: $(date -Is), $(uname -n), $ncpu cores; $seconds s per case; $exe"
echo "# blocks of C channels x $samples float32; cpu %: 100 = one core"
[ -n "$out" ] && echo "# JSON lines appended to $out"
printf '\n%-12s %6s %5s %8s %8s %5s %8s %8s %8s %5s %5s %7s %6s %5s\n' \
  profile KiB ch "MB/s" "blocks/s" compl "lat_med" "lat_p99" "lat_max" "pub%" "sub%" refused "othr%" load

n=0
for prof in $profiles; do
  qos=$(qos_of "$prof")
  for kib in $(kib_of_profile "$prof"); do
    for rep in $(seq 1 "$repeat"); do
      n=$((n + 1))
      ch=$((kib * 1024 / 4 / samples))
      part="bench-dds-$$-$n"
      rate=0
      [ "$prof" = paced ] && rate=100
      load=$(cut -d' ' -f1 /proc/loadavg)
      MODALAB_QOS=$qos "$exe" --sub --domain "$domain" --partition "$part" --timeout 30 \
        --label "$prof" >"$work/sub.json" 2>"$work/sub.err" &
      sub_pid=$!
      sleep 0.5
      m0=$(machine_busy); t0=$(date +%s.%N)
      # --kill-after: Fast DDS 2.9 can deadlock a publisher whose reader goes away while
      # its asynchronous writer is still sending (docs/benchmarks.md); do not hang on it.
      MODALAB_QOS=$qos timeout --signal=INT --kill-after=5 $((seconds * 2 + 40)) "$exe" --pub --domain "$domain" \
        --partition "$part" --channels "$ch" --samples "$samples" --seconds "$seconds" \
        --rate "$rate" --timeout 30 --label "$prof" >"$work/pub.json" 2>"$work/pub.err"
      prc=$?
      for i in $(seq 1 250); do kill -0 "$sub_pid" 2>/dev/null || break; sleep 0.1; done
      kill -INT "$sub_pid" 2>/dev/null
      wait "$sub_pid" 2>/dev/null
      sub_pid=""
      m1=$(machine_busy); t1=$(date +%s.%N)
      pub=$(grep -m1 '^{' "$work/pub.json" 2>/dev/null); [ -z "$pub" ] && pub='{}'
      sub=$(grep -m1 '^{' "$work/sub.json" 2>/dev/null); [ -z "$sub" ] && sub='{}'
      line=$(jq -c -n --argjson p "$pub" --argjson s "$sub" --arg prof "$prof" --arg qos "$qos" \
        --argjson kib "$kib" --argjson ch "$ch" --argjson samples "$samples" \
        --argjson rate "$rate" --argjson prc "$prc" --arg load "$load" --argjson secs "$seconds" \
        --argjson m0 "$m0" --argjson m1 "$m1" --argjson t0 "$t0" --argjson t1 "$t1" \
        --argjson clk "$clk" --argjson ncpu "$ncpu" --arg host "$(uname -n)" '
        (($t1 - $t0)) as $wall
        | {bench: "dds_throughput", host: $host, time: (now | todate), profile: $prof,
           qos: $qos, block_kib: $kib, channels: $ch, samples: $samples, rate: $rate,
           seconds: $secs, pub_exit: $prc,
           mb_per_s: ($s.mb_per_s // 0), blocks_per_s: ($s.blocks_per_s // 0),
           blocks: ($s.blocks // 0), pub_blocks: ($p.blocks // 0),
           pub_mb_per_s: ($p.mb_per_s // 0), complete: ($s.complete // false),
           missing: ($s.missing // null), out_of_order: ($s.out_of_order // null),
           latency_median_ms: ($s.latency_median_ms // null),
           latency_p99_ms: ($s.latency_p99_ms // null), latency_max_ms: ($s.latency_max_ms // null),
           cpu_pub_pct: ($p.cpu_pct // null), cpu_sub_pct: ($s.cpu_pct // null),
           write_refused: ($p.write_refused // null), all_acknowledged: ($p.all_acknowledged // false),
           machine_busy_pct: (100 * ($m1 - $m0) / $clk / $wall / $ncpu),
           load1_before: ($load | tonumber), cores: $ncpu}
        | .cpu_others_pct = ([.machine_busy_pct
              - 100 * (($p.cpu_s // 0) + ($s.cpu_s // 0)) / $wall / $ncpu, 0] | max)')
      [ -n "$out" ] && echo "$line" >>"$out"
      echo "$line" | jq -r '[.profile, (.block_kib|tostring), (.channels|tostring),
          (.mb_per_s|round|tostring), (.blocks_per_s|round|tostring),
          (if .complete then "yes" else "NO" end),
          (.latency_median_ms // -1 | .*10|round/10|tostring),
          (.latency_p99_ms // -1 | .*10|round/10|tostring),
          (.latency_max_ms // -1 | round|tostring),
          (.cpu_pub_pct // -1 | round|tostring), (.cpu_sub_pct // -1 | round|tostring),
          (.write_refused // -1 | tostring), (.cpu_others_pct|round|tostring),
          (.load1_before|tostring)] | @tsv' |
        awk -F'\t' '{printf "%-12s %6s %5s %8s %8s %5s %8s %8s %8s %5s %5s %7s %6s %5s\n",
                     $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14}'
      if [ "$prc" = 124 ] || [ "$prc" = 137 ]; then
        echo "             publisher stopped by timeout (exit $prc): hung after streaming, see docs/benchmarks.md"
      fi
      if [ "$(echo "$line" | jq -r .complete)" != true ]; then
        echo "$line" | jq -r '"             incomplete: pub exit \(.pub_exit), sent \(.pub_blocks), received \(.blocks), missing \(.missing), out of order \(.out_of_order), all acknowledged \(.all_acknowledged)"'
        tail -2 "$work/pub.err" "$work/sub.err" 2>/dev/null | sed 's/^/             /'
      fi
    done
  done
done
