#!/usr/bin/env bash
# The one script for the device machine: builds for sm_90, prints the GPU, runs the GPU tests
# (and compute-sanitizer on them), then any benchmark spec given as an argument.
# Logs go under $OUT when it is set (the device tool brings that folder back).
# Usage: scripts/gpu-check.sh [experiments/specs/SPEC.json ...]
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-out/gpu-check}
mkdir -p "$out"
status=0
step() { echo "=== $*"; }

step "nvidia-smi"
nvidia-smi 2>&1 | tee "$out/nvidia-smi.txt" || true

step "build (gpu preset, sm_90)"
if ! { cmake --preset gpu -DBUILD_TESTING=ON && cmake --build --preset gpu -j "$(nproc)"; } \
  >"$out/build.log" 2>&1; then
  tail -50 "$out/build.log"
  echo "gpu-check: build failed"
  exit 1
fi
bin=build/gpu/raylab
"$bin" info | tee "$out/info.txt"

step "GPU tests"
(cd build/gpu && ctest -L gpu --output-on-failure --timeout 300) 2>&1 | tee "$out/gpu-tests.log"
[ "${PIPESTATUS[0]}" -eq 0 ] || status=1

if [ -x scripts/sanitize-gpu.sh ]; then
  step "compute-sanitizer"
  scripts/sanitize-gpu.sh "$bin" 2>&1 | tee "$out/sanitizer.log"
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
fi

for spec in "$@"; do
  name=$(basename "$spec" .json)
  step "benchmark $name"
  "$bin" run "$spec" -o "$out/$name.json" 2>&1 | tee "$out/$name.log"
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
done
echo "gpu-check: status $status"
exit $status
