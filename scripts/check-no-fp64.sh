#!/usr/bin/env bash
# Checks the compiler's output for double-precision arithmetic: the fp32 CUDA variants must have
# none (the paper's "fixes", section 4.3), and cuda-baseline must still have its leaks (so the
# check itself is known to see them). Compiles each variant to PTX for sm_90; no GPU needed.
# cuda-reference is exempt from the first rule by design: it is the double-precision reference
# on the GPU (renderers/cuda/cuda_reference.cu), so it is checked the other way, like
# cuda-baseline: it must compute in double.
# Usage: scripts/check-no-fp64.sh [NVCC]
set -euo pipefail
cd "$(dirname "$0")/.."
nvcc=${1:-nvcc}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fp64_ops='^\s*(add|sub|mul|fma|div|sqrt|rcp|rsqrt|setp|cvt|min|max|abs|neg)[.a-z0-9]*\.f64'

count_fp64() {
  "$nvcc" -std=c++17 -arch=sm_90 -I. --expt-relaxed-constexpr -ptx "$1" -o "$tmp/out.ptx"
  grep -c -E "$fp64_ops" "$tmp/out.ptx" || true
}

status=0
for variant in cuda_fixed cuda_iterative cuda_shared cuda_bvh; do
  n=$(count_fp64 "renderers/cuda/$variant.cu")
  if [ "$n" -ne 0 ]; then
    echo "FAIL ${variant//_/-}: $n double-precision instructions in the PTX:"
    "$nvcc" -std=c++17 -arch=sm_90 -I. --expt-relaxed-constexpr -ptx "renderers/cuda/$variant.cu" \
      -o "$tmp/out.ptx" && grep -n -E "$fp64_ops" "$tmp/out.ptx" | head -5
    status=1
  else
    echo "ok   ${variant//_/-}: no double-precision instructions"
  fi
done
n=$(count_fp64 renderers/cuda/cuda_baseline.cu)
if [ "$n" -eq 0 ]; then
  echo "FAIL cuda-baseline: no double-precision instructions, but it must keep the paper's leaks"
  status=1
else
  echo "ok   cuda-baseline: $n double-precision instructions (the paper's leaks, kept on purpose)"
fi
# Exempt: fp64 by design (see the header).
n=$(count_fp64 renderers/cuda/cuda_reference.cu)
if [ "$n" -eq 0 ]; then
  echo "FAIL cuda-reference: no double-precision instructions, but it is the fp64 reference"
  status=1
else
  echo "ok   cuda-reference: $n double-precision instructions (exempt: the fp64 reference)"
fi
exit $status
