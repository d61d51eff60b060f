#!/usr/bin/env bash
# Builds the raylab binary for the device here (Release, sm_90, no Embree: the device has no
# libembree), into .prebuilt/, so a device call that carries .prebuilt spends its minutes
# measuring rather than compiling (scripts/device-session.sh uses it where it runs there and
# builds as before where it does not). It is built from this checkout's HEAD as it stands; the
# binary's `raylab info` names that commit.
# Usage: scripts/make-device-prebuilt.sh [--tests]   (then carry .prebuilt in the device call)
#   --tests  also the GPU test binary (.prebuilt/raylab_tests_gpu, about 14 MB), for the
#            device-session steps *-prebuilt: the device runs the tests without building them
set -euo pipefail
cd "$(dirname "$0")/.."
dir=build/prebuilt-gpu
# The device's own preset (gpu), in a folder of its own, without the tests and Embree.
tests=OFF
[ "${1:-}" = --tests ] && tests=ON
cmake --preset gpu -B "$dir" -DBUILD_TESTING=$tests -DCMAKE_DISABLE_FIND_PACKAGE_embree=ON >/dev/null
targets=(raylab)
[ $tests = ON ] && targets+=(raylab_tests_gpu)
cmake --build "$dir" --target "${targets[@]}" -j "$(nproc)"
mkdir -p .prebuilt
cp "$dir/raylab" .prebuilt/raylab
if [ $tests = ON ]; then
  cp "$dir/tests/raylab_tests_gpu" .prebuilt/raylab_tests_gpu
  strip --strip-debug .prebuilt/raylab_tests_gpu 2>/dev/null || true
fi
git rev-parse --short=12 HEAD >.prebuilt/commit
pwd >.prebuilt/source-root   # where its line info points (device-session.sh links it there)
strip --strip-debug .prebuilt/raylab 2>/dev/null || true
echo "make-device-prebuilt: .prebuilt/raylab ($(du -m .prebuilt/raylab | cut -f1) MB," \
  "commit $(cat .prebuilt/commit)): carry .prebuilt"
