#!/usr/bin/env bash
# `cmake --install` into a fresh prefix (what deploy/docker/Dockerfile does): every daemon
# (services/NAME/main.cc -> modalab-NAME), both clients and the QoS profiles the binaries
# look for beside themselves (PREFIX/share/modalab/qos) are installed, and each installed
# binary answers --help with exit 0.
#
# usage: install_test.sh BUILD_DIR SOURCE_DIR     Exit 0 pass, 1 fail, 2 usage.
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: install_test.sh BUILD_DIR SOURCE_DIR" >&2; exit 2; }
build=$1 source=$2
prefix=$(mktemp -d "${TMPDIR:-/tmp}/modalab-install-test.XXXXXX")
trap 'rm -rf "$prefix"' EXIT
fail() { echo "install_test: FAIL: $*" >&2; exit 1; }

cmake --install "$build" --prefix "$prefix" > "$prefix.log" 2>&1 ||
  { cat "$prefix.log" >&2; rm -f "$prefix.log"; fail "cmake --install $build failed"; }
rm -f "$prefix.log"

expected=(modalab modalab-acquire)
for main in "$source"/services/*/main.cc; do
  expected+=("modalab-$(basename "$(dirname "$main")")")
done
[ ${#expected[@]} -ge 7 ] || fail "found only ${#expected[@]} binaries to expect in $source"
for exe in "${expected[@]}"; do
  [ -x "$prefix/bin/$exe" ] || fail "$exe is not installed in $prefix/bin (CMakeLists.txt install(TARGETS ...))"
  "$prefix/bin/$exe" --help > /dev/null 2>&1 || fail "installed $exe --help exited $?"
done
for qos in "$source"/deploy/qos/*.xml; do
  [ -f "$prefix/share/modalab/qos/$(basename "$qos")" ] ||
    fail "$(basename "$qos") is not installed in $prefix/share/modalab/qos"
done
echo "install_test: ${#expected[@]} binaries and $(ls "$prefix/share/modalab/qos" | wc -l) QoS profiles installed; each answers --help"
