#!/usr/bin/env bash
# Start and stop CPU-burning processes, to run the test suite on a loaded machine.
#
# Usage: tools/cpu_burners.sh start N        start N busy-looping processes (in the background)
#        tools/cpu_burners.sh stop           stop the ones started by `start`
#        tools/cpu_burners.sh run N CMD...   run CMD with N burners beside it; its exit code
#
# Example, three consecutive whole-suite passes under two burners:
#   tools/cpu_burners.sh run 2 bash -c 'for i in 1 2 3; do make test || exit 1; done'
set -euo pipefail

pid_file="${TMPDIR:-/tmp}/balancing_ros-cpu-burners-$(id -u).pids"

usage() { sed -n '4,6p' "${BASH_SOURCE[0]}" | sed 's/^# //' >&2; exit 2; }

start() {
  local n="$1"
  [[ "$n" =~ ^[0-9]+$ ]] || usage
  for ((i = 0; i < n; i++)); do
    nohup bash -c 'while :; do :; done' >/dev/null 2>&1 &
    echo "$!" >>"$pid_file"
  done
  echo "[cpu_burners] started $n: $(tail -n "$n" "$pid_file" | tr '\n' ' ')" >&2
}

stop() {
  [[ -f "$pid_file" ]] || { echo "[cpu_burners] none running" >&2; return 0; }
  local pids
  pids="$(cat "$pid_file")"
  rm -f "$pid_file"
  for pid in $pids; do
    kill "$pid" 2>/dev/null || true
  done
  echo "[cpu_burners] stopped $(echo $pids | wc -w)" >&2
}

case "${1:-}" in
  start) [[ $# -eq 2 ]] || usage; start "$2" ;;
  stop) [[ $# -eq 1 ]] || usage; stop ;;
  run)
    [[ $# -ge 3 ]] || usage
    n="$2"; shift 2
    trap stop EXIT
    start "$n"
    "$@"
    ;;
  *) usage ;;
esac
