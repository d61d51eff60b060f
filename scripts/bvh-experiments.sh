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
  local label=$1; shift
  for i in $(seq "${RUNS:-5}"); do
    env "$@" "$bin" render "${args[@]}" --variant "${VARIANT:-cuda-bvh}" 2>&1 |
      grep -o '[0-9.]* ms in kernels' | cut -d' ' -f1
  done | sort -n | awk -v l="$label" '{a[NR]=$1} END {printf "%-34s median %8.3f ms  min %8.3f ms\n", l, a[int((NR+1)/2)], a[1]}'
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
  run "4-wide tree, one lane a ray" RAYLAB_BVH_WIDTH=4
  VARIANT=cuda-bvh-general run "general kernel, 4-wide tree" RAYLAB_BVH_WIDTH=4
  VARIANT=cuda-fixed run "cuda-fixed (paper, same run)"
  VARIANT=cuda-iterative run "cuda-iterative, scene pointer (default)"
  VARIANT=cuda-iterative run "cuda-iterative, scene by value" RAYLAB_ITERATIVE_SCENE=value
  VARIANT=cuda-iterative run "cuda-iterative, by value, 10 blocks" RAYLAB_ITERATIVE_SCENE=value-10-blocks
} | tee "$out/bvh-experiments.txt"
if command -v ncu >/dev/null; then
  ncu --clock-control none -k regex:render_bvh -c 1 --section SpeedOfLight --section Occupancy \
    --section LaunchStats --section WarpStateStats --section SchedulerStats \
    --section ComputeWorkloadAnalysis --section MemoryWorkloadAnalysis \
    "$bin" render "${args[@]}" --variant cuda-bvh >"$out/ncu-cuda-bvh.txt" 2>&1
  grep -E "Duration|Throughput|Registers|Achieved Occupancy|Theoretical Occupancy|Warp Cycles Per Issued|Issue Slots Busy|Stall|One or More|No Eligible" \
    "$out/ncu-cuda-bvh.txt" | head -40
fi
