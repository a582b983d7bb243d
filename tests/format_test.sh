#!/usr/bin/env bash
# Every C++ source of the project is as clang-format (.clang-format: Google style, 100
# columns) writes it. Fails naming each file that differs and the command that fixes it.
# Usage: format_test.sh SOURCE_DIR
set -u
root=${1:?usage: format_test.sh SOURCE_DIR}
command -v clang-format >/dev/null || { echo "clang-format is not installed (deploy/install-deps.sh installs it)"; exit 1; }
cd "$root" || exit 1
mapfile -t files < <(find core storage idl services clients tests bench \( -name '*.cc' -o -name '*.h' \) \
  -not -path 'tests/data/*' | sort)
status=0
for f in "${files[@]}"; do
  if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then
    echo "$f: not as clang-format writes it (clang-format -i $f)"
    status=1
  fi
done
[ "$status" -eq 0 ] && echo "all ${#files[@]} C++ sources are as clang-format writes them"
exit "$status"
