#!/usr/bin/env bash
# compute-sanitizer memcheck and racecheck on every CUDA variant, on small renders of the paper's
# figure-1 scene and the benchmark scene, then on the experiment kernels that the RAYLAB_* knobs
# select (docs/fast-variants.md), each on the benchmark scene they are compiled for.
# SANITIZE_VARIANTS, if set, is the list of variants instead, without the knob runs. Exits
# non-zero on any reported error.
# Usage: scripts/sanitize-gpu.sh [RAYLAB_BINARY]
set -uo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/gpu/raylab}
sanitizer=$(command -v compute-sanitizer || echo /usr/local/cuda/bin/compute-sanitizer)
if [ ! -x "$sanitizer" ]; then
  echo "sanitize-gpu: compute-sanitizer not found"
  exit 1
fi
status=0
# tool, variant, scene, depth, then environment assignments (may be none).
check() {
  local tool=$1 variant=$2 scene=$3 depth=$4
  shift 4
  local log rc summary label="$tool $variant $(basename "$scene")${*:+ $*}"
  log=$(mktemp)
  env "$@" "$sanitizer" --tool "$tool" --error-exitcode 3 "$bin" render --scene "$scene" \
    --variant "$variant" --width 64 --height 36 --spp 1 --depth "$depth" -o /tmp/sanitize.png \
    >"$log" 2>&1
  rc=$?
  summary=$(grep -E "ERROR SUMMARY|RACECHECK SUMMARY" "$log" | tail -1)
  if [ $rc -eq 0 ]; then
    echo "ok   $label: ${summary:-clean}"
  else
    echo "FAIL $label (exit $rc): $summary"
    head -40 "$log"
    status=1
  fi
  rm -f "$log"
}
for variant in ${SANITIZE_VARIANTS:-cuda-baseline cuda-fixed cuda-iterative cuda-shared cuda-bvh \
  cuda-bvh-general cuda-reference}; do
  for tool in memcheck racecheck; do
    for scene in scenes/paper-figure1.json scenes/paper-benchmark.json; do
      check "$tool" "$variant" "$scene" 3
    done
  done
done
if [ -z "${SANITIZE_VARIANTS:-}" ]; then
  bench=scenes/paper-benchmark.json
  for tool in memcheck racecheck; do
    check "$tool" cuda-bvh "$bench" 3 RAYLAB_BVH_WIDTH=4
    check "$tool" cuda-bvh-general "$bench" 3 RAYLAB_BVH_WIDTH=4
    check "$tool" cuda-bvh "$bench" 3 RAYLAB_BVH_BUILDER=lbvh RAYLAB_LBVH_LEAF_SIZE=4
    check "$tool" cuda-bvh "$bench" 3 RAYLAB_BVH_MIN_BLOCKS=1
    check "$tool" cuda-iterative "$bench" 5 RAYLAB_ITERATIVE_SCENE=value
    check "$tool" cuda-iterative "$bench" 5 RAYLAB_ITERATIVE_SCENE=value-10-blocks
  done
fi
exit $status
