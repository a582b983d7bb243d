#!/usr/bin/env bash
# Installs exactly the Debian 12 packages modalab builds, tests and runs with
# (../DESIGN.md "Dependencies"). Idempotent: re-running it on a ready machine only
# checks. Needs root (or sudo) and Debian's package archive.
set -euo pipefail

packages=(
  build-essential cmake ninja-build ccache pkg-config git clang-format
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools
  libeigen3-dev liblapacke-dev libopenblas-dev libfftw3-dev
  libopencv-dev
  libsqlite3-dev sqlite3 zlib1g-dev
  libssl-dev openssl
  nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev
  libceres-dev
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  cyclonedds-dev cyclonedds-tools
  iproute2 procps tcpdump faketime
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
