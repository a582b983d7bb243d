#!/usr/bin/env bash
# bench/peers/tracking_side_by_side.sh: modalab's point tracking and pyIDI's Lucas-Kanade on
# the same recording, one right after the other, one process each, with the ratio.
# bench_tracking renders a 2000 fps speckle recording of a vibrating beam (12-bit, noisy,
# exact sub-pixel motion), times its three methods, and writes the recording as a Photron
# .cih + 16-bit .mraw with the points and the true motion; pyidi_tracking.py runs pyIDI's
# LucasKanade (21 x 21 subsets, processes=1) on those files and reports its
# point-frames/s and RMS error against the same truth.
#
# pyIDI and pyMRAW are not Debian packages: give their sources (a checkout or the git
# directory `fetch` brings, e.g. /work/.mirror/ladisk+pyidi/repo). Their dependencies are
# Debian packages, installed here when missing (a benchmark dependency only, not in
# deploy/install-deps.sh); Debian's imageio 2.4 lacks the imageio.v2/v3 modules pyIDI
# imports for image and video input, so a shim that refuses to be used stands in (the
# benchmark reads .cih only). A benchmark: it prints figures and never fails on them.
#
# Usage: bench/peers/tracking_side_by_side.sh --pyidi DIR --pymraw DIR [--frames 1000]
#                                             [--points 64] [--build DIR] [--keep DIR]
set -u -o pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
pyidi=/work/.mirror/ladisk+pyidi/repo
pymraw=/work/.mirror/ladisk+pyMRAW/repo
frames=1000
points=64
build="$root/build"
keep=""
while [ $# -gt 0 ]; do
  case "$1" in
    --pyidi) pyidi=$2; shift 2 ;;
    --pymraw) pymraw=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --points) points=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --keep) keep=$2; shift 2 ;;
    -h|--help) sed -n '2,/^set -u/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "tracking_side_by_side.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done
if [ ! -x "$build/bin/bench_tracking" ]; then
  echo "tracking_side_by_side.sh: $build/bin/bench_tracking is missing: build the benchmarks first" >&2
  exit 2
fi
python=/usr/bin/python3  # Debian's, where apt installs the modules
if ! $python -c "import numpy, scipy, matplotlib, tqdm, numba, rich, psutil, xmltodict, cv2, tkinter" 2>/dev/null; then
  echo "# installing pyIDI's dependencies (Debian)"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q python3-numpy python3-scipy python3-matplotlib \
    python3-tqdm python3-numba python3-rich python3-psutil python3-xmltodict python3-opencv python3-tk \
    >/dev/null || { echo "tracking_side_by_side.sh: could not install the Python packages" >&2; exit 2; }
fi

if [ -n "$keep" ]; then dir=$keep; mkdir -p "$dir"; else dir=$(mktemp -d); trap 'rm -rf "$dir"' EXIT; fi
# The peers' sources: a git directory (exported) or a plain checkout.
export_source() {  # SRC PATH-IN-REPO DEST
  mkdir -p "$3"
  if [ -d "$1/.git" ] || git --git-dir="$1" rev-parse >/dev/null 2>&1; then
    local gd=$1; [ -d "$1/.git" ] && gd=$1/.git
    git --git-dir="$gd" archive HEAD "$2" | tar -x -C "$3"
  else
    cp -r "$1/$2" "$3/"
  fi
}
export_source "$pyidi" pyidi "$dir/src/pyidi" || { echo "tracking_side_by_side.sh: no pyIDI at $pyidi" >&2; exit 2; }
export_source "$pymraw" pyMRAW.py "$dir/src/pymraw" || { echo "tracking_side_by_side.sh: no pyMRAW at $pymraw" >&2; exit 2; }
mkdir -p "$dir/src/shim/imageio"
: > "$dir/src/shim/imageio/__init__.py"
for v in v2 v3; do
  printf 'def imread(*a, **k):\n    raise NotImplementedError("imageio shim: this benchmark reads .cih only")\nimopen = imiter = improps = immeta = imwrite = mimread = get_reader = imread\n' \
    > "$dir/src/shim/imageio/$v.py"
done

echo "# modalab (bench_tracking, one thread)"
"$build/bin/bench_tracking" --frames "$frames" --points "$points" --peer-dir "$dir/rec" | tee "$dir/modalab.txt"
echo
echo "# pyIDI $(sed -n 's/^__version__ = "\(.*\)"/\1/p' "$dir/src/pyidi/pyidi/__init__.py") LucasKanade (processes=1), same recording"
export PYTHONPATH="$dir/src/shim:$dir/src/pyidi:$dir/src/pymraw"
export NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
peer_default=$($python -W ignore "$here/pyidi_tracking.py" "$dir/rec" 2>/dev/null | grep '^pyidi-lk')
peer_loose=$($python -W ignore "$here/pyidi_tracking.py" "$dir/rec" --tol 1e-4 2>/dev/null | grep '^pyidi-lk')
ours=$(awk '$1 == "lk" {print $5, $6}' "$dir/modalab.txt")
printf '%-32s %14s %10s %10s\n' "Lucas-Kanade, 21 x 21 subsets" "point-frames/s" "RMS px" "modalab is"
printf '%-32s %14s %10s %10s\n' "modalab (tol 1e-4 px)" "${ours% *}" "${ours#* }" ""
for row in "pyIDI, its default tol 1e-8|$peer_default" "pyIDI, tol 1e-4|$peer_loose"; do
  label=${row%%|*}; line=${row#*|}
  if [ -z "$line" ]; then printf '%-32s %s\n' "$label" "(failed: run $here/pyidi_tracking.py by hand)"; continue; fi
  read -r _ _ _ _ rate rms <<<"$line"
  printf '%-32s %14s %10s %9.1fx\n' "$label" "$rate" "$rms" "$(echo "${ours% *} / $rate" | bc -l)"
done
