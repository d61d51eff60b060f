#!/usr/bin/env bash
# What was tried for cuda-bvh's work layout and occupancy (docs/fast-variants.md), and for
# cuda-iterative's register count (its scene argument, issue 23), rerunnable:
# the paper's Table 2 workload (1280x720, depth 5, 5 spp) with each experiment knob, RUNS (5)
# frames each, kernel time by CUDA events; then one Nsight Compute profile of the chosen kernel.
# Usage: scripts/bvh-experiments.sh [RAYLAB_BINARY]   (logs under $OUT when set)
set -uo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/gpu/raylab}
out=${OUT:-out/bvh-experiments}
mkdir -p "$out"
scene=${SCENE:-scenes/paper-benchmark.json}
args=(--scene "$scene" --width 1280 --height 720 --spp 5 --depth 5)
run() {  # label, then environment assignments
  local label=$1 log
  shift
  log=$(mktemp)
  for i in $(seq "${RUNS:-5}"); do
    env "$@" "$bin" render "${args[@]}" --variant "${VARIANT:-cuda-bvh}" >>"$log" 2>&1
  done
  if grep -q 'ms in kernels' "$log"; then
    grep -o '[0-9.]* ms in kernels' "$log" | cut -d' ' -f1 | sort -n |
      awk -v l="$label" '{a[NR]=$1} END {printf "%-40s median %8.3f ms  min %8.3f ms  (%d frames)\n", l, a[int((NR+1)/2)], a[1], NR}'
  else
    printf "%-40s FAILED: %s\n" "$label" "$(grep -m1 -i 'error\|unsupported\|raylab' "$log" | cut -c1-160)"
  fi
  rm -f "$log"
}
{
  echo "# cuda-bvh experiments: $(nvidia-smi --query-gpu=name,clocks.sm,clocks.mem --format=csv,noheader 2>/dev/null)"
  run "persistent warps, 4 blocks/SM (default)"
  run "static tiles" RAYLAB_BVH_PERSISTENT=0
  run "launch bounds, no minimum (96 regs)" RAYLAB_BVH_MIN_BLOCKS=0
  run "min 1 block/SM (135 regs)" RAYLAB_BVH_MIN_BLOCKS=1
  run "persistent, min 6 blocks/SM" RAYLAB_BVH_MIN_BLOCKS=6
  run "persistent, min 8 blocks/SM" RAYLAB_BVH_MIN_BLOCKS=8
  VARIANT=cuda-bvh-general run "general kernel (all features)"
  VARIANT=cuda-bvh-general run "general kernel, static tiles" RAYLAB_BVH_PERSISTENT=0
  run "GPU LBVH instead of SAH" RAYLAB_BVH_BUILDER=lbvh
  run "GPU LBVH, leaves of up to 4" RAYLAB_BVH_BUILDER=lbvh RAYLAB_LBVH_LEAF_SIZE=4
  run "4-wide tree, one lane a ray" RAYLAB_BVH_WIDTH=4
  VARIANT=cuda-bvh-general run "general kernel, 4-wide tree" RAYLAB_BVH_WIDTH=4
  VARIANT=cuda-fixed run "cuda-fixed (paper, same run)"
  VARIANT=cuda-iterative run "cuda-iterative, scene pointer (default)"
  VARIANT=cuda-iterative run "cuda-iterative, scene by value" RAYLAB_ITERATIVE_SCENE=value
  VARIANT=cuda-iterative run "cuda-iterative, by value, 10 blocks" RAYLAB_ITERATIVE_SCENE=value-10-blocks
} | tee "$out/bvh-experiments.txt"
if command -v ncu >/dev/null; then
  # The chosen kernel and the all-features one, side by side (docs/fast-variants.md).
  for variant in cuda-bvh cuda-bvh-general; do
    ncu --clock-control none -k regex:render_bvh -c 1 --section SpeedOfLight --section Occupancy \
      --section LaunchStats --section WarpStateStats --section SchedulerStats \
      --section ComputeWorkloadAnalysis --section MemoryWorkloadAnalysis \
      "$bin" render "${args[@]}" --variant "$variant" >"$out/ncu-$variant.txt" 2>&1
    echo "## ncu: $variant"
    grep -E "Duration|Throughput|Registers|Achieved Occupancy|Theoretical Occupancy|Warp Cycles Per Issued|Issue Slots Busy|Stall|One or More|No Eligible|Local" \
      "$out/ncu-$variant.txt" | head -40
  done
fi
