#!/usr/bin/env bash
# The one script for the device machine: builds for sm_90, prints the GPU, runs the GPU tests
# (and compute-sanitizer on them), then any benchmark spec given as an argument.
# Logs go under $OUT when it is set (the device tool brings that folder back).
# Usage: scripts/gpu-check.sh [experiments/specs/SPEC.json ...]
#   GPU_CHECK_ONLY='variant=cuda-*'  passes --only to every benchmark run
#   GPU_CHECK_SKIP_TESTS=1           benchmarks only (the build is still checked)
#   GPU_CHECK_SKIP_SANITIZER=1       GPU tests without compute-sanitizer (run it in a later call)
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-out/gpu-check}
mkdir -p "$out"
status=0
step() { echo "=== $*"; }

step "carried packages"
. scripts/use-device-debs.sh

step "nvidia-smi"
nvidia-smi 2>&1 | tee "$out/nvidia-smi.txt" || true

step "build (gpu preset, sm_90)"
if ! { cmake --preset gpu -DBUILD_TESTING=ON && cmake --build --preset gpu -j "$(nproc)"; } \
  >"$out/build.log" 2>&1; then
  grep -E "error|Error|Could not|not found" "$out/build.log" | head -40
  tail -30 "$out/build.log"
  echo "gpu-check: build failed"
  exit 1
fi
bin=build/gpu/raylab
"$bin" info | tee "$out/info.txt"

if [ -z "${GPU_CHECK_SKIP_TESTS:-}" ]; then
step "GPU tests"
(cd build/gpu && ctest -L gpu --output-on-failure --timeout 300) 2>&1 | tee "$out/gpu-tests.log"
[ "${PIPESTATUS[0]}" -eq 0 ] || status=1
fi

if [ -z "${GPU_CHECK_SKIP_TESTS:-}${GPU_CHECK_SKIP_SANITIZER:-}" ] && [ -x scripts/sanitize-gpu.sh ]; then
  step "compute-sanitizer"
  scripts/sanitize-gpu.sh "$bin" 2>&1 | tee "$out/sanitizer.log"
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
fi

for spec in "$@"; do
  name=$(basename "$spec" .json)
  step "benchmark $name"
  "$bin" run "$spec" -o "$out/$name.json" --force ${GPU_CHECK_ONLY:+--only "$GPU_CHECK_ONLY"} 2>&1 |
    tee "$out/$name.log"
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
  # Against the recorded baseline for this experiment and GPU model, where there is one
  # (reports/baselines/<experiment>-<gpu>.json, e.g. paper-table2-h100.json).
  gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1 |
    grep -o -i -E 'h100|h200|a100|l40s?' | head -1 | tr 'A-Z' 'a-z')
  baseline=reports/baselines/$name-$gpu.json
  if [ -n "$gpu" ] && [ -f "$baseline" ]; then
    step "compare $name against $baseline"
    "$bin" compare "$baseline" "$out/$name.json" -o "$out/$name-compare.md" 2>&1 |
      tee "$out/$name-compare.log"
    [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
  fi
done
echo "gpu-check: status $status"
exit $status
