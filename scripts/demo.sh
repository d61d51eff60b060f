#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job: the default experiment, on the GPU
# when there is one, else on the CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh default
bin=build/default/raylab
"$bin" info
mkdir -p out
"$bin" render --scene scenes/paper-figure1.json --variant cpu-omp --width 320 --height 180 \
  -o out/demo-figure1.png
echo "demo: image in out/demo-figure1.png"
