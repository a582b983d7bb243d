#!/usr/bin/env bash
# bench/soak.sh: hours of a lab's day on one machine (issue 15). A benchmark: it prints
# figures and never fails on them.
#
# modalab-ingestd takes --channels x --fs (64 x 51.2 kHz: 13.1 MB/s) in real time from
# modalab-acquire simulate synthetic:N, one run of --run-seconds after another, while
#   - an export client loops (modalab export of a side run over DDS, every 20 s),
#   - a fit client loops (modalab fit run:soak-side --method ssi via modalab-modald, every 60 s),
#   - modalab echo acks subscribes for the whole soak,
#   - ingestd is killed with SIGKILL every --kill-every seconds and restarted 1 s later.
# Each finished run is checked bit for bit against its deterministic generator
# (bench_soak_check), and deleted once --keep-runs newer ones are stored, so that the
# store stays bounded (freed pages are reused) and the disk holds hours of data.
#
# Each minute: RSS (kB), open files and threads of ingestd, modald, echo and the current
# acquire; the store's file and WAL sizes, its used and free pages and the data its runs
# hold. Columns go to DIR/soak.csv; the report (per hour and overall) to stdout and
# DIR/report.txt. Binaries are copied to DIR/bin at the start: a rebuild meanwhile does
# not change what is soaked.
#
# Usage: bench/soak.sh [--hours 2] [--channels 64] [--fs 51200] [--run-seconds 120]
#          [--kill-every 600] [--keep-runs 4] [--dir /work/tmp/modalab-soak]
#          [--bin build/bin] [--domain 201]
set -u -o pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
hours=2
channels=64
fs=51200
run_seconds=120
kill_every=600
keep_runs=4
dir=/work/tmp/modalab-soak
src_bin="$root/build/bin"
domain=201

usage() { sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --hours) hours=$2; shift 2 ;;
    --channels) channels=$2; shift 2 ;;
    --fs) fs=$2; shift 2 ;;
    --run-seconds) run_seconds=$2; shift 2 ;;
    --kill-every) kill_every=$2; shift 2 ;;
    --keep-runs) keep_runs=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --bin) src_bin=$2; shift 2 ;;
    --domain) domain=$2; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "soak.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
for n in "$hours" "$channels" "$fs" "$run_seconds" "$kill_every" "$keep_runs" "$domain"; do
  [[ "$n" =~ ^[0-9]+([.][0-9]+)?$ ]] || { echo "soak.sh: '$n' is not a number (--help)" >&2; exit 2; }
done
command -v jq >/dev/null || { echo "soak.sh: needs jq" >&2; exit 2; }
for b in modalab modalab-ingestd modalab-acquire modalab-modald bench_soak_check; do
  [ -x "$src_bin/$b" ] || { echo "soak.sh: no $b in $src_bin (build first)" >&2; exit 2; }
done

mkdir -p "$dir"
rm -rf "$dir/bin" "$dir/store" "$dir/logs" "$dir/stop" "$dir"/*.jsonl "$dir"/*.status "$dir"/*.txt "$dir/acquire.failures"
mkdir -p "$dir/bin" "$dir/store" "$dir/logs"
for b in modalab modalab-ingestd modalab-acquire modalab-modald bench_soak_check; do cp "$src_bin/$b" "$dir/bin/"; done
[ -f "$src_bin/modalab.xml" ] && cp "$src_bin/modalab.xml" "$dir/bin/"
bin="$dir/bin"
store="$dir/store/soak.db"
logs="$dir/logs"
csv="$dir/soak.csv"
report="$dir/report.txt"
part="soak-$$"
dds=(--domain "$domain" --partition "$part")
end=$(( $(date +%s) + ${hours%.*} * 3600 + $(awk -v h="$hours" 'BEGIN{printf "%d", (h - int(h)) * 3600}') ))

pids=()
ingest_pid=""
cleanup() {
  trap - EXIT INT TERM
  local acq
  acq=$(cat "$dir/acquire.pid" 2>/dev/null)
  touch "$dir/stop"
  # The loops' clients in flight (export, fit, acquire) first, then the loops and services.
  for p in "${pids[@]}"; do pkill -INT -P "$p" 2>/dev/null; done
  for p in "${pids[@]}" $ingest_pid $acq; do kill -INT "$p" 2>/dev/null; done
  sleep 2
  for p in "${pids[@]}"; do pkill -KILL -P "$p" 2>/dev/null; done
  for p in "${pids[@]}" $ingest_pid $acq; do kill -KILL "$p" 2>/dev/null; done
  wait 2>/dev/null
}
trap cleanup EXIT
trap 'exit 130' INT TERM

start_ingest() {
  "$bin/modalab-ingestd" "${dds[@]}" --store "$store" >>"$logs/ingestd.log" 2>&1 &
  ingest_pid=$!
  echo "$ingest_pid" >"$dir/ingest.pid"
}
stat_of() {  # PID -> "rss_kB fds threads" (or "- - -" when gone)
  local p=$1
  if [ -n "$p" ] && [ -r "/proc/$p/status" ]; then
    local rss thr fds
    rss=$(awk '/^VmRSS/{print $2}' "/proc/$p/status")
    thr=$(awk '/^Threads/{print $2}' "/proc/$p/status")
    fds=$(ls "/proc/$p/fd" 2>/dev/null | wc -l)
    echo "${rss:--} $fds ${thr:--}"
  else
    echo "- - -"
  fi
}
size_of() { stat -c %s "$1" 2>/dev/null || echo 0; }

echo "# soak: $(date -Is), $(uname -n), $(nproc) cores; $hours h of $channels ch x $fs Hz real time" \
     "($(awk -v c="$channels" -v f="$fs" 'BEGIN{printf "%.1f", c*f*4/1e6}') MB/s), runs of $run_seconds s," \
     "kill -9 of ingestd every $kill_every s, $keep_runs runs kept; store $store on" \
     "$(findmnt -n -o SOURCE,FSTYPE -T "$dir/store" | tr '\n' ' ')" | tee "$report"

start_ingest
"$bin/modalab-modald" "${dds[@]}" --store "$store" >"$logs/modald.log" 2>&1 &
modald_pid=$!; pids+=("$modald_pid")
sleep 2
"$bin/modalab-acquire" "${dds[@]}" simulate lumped3 --run soak-side --seconds 60 --fs 2048 --noise 2 --quiet \
  >"$logs/side.log" 2>&1 || { echo "soak.sh: the side run could not be stored (see $logs/side.log)" >&2; exit 1; }
"$bin/modalab" "${dds[@]}" echo acks --json >/dev/null 2>"$logs/echo.log" &
echo_pid=$!; pids+=("$echo_pid")

# The export and fit clients, looping until the end; a line per failure.
( while [ "$(date +%s)" -lt "$end" ]; do
    if "$bin/modalab" "${dds[@]}" export soak-side --format uff58b -o "$dir/side.uff" --timeout 60 >>"$logs/export.log" 2>&1
    then echo ok; else echo "failed $(date -Is)"; fi
    sleep 20
  done >"$dir/export.status" ) &
pids+=($!)
( while [ "$(date +%s)" -lt "$end" ]; do
    if "$bin/modalab" "${dds[@]}" fit run:soak-side --method ssi --order 4:20 --json --timeout 120 >/dev/null 2>>"$logs/fit.log"
    then echo ok; else echo "failed $(date -Is)"; fi
    sleep 60
  done >"$dir/fit.status" ) &
pids+=($!)

# The acquisition: run after run until the end; each checked bit for bit, then the
# oldest beyond --keep-runs deleted.
( n=0
  while [ "$(date +%s)" -lt "$end" ]; do
    n=$((n + 1))
    for attempt in 1 2 3; do  # a run that gives up (exit 5) is resumed with the same source
      "$bin/modalab-acquire" "${dds[@]}" simulate "synthetic:$channels" --fs "$fs" --seconds "$run_seconds" \
        --seed "$n" --run "soak-$n" --source soak-stand --realtime --timeout 120 --quiet --json \
        >"$logs/acquire-$n.json" 2>>"$logs/acquire.log" &
      echo $! >"$dir/acquire.pid"
      wait $!
      rc=$?
      [ $rc -eq 0 ] && break
      [ -e "$dir/stop" ] || [ "$(date +%s)" -ge "$end" ] && break  # stopped at the end, not a failure
      echo "run soak-$n: acquire exit $rc (attempt $attempt) $(date -Is)" >>"$dir/acquire.failures"
    done
    # A run interrupted by the end of the soak is not checked: it is not whole.
    { [ -e "$dir/stop" ] || [ "$(date +%s)" -ge "$end" ]; } && [ "$rc" -ne 0 ] && break
    check=$("$bin/bench_soak_check" "$store" "soak-$n" "synthetic:$channels" "$fs" "$run_seconds" "$n")
    acq=$(tail -1 "$logs/acquire-$n.json" 2>/dev/null)
    jq -e . >/dev/null 2>&1 <<<"$acq" || acq='{}'
    echo "$check" | jq -c --argjson rc "$rc" --argjson acq "$acq" \
      '. + {acquire_exit: $rc, resent: ($acq.resent // null), max_lag_s: ($acq.max_lag_s // null), window_full: $acq.window_full}' \
      >>"$dir/runs.jsonl"
    old=$((n - keep_runs))
    if [ "$old" -ge 1 ]; then
      "$bin/bench_soak_check" "$store" "soak-$old" "synthetic:$channels" "$fs" "$run_seconds" "$old" --delete \
        >>"$dir/deleted.jsonl" 2>&1
    fi
  done ) &
acq_loop=$!; pids+=("$acq_loop")

# The killer and the sampler, in this shell.
echo "t_s,ingest_rss_kB,ingest_fds,ingest_threads,modald_rss_kB,modald_fds,modald_threads,echo_rss_kB,echo_fds,echo_threads,acquire_rss_kB,acquire_fds,acquire_threads,db_bytes,wal_bytes,used_bytes,free_bytes,data_bytes,kills" >"$csv"
t_start=$(date +%s)
next_kill=$((t_start + kill_every))
next_sample=$t_start
kills=0
while [ "$(date +%s)" -lt "$end" ]; do
  now=$(date +%s)
  if [ "$now" -ge "$next_kill" ]; then
    echo "$(stat_of "$ingest_pid") $(date -Is)" >>"$dir/ingest-before-kill.txt"
    kill -KILL "$ingest_pid" 2>/dev/null
    wait "$ingest_pid" 2>/dev/null
    kills=$((kills + 1))
    sleep 1
    start_ingest
    next_kill=$((next_kill + kill_every))
  fi
  if [ "$now" -ge "$next_sample" ]; then
    acq_pid=$(cat "$dir/acquire.pid" 2>/dev/null)
    st=$("$bin/bench_soak_check" --stats "$store" 2>/dev/null || echo '{}')
    used=$(echo "$st" | jq '(.pages - .free_pages) * .page_size // 0')
    free=$(echo "$st" | jq '.free_pages * .page_size // 0')
    data=$(echo "$st" | jq '.data_bytes // 0')
    echo "$((now - t_start)),$(stat_of "$ingest_pid" | tr ' ' ','),$(stat_of "$modald_pid" | tr ' ' ','),$(stat_of "$echo_pid" | tr ' ' ','),$(stat_of "$acq_pid" | tr ' ' ','),$(size_of "$store"),$(size_of "$store-wal"),$used,$free,$data,$kills" >>"$csv"
    next_sample=$((next_sample + 60))
  fi
  kill -0 "$ingest_pid" 2>/dev/null || { echo "ingestd died on its own $(date -Is)" >>"$dir/ingest-deaths.txt"; start_ingest; }
  sleep 1
done
touch "$dir/stop"
kill -INT "$(cat "$dir/acquire.pid" 2>/dev/null)" 2>/dev/null  # the run in flight is left unchecked
wait "$acq_loop" 2>/dev/null
sleep 3

# The report: per hour and overall, after a warm-up of 10 minutes (or a sixth of a shorter soak).
{
  echo
  echo "runs: $(cat "$dir/runs.jsonl" 2>/dev/null | wc -l) finished, $(jq -s 'map(select(.bit_exact)) | length' "$dir/runs.jsonl" 2>/dev/null) bit-exact against their generator," \
       "$(jq -s 'map(select(.bit_exact | not)) | length' "$dir/runs.jsonl" 2>/dev/null) not; acquire retries: $(cat "$dir/acquire.failures" 2>/dev/null | wc -l);" \
       "blocks re-sent: $(jq -s 'map(.resent // 0) | add' "$dir/runs.jsonl" 2>/dev/null); windows full: $(jq -s 'map(select(.window_full == true)) | length' "$dir/runs.jsonl" 2>/dev/null)"
  echo "ingestd killed $kills times, died on its own $(cat "$dir/ingest-deaths.txt" 2>/dev/null | wc -l) times;" \
       "exports $(grep -c '^ok' "$dir/export.status") ok / $(grep -c '^failed' "$dir/export.status") failed;" \
       "fits $(grep -c '^ok' "$dir/fit.status") ok / $(grep -c '^failed' "$dir/fit.status") failed"
  echo "ingestd just before each kill (RSS kB, files, threads):"
  sed 's/^/  /' "$dir/ingest-before-kill.txt" 2>/dev/null
  echo
  awk -F, -v warm="$(( (end - t_start) / 6 < 600 ? (end - t_start) / 6 : 600 ))" '
    NR == 1 { for (i = 1; i <= NF; i++) name[i] = $i; next }
    $1 >= warm {
      h = int($1 / 3600)
      for (i = 2; i <= NF; i++) if ($i != "-") {
        if (!(h SUBSEP i in first)) first[h, i] = $i
        last[h, i] = $i
        if (!(h SUBSEP i in mx) || $i + 0 > mx[h, i]) mx[h, i] = $i + 0
        if (!(h SUBSEP i in mn) || $i + 0 < mn[h, i]) mn[h, i] = $i + 0
        if (!(i in gfirst)) gfirst[i] = $i
        glast[i] = $i
        if (!(i in gmx) || $i + 0 > gmx[i]) gmx[i] = $i + 0
        if (!(i in gmn) || $i + 0 < gmn[i]) gmn[i] = $i + 0
      }
      if (h > maxh) maxh = h
    }
    END {
      printf "%-16s", "after warm-up"
      for (h = 0; h <= maxh; h++) printf "  %-27s", "hour " h + 1 " first/min/max/last"
      printf "  %s\n", "overall first/min/max/last"
      for (i = 2; i <= length(name); i++) {
        printf "%-16s", name[i]
        for (h = 0; h <= maxh; h++) printf "  %-27s", first[h, i] "/" mn[h, i] "/" mx[h, i] "/" last[h, i]
        printf "  %s/%s/%s/%s\n", gfirst[i], gmn[i], gmx[i], glast[i]
      }
    }' "$csv"
  echo
  awk -F, 'NR > 1 && $18 > 0 { r = $16 / $18; if (r > mx) mx = r; n++; s += r }
           END { if (n) printf "store used pages / data held: mean %.4f, max %.4f over %d samples\n", s / n, mx, n }' "$csv"
} | tee -a "$report"
