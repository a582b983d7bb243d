#!/usr/bin/env bash
# Discovery at scale (issue 17): N participants, one per process (bench_discovery), found
# by SIMPLE discovery (multicast announcements, every participant to every other) and
# through one and two Discovery Servers (each participant a CLIENT of the servers only);
# per case the time until every process has discovered all N - 1 others, the CPU all
# processes used, and the discovery traffic: the bytes and packets sent on the loopback
# of a network namespace of the case's own (nothing else runs there; UDPv4 only, so no
# shared memory hides traffic). A benchmark: it prints figures and never fails on them.
#
#   sudo bench/discovery_scale.sh [BUILD_DIR] [N]        (N default 100; root for the namespace)
#   CASES="simple one two" chooses the cases (SIMPLE, one server, two servers).
set -euo pipefail
BUILD=${1:-build}
N=${2:-100}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BENCH="$BUILD/bin/bench_discovery"
[ -x "$BENCH" ] || { echo "no $BENCH: build the benchmarks first" >&2; exit 2; }
command -v fast-discovery-server >/dev/null || { echo "fast-discovery-server not found (fastdds-tools)" >&2; exit 2; }
BENCH=$(realpath "$BENCH")
NS="modalab-disc-$$"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/modalab-discovery-scale.XXXXXX")
cleanup() {
  pkill -INT -f "fast-discovery-server -i [01] -l 127.0.0.1 -p 1181[45]" 2>/dev/null || true
  ip netns del "$NS" 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT
ip netns add "$NS" || { echo "cannot make a network namespace (root needed)" >&2; exit 2; }
in_ns() { ip netns exec "$NS" "$@"; }
in_ns ip link set lo up
in_ns ip link set lo multicast on
in_ns ip route add 224.0.0.0/4 dev lo  # SIMPLE's multicast announcements stay on lo
unset FASTRTPS_DEFAULT_PROFILES_FILE FASTDDS_DEFAULT_PROFILES_FILE ROS_DISCOVERY_SERVER MODALAB_QOS

# The client profile aimed at one server (127.0.0.1:11814) or two (and :11815), made as
# the integration tests make theirs (tests/integration/lib.sh).
QOS_DIR="$ROOT/deploy/qos"
source "$ROOT/tests/integration/lib.sh"
client_profile_servers "$WORK/one-server.xml" 127.0.0.1:11814
client_profile_servers "$WORK/two-servers.xml" 127.0.0.1:11814 127.0.0.1:11815

lo_tx() { in_ns cat /sys/class/net/lo/statistics/tx_bytes /sys/class/net/lo/statistics/tx_packets | tr '\n' ' '; }
start_server() {  # ID PORT PROFILE
  in_ns fast-discovery-server -i "$1" -l 127.0.0.1 -p "$2" -x "modalab_discovery_server@$3" >"$WORK/ds$1.log" 2>&1 &
  for _ in $(seq 50); do grep -q "Server is running" "$WORK/ds$1.log" && return 0; sleep 0.1; done
  echo "discovery server $1 did not start" >&2
  exit 1
}

results=()
run_case() {  # NAME PROFILE
  local name=$1 profile=$2 before after
  before=$(lo_tx)
  local out rc=0
  out=$(MODALAB_QOS="$profile" in_ns "$BENCH" --participants "$N" --domain 212 --timeout 180 --json) || rc=$?
  after=$(lo_tx)
  read -r b0 p0 <<<"$before"
  read -r b1 p1 <<<"$after"
  results+=("$name|$out|$((b1 - b0))|$((p1 - p0))|$rc")
  sleep 6  # the servers forget this case's participants (4 s lease) before the next
}

CASES=${CASES:-simple one two}
case " $CASES " in *" simple "*) run_case "SIMPLE (multicast)" "$ROOT/bench/qos/udp-only.xml" ;; esac
start_server 0 11814 "$WORK/one-server.xml"
case " $CASES " in *" one "*) run_case "1 Discovery Server" "$WORK/one-server.xml" ;; esac
start_server 1 11815 "$WORK/two-servers.xml"
case " $CASES " in *" two "*) run_case "2 Discovery Servers" "$WORK/two-servers.xml" ;; esac

echo "$N participants, one per process, UDPv4 on the loopback of a network namespace"
printf "%-22s %12s %12s %10s %12s %10s %12s\n" "discovery" "median ms" "all found ms" "CPU s" "bytes sent" "packets" "bytes/pair"
pairs=$((N * (N - 1)))
for r in "${results[@]}"; do
  IFS='|' read -r name json bytes packets rc <<<"$r"
  med=$(grep -o '"discovered_all_ms":{"max":[^,]*,"median":[^}]*}' <<<"$json" | sed 's/.*"median":\([^}]*\)}/\1/')
  max=$(grep -o '"discovered_all_ms":{"max":[^,]*' <<<"$json" | sed 's/.*"max"://')
  cpu=$(grep -o '"cpu_s":[^,}]*' <<<"$json" | cut -d: -f2)
  incomplete=$(grep -o '"incomplete":[^,}]*' <<<"$json" | cut -d: -f2)
  printf "%-22s %12.0f %12.0f %10.2f %12d %10d %12d%s\n" "$name" "$med" "$max" "$cpu" "$bytes" "$packets" \
    $((bytes / pairs)) "$([ "${incomplete:-0}" = 0 ] && [ "$rc" = 0 ] || echo "  ($incomplete never found all)")"
done
