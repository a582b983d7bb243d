#!/usr/bin/env bash
# Prints, one a line, the Debian packages that own the shared libraries the given ELF
# binaries link directly (their DT_NEEDED entries). The Dockerfile's runtime stage
# installs exactly these (apt adds their own dependencies), so a binary that starts
# linking OpenCV or LAPACK needs no edit here. Fails when a library belongs to no
# package (a locally built library would be missing at run time).
set -euo pipefail
[ $# -gt 0 ] || { echo "usage: $0 ELF..." >&2; exit 2; }

for bin in "$@"; do
  needed=$(readelf -d "$bin" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
  # "libfoo.so.1 => /path/libfoo.so.1 (0x...)" for the libraries the loader resolves.
  ldd "$bin" | awk '$2 == "=>" {print $1, $3}' | while read -r soname path; do
    grep -qxF "$soname" <<<"$needed" || continue
    [ "$path" != "not" ] || { echo "$bin: $soname not found" >&2; exit 1; }
    real=$(realpath "$path")
    # Debian 12 is usr-merged: dpkg may know the file under /usr/lib or /lib.
    owner=$(dpkg -S "$real" 2>/dev/null || dpkg -S "${real#/usr}" 2>/dev/null ||
            dpkg -S "$path" 2>/dev/null || dpkg -S "${path#/usr}" 2>/dev/null) ||
      { echo "$bin: no Debian package owns $path ($real)" >&2; exit 1; }
    grep -v '^diversion' <<<"$owner" | head -n1 | cut -d: -f1
  done
done | sort -u
