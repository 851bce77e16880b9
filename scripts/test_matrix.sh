#!/usr/bin/env bash
# Run the test suite under several OpenBLAS kernels and BLAS thread counts, to show that no
# test depends on the floating-point path one machine's BLAS happens to take. By hand only:
# CI and `make test` keep the machine's own OpenBLAS settings.
#   scripts/test_matrix.sh                      # the default matrix below
#   scripts/test_matrix.sh Haswell:1 SkylakeX:2 # KERNEL:THREADS entries
# A kernel the CPU cannot run (SkylakeX needs AVX-512, Haswell AVX2, Sandybridge AVX) is
# skipped; threadpoolctl reports which kernel each run took.
set -uo pipefail
cd "$(dirname "$0")/.."
matrix=("$@")
[ ${#matrix[@]} -gt 0 ] || matrix=(SkylakeX:2 Haswell:1 Haswell:2 Sandybridge:1)
flags=$(grep -m1 '^flags' /proc/cpuinfo)
supports() {
  case "$1" in
    SkylakeX) [[ $flags == *avx512f* ]] ;;
    Haswell | Zen) [[ $flags == *avx2* ]] ;;
    Sandybridge) [[ $flags == *" avx "* ]] ;;
    *) true ;;
  esac
}
status=0
for entry in "${matrix[@]}"; do
  kernel=${entry%%:*}
  threads=${entry##*:}
  if ! supports "$kernel"; then
    echo "$kernel: not supported by this CPU, skipped"
    continue
  fi
  export OPENBLAS_CORETYPE=$kernel OPENBLAS_NUM_THREADS=$threads
  ran=$(.venv/bin/python -c 'import numpy, scipy.linalg
from threadpoolctl import threadpool_info
print(",".join(sorted({i.get("architecture", "?") for i in threadpool_info() if i["internal_api"] == "openblas"})))')
  log=/tmp/test_matrix.$kernel.$threads.log
  .venv/bin/python -m pytest -q -p no:cacheprovider >"$log" 2>&1
  result=$?
  echo "OPENBLAS_CORETYPE=$kernel (ran: $ran), OPENBLAS_NUM_THREADS=$threads: $(tail -n 1 "$log")"
  [ $result = 0 ] || status=1
done
exit $status
