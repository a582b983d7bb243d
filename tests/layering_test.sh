#!/usr/bin/env bash
# The layers of core/ (docs/architecture.md, "The layers"), checked: each folder includes
# only the core folders below it. Fails naming the file and line that includes upwards,
# e.g. core/signal including core/modal (the cycle session 15 removed by moving Dof).
# Usage: layering_test.sh SOURCE_DIR
set -u
root=${1:?usage: layering_test.sh SOURCE_DIR}
declare -A allowed=(
  [data]="detail"
  [detail]=""
  [linalg]="detail"
  [io]="data detail"
  [signal]="data detail io"
  [modal]="data detail io signal"
  [synthesis]="data detail io linalg modal signal"
  [control]="data detail io linalg"
  [reduction]="control data detail io linalg modal signal"
  [video]="data detail io"
  [sim]="control data detail io linalg modal signal synthesis"
)
status=0
for dir in "$root"/core/*/; do
  folder=$(basename "$dir")
  if [ -z "${allowed[$folder]+set}" ]; then
    echo "core/$folder: a folder the layers do not name (add it to tests/layering_test.sh and docs/architecture.md)"
    status=1
    continue
  fi
  while IFS=: read -r file line text; do
    used=$(sed -n 's|.*#include "core/\([a-z_]*\)/.*|\1|p' <<<"$text")
    [ -z "$used" ] || [ "$used" = "$folder" ] && continue
    if [[ " ${allowed[$folder]} " != *" $used "* ]]; then
      echo "${file#"$root"/}:$line: core/$folder includes core/$used, which is not below it"
      status=1
    fi
  done < <(grep -n '#include "core/' "$dir"* 2>/dev/null)
done
[ "$status" -eq 0 ] && echo "core's layers hold: every folder includes only the folders below it"
exit "$status"
