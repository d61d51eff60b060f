#!/usr/bin/env bash
# Builds the raylab binary for the device here (Release, sm_90, no Embree: the device has no
# libembree), into .prebuilt/, so a device call that carries .prebuilt spends its minutes
# measuring rather than compiling (scripts/device-session.sh uses it where it runs there and
# builds as before where it does not). It is built from this checkout's HEAD as it stands; the
# binary's `raylab info` names that commit.
# Usage: scripts/make-device-prebuilt.sh   (then carry .prebuilt in the device call)
set -euo pipefail
cd "$(dirname "$0")/.."
dir=build/prebuilt-gpu
# The device's own preset (gpu), in a folder of its own, without the tests and Embree.
cmake --preset gpu -B "$dir" -DBUILD_TESTING=OFF -DCMAKE_DISABLE_FIND_PACKAGE_embree=ON >/dev/null
cmake --build "$dir" --target raylab -j "$(nproc)"
mkdir -p .prebuilt
cp "$dir/raylab" .prebuilt/raylab
git rev-parse --short=12 HEAD >.prebuilt/commit
pwd >.prebuilt/source-root   # where its line info points (device-session.sh links it there)
strip --strip-debug .prebuilt/raylab 2>/dev/null || true
echo "make-device-prebuilt: .prebuilt/raylab ($(du -m .prebuilt/raylab | cut -f1) MB," \
  "commit $(cat .prebuilt/commit)): carry .prebuilt"
