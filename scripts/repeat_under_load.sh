#!/usr/bin/env bash
# Run a selection of tests N times while every core is kept busy by another process, to
# show that a test that waits on a device, a thread or a socket does not depend on timing.
#   scripts/repeat_under_load.sh 50 tests/hardware/test_realsense.py
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:?usage: $0 RUNS PYTEST_ARGS...}
shift
burners=()
for _ in $(seq "$(nproc)"); do
  (while :; do :; done) &
  burners+=($!)
done
trap 'kill "${burners[@]}" 2>/dev/null' EXIT
passed=0
for i in $(seq "$runs"); do
  if .venv/bin/python -m pytest -q -p no:cacheprovider "$@" >"/tmp/repeat_under_load.$i.log" 2>&1; then
    passed=$((passed + 1))
    rm -f "/tmp/repeat_under_load.$i.log"
  else
    echo "run $i failed: /tmp/repeat_under_load.$i.log"
  fi
done
echo "$passed of $runs runs passed with $(nproc) cores busy"
[ "$passed" = "$runs" ]
