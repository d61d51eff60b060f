#!/usr/bin/env bash
# What each cuda-bvh kernel compiled to, from its SASS (cuobjdump): instructions, branches, the
# reconvergence markers (BSSY/BSYNC, WARPSYNC), local-memory loads and stores (the traversal
# stack and spills), and registers. The specialised and general kernels differ only in
# `if constexpr` branches the paper's scene never takes, so where their code differs is where
# their times can (docs/fast-variants.md).
# Usage: scripts/sass-stats.sh [OBJECT]   (default: the gpu preset's cuda_bvh.cu object)
set -euo pipefail
cd "$(dirname "$0")/.."
obj=${1:-build/gpu/renderers/CMakeFiles/raylab_cuda.dir/cuda/cuda_bvh.cu.o}
command -v cuobjdump >/dev/null || { echo "sass-stats: cuobjdump not found" >&2; exit 1; }
cuobjdump -sass "$obj" | awk '
  /Function :/ { name = $3; order[++n] = name; next }
  /^ +\/\*[0-9a-f]+\*\// {
    instr[name]++
    if ($0 ~ /BRA/) bra[name]++
    if ($0 ~ /BSSY/) bssy[name]++
    if ($0 ~ /BSYNC/) bsync[name]++
    if ($0 ~ /WARPSYNC/) warpsync[name]++
    if ($0 ~ /LDL/) ldl[name]++
    if ($0 ~ /STL/) stl[name]++
  }
  END {
    printf "%7s %5s %5s %5s %5s %5s %5s  %s\n", "instr", "BRA", "BSSY", "BSYNC", "WSYNC", "LDL", "STL", "kernel"
    for (i = 1; i <= n; i++) { k = order[i]
      printf "%7d %5d %5d %5d %5d %5d %5d  %s\n", instr[k], bra[k], bssy[k], bsync[k], warpsync[k], ldl[k], stl[k], k }
  }'
cuobjdump -res-usage "$obj" 2>/dev/null | grep -A1 'render_bvh' | grep -o 'REG:[0-9]*\|STACK:[0-9]*\|LOCAL:[0-9]*' | paste - - - || true
