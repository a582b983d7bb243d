#!/usr/bin/env bash
# bench/peers/side_by_side.sh: modalab and GNU Octave's control package (SLICOT) timed on
# the same models, one right after the other on this machine, with the ratio per case.
# bench_reduction and bench_control write every model they time (and their own timings)
# into a scratch directory; peer_reduction.m and peer_care.m read the same files in Octave and time
# hsvd, btamodred (square root, order 20) and care the same way (best of 5, 3 or 2 calls
# by size, one at the largest). Both run with the memory policy of the modalab daemons
# (glibc keeps freed blocks up to 32 MiB for reuse: MALLOC_MMAP_THRESHOLD_,
# MALLOC_TRIM_THRESHOLD_), since first-touch page faults of fresh n×n temporaries cost as
# much as the arithmetic on this VM at n ≤ 2000. Installs octave and octave-control from Debian when they are
# missing (a benchmark dependency only, not in deploy/install-deps.sh). A benchmark: it
# prints figures and never fails on them. Run it on an idle machine: the ratio of two
# noisy timings is noisier than either.
#
# Usage: bench/peers/side_by_side.sh [--sizes "100 400 1000 2000"] [--care "100 400 1000"]
#                                    [--care-modal "400 1000"] [--build DIR] [--keep DIR]
#   --sizes  reduction model sizes (modal and rotated), default "100 400 1000 2000"
#   --care   dense CARE sizes, default "100 400 1000"; "" skips CARE
#   --care-modal  CARE sizes of a lightly damped modal structure (m = 2), default "400 1000"
#   --build  the build tree with bin/bench_reduction, bin/bench_control (default build)
#   --keep   write the models and timings into DIR and keep them (default: a temporary
#            directory, removed at the end)
set -u -o pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
sizes="100 400 1000 2000"
care_sizes="100 400 1000"
care_modal="400 1000"
build="$root/build"
keep=""
while [ $# -gt 0 ]; do
  case "$1" in
    --sizes) sizes=$2; shift 2 ;;
    --care) care_sizes=$2; shift 2 ;;
    --care-modal) care_modal=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --keep) keep=$2; shift 2 ;;
    -h|--help) sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "side_by_side.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
for b in bench_reduction bench_control; do
  if [ ! -x "$build/bin/$b" ]; then
    echo "side_by_side.sh: $build/bin/$b is missing: build the benchmarks first (cmake --build --preset default)" >&2
    exit 2
  fi
done

# Octave and its control package: Debian packages, installed here, not by install-deps.
if ! command -v octave-cli >/dev/null || [ ! -d /usr/share/octave/packages ] ||
   ! ls -d /usr/share/octave/packages/control-* >/dev/null 2>&1; then
  echo "# installing octave and octave-control (Debian)"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends \
    octave octave-control >/dev/null || { echo "side_by_side.sh: could not install octave" >&2; exit 2; }
fi

if [ -n "$keep" ]; then
  dir=$keep
  mkdir -p "$dir"
  rm -f "$dir"/*.bin "$dir"/modalab.tsv "$dir"/octave.tsv
else
  dir=$(mktemp -d)
  trap 'rm -rf "$dir"' EXIT
fi

octave_version=$(octave-cli --no-gui --norc -q --eval 'pkg load control; printf("%s, control %s", version(), pkg("list"){cellfun(@(p) strcmp(p.name, "control"), pkg("list"))}.version)' 2>/dev/null)
blas=$(readlink -f /etc/alternatives/libblas.so.3-x86_64-linux-gnu 2>/dev/null || echo unknown)
echo "# machine: $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')), $(uptime | sed 's/.*load/load/')"
echo "# Octave $octave_version; BLAS of both: $blas; OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-default}"
echo "# models and timings in $dir"
echo

export MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=1073741824

echo "## modalab: bench_reduction $sizes"
# shellcheck disable=SC2086
"$build/bin/bench_reduction" --peer-dir "$dir" $sizes
if [ -n "$care_sizes$care_modal" ]; then
  echo
  echo "## modalab: bench_control $care_sizes --modal $care_modal"
  # shellcheck disable=SC2086
  "$build/bin/bench_control" --peer-dir "$dir" $care_sizes --modal $care_modal
fi
echo
echo "## Octave ($(uptime | sed 's/.*load/load/'))"
octave-cli --no-gui --norc -q "$here/peer_reduction.m" "$dir"
[ -n "$care_sizes$care_modal" ] && octave-cli --no-gui --norc -q "$here/peer_care.m" "$dir"

echo
echo "## side by side (seconds; speed-up = Octave / modalab)"
printf '%-22s %12s %12s %10s\n' case Octave modalab speed-up
awk -F'\t' '
  FNR == NR { ours[$1] = $2; order[++n] = $1; next }
  { peer[$1] = $2 }
  END {
    for (i = 1; i <= n; ++i) {
      c = order[i]
      if (c in peer)
        printf "%-22s %12.4g %12.4g %9.2fx\n", c, peer[c], ours[c], peer[c] / ours[c]
      else
        printf "%-22s %12s %12.4g %10s\n", c, "-", ours[c], "-"
    }
    for (c in peer) if (c ~ /^hsvdiff/) printf "%-22s max |HSV(Octave) - HSV(modalab)| / sigma_1 = %s\n", c, peer[c]
    for (c in peer) if (c ~ /^hinfdiff/) printf "%-22s H-inf error, modalab / Octave - 1 = %s\n", c, peer[c]
  }' "$dir/modalab.tsv" "$dir/octave.tsv"
