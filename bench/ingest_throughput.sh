#!/usr/bin/env bash
# bench/ingest_throughput.sh: how many 51.2 kHz float32 channels the acquire -> DDS ->
# ingestd -> SQLite path sustains in real time with zero loss (docs/benchmarks.md).
# A benchmark: it prints figures and never fails on them.
#
# For each block length (--block-ms) and fsync mode, channel counts in increasing order:
# a fresh store, modalab-ingestd on it, `modalab-acquire simulate synthetic:N --fs 51200
# --realtime` for --seconds, then SIGINT to ingestd and its "ingest figures" line. A
# series stops at the first count that is not sustained. Zero loss = acquire exit 0, the
# 256-block window never full, every block stored (blocks_stored = the run's blocks), no
# duplicates and no re-sends needed. A run still going --seconds/2 + 15 s after its
# real-time end is stopped (SIGINT) and counts as not sustained.
#
# MB/s = the stream's rate (channels x 51200 x 4 bytes); effMB/s = bytes stored / the
# acquire run's duration (which includes ~1 s of discovery and the final drain); lag_s =
# acquire's max_lag_s (worst delay of a block behind real time); lat = ingestd's
# publication -> commit latency, median and p99 (ms); pend = most unacknowledged blocks.
#
# CPU % = (utime + stime) / wall time of the acquire run, per process (100 % = one core):
# ingestd from /proc/PID/stat at the start and the end of the run; acquire from wait4's
# rusage of the exited process (/usr/bin/time: the same utime + stime /proc/PID/stat has,
# up to its exit). "mach %" = both together / nproc cores. "others %" = what every other
# process on the machine used meanwhile (/proc/stat busy time minus ours), in % of the
# machine: other work skews the figures; the load average is printed before each case.
#
# Usage: bench/ingest_throughput.sh [--seconds 30] [--out results.jsonl]
#          [--channels "64 128 256 512 768 1024 1536 2048"] [--block-ms "10 20"]
#          [--fsync "on off"] [--dir /work/tmp/modalab-bench] [--bin build/bin]
#          [--domain 200] [--window 256] [--keep-going] [--protection "none encrypt sign"]
# --window N is passed to modalab-acquire (most unacknowledged blocks; 256 by default);
# --keep-going runs the counts after a failure too; --protection runs each series
# unsecured (none) and/or in a lab secured by DDS Security (a keystore made here with
# `modalab security init --protection encrypt|sign`; ingestd and acquire as its identities).
# Column "prot" says which.
set -u -o pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
seconds=30
out=""
channels="64 128 256 512 768 1024 1536 2048"
block_ms_list="10 20"
fsync_list="on off"
dir=/work/tmp/modalab-bench
bin="$root/build/bin"
domain=200
keep_going=0
window=""
protection_list=none
fs=51200

usage() { sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --channels) channels=$2; shift 2 ;;
    --block-ms) block_ms_list=$2; shift 2 ;;
    --fsync) fsync_list=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --bin) bin=$2; shift 2 ;;
    --domain) domain=$2; shift 2 ;;
    --keep-going) keep_going=1; shift ;;
    --window) window=$2; shift 2 ;;
    --protection) protection_list=$2; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "ingest_throughput.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
command -v jq >/dev/null || { echo "ingest_throughput.sh: needs jq" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "ingest_throughput.sh: needs /usr/bin/time (package time)" >&2; exit 2; }

# The lead rebuilds the binaries at times: wait for them rather than fail.
wait_for_binaries() {
  local i
  for i in $(seq 1 120); do
    [ -x "$bin/modalab-ingestd" ] && [ -x "$bin/modalab-acquire" ] && return 0
    sleep 1
  done
  echo "ingest_throughput.sh: no modalab-ingestd/modalab-acquire in $bin" >&2
  exit 2
}
wait_for_binaries

mkdir -p "$dir"
work=$(mktemp -d "$dir/run.XXXXXX")
ingest_pid=""
cleanup() {
  if [ -n "$ingest_pid" ] && kill -0 "$ingest_pid" 2>/dev/null; then
    kill -INT "$ingest_pid" 2>/dev/null; sleep 1; kill -KILL "$ingest_pid" 2>/dev/null
  fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

ncpu=$(nproc)
clk=$(getconf CLK_TCK)
mount_info=$(findmnt -n -o SOURCE,FSTYPE,OPTIONS -T "$dir" | awk '{print $1" ("$2", "$3")"}')
fstype=$(findmnt -n -o FSTYPE -T "$dir")
echo "# ingest_throughput: $(date -Is), $(uname -n), $ncpu cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'))"
echo "# store directory $dir on $mount_info$([ "$fstype" = tmpfs ] && echo '  WARNING: tmpfs, not a disk')"
echo "# $seconds s per case at $fs Hz float32, realtime, acquire window ${window:-256} blocks; binaries $bin"
echo "# cpu %: 100 = one core; mach % = (ingestd + acquire) / $ncpu cores; others % = the rest of the machine's busy time"
[ -n "$out" ] && echo "# JSON lines appended to $out"

proc_ticks() { awk '{print $14 + $15}' "/proc/$1/stat" 2>/dev/null || echo 0; }
# busy jiffies of the whole machine (all but idle and iowait)
machine_busy() { awk '/^cpu /{print $2+$3+$4+$7+$8+$9}' /proc/stat; }

for prot in $protection_list; do
  case "$prot" in
    none) ;;
    encrypt|sign)
      "$bin/modalab" security init "$work/ks-$prot" --lab bench --protection "$prot" >/dev/null &&
        "$bin/modalab" security add "$work/ks-$prot" bench-stand --role acquire >/dev/null ||
        { echo "ingest_throughput.sh: could not make the $prot keystore" >&2; exit 2; } ;;
    *) echo "ingest_throughput.sh: --protection '$prot' is not none, encrypt or sign" >&2; exit 2 ;;
  esac
done

printf '\n%-7s %-5s %5s %5s %6s %7s %7s %6s %7s %7s %6s %6s %6s %5s %8s %8s %5s\n' \
  "prot" "fsync" "blkms" "ch" "KiB" "MB/s" "effMB/s" "0loss" "lag_s" "ingst%" "acq%" "mach%" "othr%" "load" "lat_med" "lat_p99" "pend"

case_no=0
summary=()

run_case() {  # fsync block_ms channels protection -> sets ok=1 when sustained
  local fsync=$1 bms=$2 ch=$3 prot=$4
  local sec_i=() sec_a=()
  if [ "$prot" != none ]; then
    sec_i=(--keystore "$work/ks-$prot" --identity ingestd)
    sec_a=(--keystore "$work/ks-$prot" --identity bench-stand)
  fi
  case_no=$((case_no + 1))
  wait_for_binaries
  local part="bench-ingest-$$-$case_no"
  local store="$work/store-$case_no.db"
  local ilog="$work/ingest-$case_no.log" ajson="$work/acquire-$case_no.json"
  local alog="$work/acquire-$case_no.err" atime="$work/acquire-$case_no.time"
  rm -f "$store" "$store-wal" "$store-shm"
  local load
  load=$(cut -d' ' -f1 /proc/loadavg)
  local nofsync=() win=()
  [ "$fsync" = off ] && nofsync=(--no-fsync)
  [ -n "$window" ] && win=(--window "$window")
  "$bin/modalab-ingestd" --domain "$domain" --partition "$part" --store "$store" \
    "${nofsync[@]}" "${sec_i[@]}" >"$ilog" 2>&1 &
  ingest_pid=$!
  local i
  for i in $(seq 1 100); do
    grep -q "ready on domain" "$ilog" 2>/dev/null && break
    kill -0 "$ingest_pid" 2>/dev/null || break
    sleep 0.1
  done
  local i0 m0 t0 t1 i1 m1
  i0=$(proc_ticks "$ingest_pid"); m0=$(machine_busy); t0=$(date +%s.%N)
  # A run that ends this far behind real time has failed anyway: stop it (SIGINT, so it
  # still prints its summary) instead of waiting for it to catch up.
  local limit=$((seconds + 15 + seconds / 2))
  /usr/bin/time -f "%U %S %e" -o "$atime" timeout --signal=INT --kill-after=20 "$limit" \
    "$bin/modalab-acquire" --domain "$domain" --partition "$part" "${sec_a[@]}" \
    simulate "synthetic:$ch" --fs "$fs" --run "bench-$ch-$bms" --seconds "$seconds" \
    --realtime --block-ms "$bms" "${win[@]}" --json --quiet >"$ajson" 2>"$alog"
  local arc=$?
  t1=$(date +%s.%N); i1=$(proc_ticks "$ingest_pid"); m1=$(machine_busy)
  kill -INT "$ingest_pid" 2>/dev/null
  for i in $(seq 1 100); do kill -0 "$ingest_pid" 2>/dev/null || break; sleep 0.1; done
  kill -KILL "$ingest_pid" 2>/dev/null
  wait "$ingest_pid" 2>/dev/null
  ingest_pid=""
  local figures acq
  figures=$(grep -o 'ingest figures: .*' "$ilog" | tail -1 | sed 's/^ingest figures: //')
  [ -z "$figures" ] && figures='{}'
  acq=$(grep -m1 '^{' "$ajson" 2>/dev/null)
  [ -z "$acq" ] && acq='{}'
  local cpu_acq
  cpu_acq=$(awk 'NF==3 && $1 ~ /^[0-9.]+$/ {print $1 + $2}' "$atime" 2>/dev/null | tail -1)
  [ -z "$cpu_acq" ] && cpu_acq=0
  rm -f "$store" "$store-wal" "$store-shm"
  local line
  line=$(jq -c -n --argjson a "$acq" --argjson f "$figures" \
    --arg fsync "$fsync" --arg prot "$prot" --argjson bms "$bms" --argjson ch "$ch" --argjson fs "$fs" \
    --argjson secs "$seconds" --argjson arc "$arc" --arg load "$load" \
    --argjson t0 "$t0" --argjson t1 "$t1" --argjson i0 "$i0" --argjson i1 "$i1" \
    --argjson m0 "$m0" --argjson m1 "$m1" --argjson clk "$clk" --argjson ncpu "$ncpu" \
    --argjson cpu_acq "$cpu_acq" --arg window "${window:-256}" --arg fstype "$fstype" --arg host "$(uname -n)" '
    def a(k; d): if ($a | has(k)) then $a[k] else d end;
    def f(k; d): if ($f | has(k)) then $f[k] else d end;
    ($t1 - $t0) as $wall
    | (($i1 - $i0) / $clk) as $cpu_ing
    | (($m1 - $m0) / $clk - $cpu_ing - $cpu_acq) as $cpu_other
    | (($fs * $bms / 1000) | round) as $bs
    | (($secs * $fs / $bs) | ceil) as $blocks
    | {bench: "ingest_throughput", host: $host, time: (now | todate),
       fsync: $fsync, protection: $prot, block_ms: $bms, channels: $ch, sample_rate_hz: $fs, seconds: $secs,
       block_samples: $bs, block_kib: ($ch * $bs * 4 / 1024), blocks: $blocks,
       nominal_mb_per_s: ($ch * $fs * 4 / 1e6),
       acquire_exit: (if $arc == 124 then "stopped" else a("exit_code"; $arc) end),
       blocks_sent: a("blocks_sent"; 0), blocks_stored: f("blocks_stored"; 0),
       duplicates: f("duplicates"; 0), resent: a("resent"; 0),
       window_full: a("window_full"; null), max_pending: a("max_pending"; null),
       max_lag_s: a("max_lag_s"; null), acquire_seconds: a("seconds"; null),
       mb_per_s: (if a("seconds"; 0) > 0 then f("bytes"; 0) / 1e6 / $a.seconds else 0 end),
       batches: f("batches"; 0),
       latency_median_ms: (f("latency"; {}) | .median_ms), latency_p99_ms: (f("latency"; {}) | .p99_ms),
       latency_max_ms: (f("latency"; {}) | .max_ms),
       receive_latency_median_ms: (f("receive_latency"; {}) | .median_ms),
       receive_latency_p99_ms: (f("receive_latency"; {}) | .p99_ms),
       max_pending_bytes: f("max_pending_bytes"; null),
       wall_s: $wall, cpu_ingestd_pct: (100 * $cpu_ing / $wall),
       cpu_acquire_pct: (100 * $cpu_acq / $wall),
       cpu_machine_pct: (100 * ($cpu_ing + $cpu_acq) / $wall / $ncpu),
       cpu_others_pct: (100 * ([$cpu_other, 0] | max) / $wall / $ncpu),
       load1_before: ($load | tonumber), cores: $ncpu, store_fs: $fstype,
       window: ($window | tonumber)}
    | .zero_loss = (.acquire_exit == 0 and .window_full == false and .blocks_stored == .blocks
                    and .blocks_sent == .blocks and .duplicates == 0 and .resent == 0)')
  [ -n "$out" ] && echo "$line" >>"$out"
  echo "$line" | jq -r '[.protection, .fsync, (.block_ms|tostring), (.channels|tostring),
      (.block_kib|floor|tostring), (.nominal_mb_per_s*10|round/10|tostring),
      (.mb_per_s*10|round/10|tostring),
      (if .zero_loss then "yes" else "NO" end), (.max_lag_s // -1 | .*1000|round/1000|tostring),
      (.cpu_ingestd_pct|round|tostring), (.cpu_acquire_pct|round|tostring),
      (.cpu_machine_pct|round|tostring), (.cpu_others_pct|round|tostring),
      (.load1_before|tostring),
      (.latency_median_ms // -1 | round|tostring), (.latency_p99_ms // -1 | round|tostring),
      (.max_pending // -1 | tostring)] | @tsv' |
    awk -F'\t' '{printf "%-7s %-5s %5s %5s %6s %7s %7s %6s %7s %7s %6s %6s %6s %5s %8s %8s %5s\n",
                 $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17}'
  if [ "$(echo "$line" | jq -r .zero_loss)" != true ]; then
    [ "$(echo "$line" | jq -r .acquire_exit)" = stopped ] &&
      echo "       stopped after $limit s: more than $((limit - seconds)) s behind real time"
    echo "$line" | jq -r '"       not sustained: acquire exit \(.acquire_exit), window_full \(.window_full), stored \(.blocks_stored)/\(.blocks), sent \(.blocks_sent), duplicates \(.duplicates), resent \(.resent)"'
    [ -s "$alog" ] && sed 's/^/       acquire: /' "$alog" | tail -3
    ok=0
  else
    ok=1
  fi
}

for prot in $protection_list; do
  for bms in $block_ms_list; do
    for fsync in $fsync_list; do
      best=none
      for ch in $channels; do
        ok=0
        run_case "$fsync" "$bms" "$ch" "$prot"
        if [ "$ok" = 1 ]; then
          best=$ch
        elif [ "$keep_going" = 0 ]; then
          break
        fi
      done
      summary+=("protection $prot, block ${bms} ms, fsync $fsync: highest channel count sustained with zero loss: $best")
    done
  done
done
echo
printf '%s\n' "${summary[@]}"
