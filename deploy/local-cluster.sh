#!/usr/bin/env bash
# A real two-node Ray cluster on this machine: a head and one worker node, each with its
# own CPUs and a node resource, so a job can be seen to use both.
#
#   deploy/local-cluster.sh start [CPUS_PER_NODE]   # prints the address to export
#   deploy/local-cluster.sh stop
#
# Then: RAY_ADDRESS=127.0.0.1:6379 morphid serve   (or MORPHID_RAY_ADDRESS)
# Ray >= 2.61 authenticates every cluster with a token; the nodes share ~/.ray/auth_token.
set -euo pipefail
RAY="${RAY:-$(dirname "$0")/../.venv/bin/ray}"
PORT="${MORPHID_CLUSTER_PORT:-6379}"
CPUS="${2:-1}"
TMP="${MORPHID_CLUSTER_TMP:-/tmp/morphid-cluster}"

case "${1:-}" in
  start)
    "$RAY" get-auth-token --generate >/dev/null
    mkdir -p "$TMP/head" "$TMP/worker"
    "$RAY" start --head --node-ip-address=127.0.0.1 --port="$PORT" --num-cpus="$CPUS" --num-gpus=0 \
      --resources='{"morphid_head": 1}' --include-dashboard=false --disable-usage-stats \
      --temp-dir="$TMP/ray" >"$TMP/head.log" 2>&1
    "$RAY" start --address="127.0.0.1:$PORT" --node-ip-address=127.0.0.1 --num-cpus="$CPUS" --num-gpus=0 \
      --resources='{"morphid_worker": 1}' --disable-usage-stats >"$TMP/worker.log" 2>&1
    echo "127.0.0.1:$PORT"
    ;;
  stop)
    # Only this cluster's processes (they all run under $TMP/ray); `ray stop` would end
    # every Ray of this user, the coordinator's own local Ray included.
    pkill -f -- "$TMP/ray" 2>/dev/null || true
    for _ in $(seq 50); do pgrep -f -- "$TMP/ray" >/dev/null || exit 0; sleep 0.2; done
    pkill -9 -f -- "$TMP/ray" 2>/dev/null || true
    ;;
  *)
    echo "usage: $0 start [CPUS_PER_NODE] | stop" >&2
    exit 2
    ;;
esac
