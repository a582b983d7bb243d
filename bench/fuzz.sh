#!/usr/bin/env bash
# Runs the libFuzzer harnesses (tests/fuzz, issue 15) and prints, per harness, the
# executions, the coverage and what was found. Builds them first (preset "fuzz": clang,
# ASan + UBSan, build-fuzz/). Every finding (crash, sanitizer report, timeout, out of
# memory; leak checking is off: it needs ptrace, which containers refuse) is copied
# to tests/data/fuzz/NAME/, where the ctest fuzz_replay_NAME replays it on every run:
# commit it with the fix.
#
# Usage: bench/fuzz.sh [--minutes 30] [--jobs 2] [HARNESS...]   (uff csv block_codec json recording)
# Working corpora stay in build-fuzz/corpus/NAME between runs (seeded from the
# repository's corpus and the real files). A benchmark: it prints figures and exits 0
# whatever it found (exit 2 on bad arguments or a failed build).
set -u -o pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
minutes=30
jobs=2
harnesses=()
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes|--jobs) [ $# -ge 2 ] || { echo "fuzz.sh: $1 needs a value" >&2; exit 2; }
      if [ "$1" = --minutes ]; then minutes=$2; else jobs=$2; fi
      shift 2 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    uff|csv|block_codec|json|recording) harnesses+=("$1"); shift ;;
    *) echo "fuzz.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
[ ${#harnesses[@]} -gt 0 ] || harnesses=(uff csv block_codec json recording)
case "$minutes" in ''|*[!0-9.]*) echo "fuzz.sh: --minutes must be a number" >&2; exit 2 ;; esac
awk -v m="$minutes" 'BEGIN { exit !(m * 60 >= 1) }' || { echo "fuzz.sh: --minutes must be at least 1/60" >&2; exit 2; }
# clang (Debian's, with libFuzzer): a benchmark's own tool, installed here, not by install-deps.
if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: installing clang (libFuzzer)" >&2
  $([ "$(id -u)" -eq 0 ] || echo sudo) apt-get install -y clang >/dev/null ||
    { echo "fuzz.sh: clang++ is missing and could not be installed (apt-get install clang)" >&2; exit 2; }
fi

cd "$root"
{ cmake --preset fuzz >/dev/null && cmake --build --preset fuzz >/dev/null; } ||
  { echo "fuzz.sh: the fuzz build failed (cmake --preset fuzz && cmake --build --preset fuzz)" >&2; exit 2; }
shared=$(cmake -LA -N build-fuzz 2>/dev/null | sed -n 's/^MODALAB_SHARED_DATA:PATH=//p')
seconds=$(awk -v m="$minutes" 'BEGIN { printf "%d", m * 60 }')

seeds() {  # the repository's corpus and real files for harness $1
  case "$1" in
    uff) echo "tests/data/fuzz/uff tests/data/uff_two_channel_58.uff tests/data/uff_modes_55.uff $shared/uff" ;;
    *) echo "tests/data/fuzz/$1" ;;
  esac
}

run_one() {
  local h=$1 work="build-fuzz/corpus/$1" log="build-fuzz/fuzz-$1.log" dict=""
  mkdir -p "$work"
  for s in $(seeds "$h"); do
    if [ -d "$s" ]; then find "$s" -maxdepth 1 -type f -exec cp -n {} "$work/" \; ; else cp -n "$s" "$work/" 2>/dev/null; fi
  done
  [ -f "tests/fuzz/$h.dict" ] && dict="-dict=tests/fuzz/$h.dict"
  # 2 GiB RSS, 10 s per input: beyond either is a finding too (an allocation a header asked
  # for, or a hang).
  ASAN_OPTIONS=detect_leaks=0 "build-fuzz/bin/fuzz_$h" $dict -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    -artifact_prefix="tests/data/fuzz/$h/finding-" "$work" >"$log" 2>&1
  local st=$?
  local done_line execs cov ft corp
  done_line=$(grep -aE '^#[0-9]+[[:space:]]+DONE' "$log" | tail -1)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(echo "$done_line" | sed -n 's/.*cov: \([0-9]*\).*/\1/p')
  ft=$(echo "$done_line" | sed -n 's/.*ft: \([0-9]*\).*/\1/p')
  corp=$(echo "$done_line" | sed -n 's/.*corp: \([0-9]*\).*/\1/p')
  local findings
  findings=$(find "tests/data/fuzz/$h" -name 'finding-*' -newer "$log.start" 2>/dev/null | wc -l)
  printf '%-12s %6s min %12s %8s %8s %8s %9s  %s\n' "$h" "$minutes" "${execs:-?}" "${cov:-?}" "${ft:-?}" \
    "${corp:-?}" "$findings" "$([ "$st" -eq 0 ] && echo clean || echo "stopped: see $log")"
}

printf '%-12s %10s %12s %8s %8s %8s %9s\n' harness time executions cov features corpus findings
active=0
for h in "${harnesses[@]}"; do
  touch "build-fuzz/fuzz-$h.log.start"
  run_one "$h" &
  active=$((active + 1))
  if [ "$active" -ge "$jobs" ]; then wait -n; active=$((active - 1)); fi
done
wait
exit 0
