#!/usr/bin/env bash
# compute-sanitizer memcheck and racecheck on each CUDA variant, on small renders of the
# paper's figure-1 scene and the benchmark scene. Exits non-zero on any reported error.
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
for variant in ${SANITIZE_VARIANTS:-cuda-baseline cuda-fixed cuda-iterative cuda-shared cuda-bvh}; do
  for tool in memcheck racecheck; do
    for scene in scenes/paper-figure1.json scenes/paper-benchmark.json; do
      log=$(mktemp)
      "$sanitizer" --tool "$tool" --error-exitcode 3 "$bin" render --scene "$scene" \
        --variant "$variant" --width 64 --height 36 --spp 1 --depth 3 -o /tmp/sanitize.png >"$log" 2>&1
      rc=$?
      summary=$(grep -E "ERROR SUMMARY|RACECHECK SUMMARY" "$log" | tail -1)
      if [ $rc -eq 0 ]; then
        echo "ok   $tool $variant $(basename "$scene"): ${summary:-clean}"
      else
        echo "FAIL $tool $variant $(basename "$scene") (exit $rc): $summary"
        head -40 "$log"
        status=1
      fi
      rm -f "$log"
    done
  done
done
exit $status
