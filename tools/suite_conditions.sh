#!/usr/bin/env bash
# The README's test command (2 pytest-xdist workers, a file each) under the conditions another machine brings, one run each:
#   tools/suite_conditions.sh [quiet|one-core-hog|openblas-set|threads-1|threads-2|avx2|generic ...]
# one-core-hog: pinned to core 0 beside a busy loop pinned there too; openblas-set: numpy's
# OpenBLAS held to the Haswell kernels (unset is the quiet run); threads-N: the suite's torch
# work on N threads; avx2 / generic: torch, oneDNN, MKL and OpenBLAS held to AVX2 / no AVX
# kernels (the round-off of a CPU without AVX-512). Prints one line per run: condition,
# pytest's summary, wall time. Run from the repository root with the venv active.
set -uo pipefail
conditions=("$@")
[ ${#conditions[@]} -eq 0 ] && conditions=(quiet one-core-hog openblas-set threads-1 threads-2 avx2)
for condition in "${conditions[@]}"; do
  env_args=() prefix=() hog=""
  case "$condition" in
    quiet) ;;
    one-core-hog) prefix=(taskset -c 0); taskset -c 0 python -c "while True: pass" & hog=$! ;;
    openblas-set) env_args=(OPENBLAS_CORETYPE=Haswell) ;;
    threads-1) env_args=(SAEDA_TEST_TORCH_THREADS=1) ;;
    threads-2) env_args=(SAEDA_TEST_TORCH_THREADS=2) ;;
    avx2) env_args=(ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 OPENBLAS_CORETYPE=Haswell) ;;
    generic) env_args=(ATEN_CPU_CAPABILITY=default ONEDNN_MAX_CPU_ISA=SSE41 MKL_ENABLE_INSTRUCTIONS=SSE4_2 OPENBLAS_CORETYPE=Prescott) ;;
    *) echo "unknown condition $condition" >&2; exit 2 ;;
  esac
  log="$(mktemp -t "suite-$condition.XXXX.log")"
  began=$(date +%s)
  env -u OPENBLAS_CORETYPE "${env_args[@]}" "${prefix[@]}" python -m pytest -q -n 2 --dist loadfile -p no:cacheprovider >"$log" 2>&1
  status=$?
  [ -n "$hog" ] && kill "$hog"
  echo "$condition: $(tail -n 1 "$log") (exit $status, $(( $(date +%s) - began )) s wall; log $log)"
done
