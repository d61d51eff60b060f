#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job: the default experiment
# (experiments/specs/quick-gpu.json on a GPU, quick.json on the CPU), then its report.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh default
bin=build/default/raylab
"$bin" info
spec=experiments/specs/quick.json
if "$bin" info --json | /usr/bin/python3 -c 'import json,sys; sys.exit(0 if json.load(sys.stdin)["gpus"]["devices"] else 1)'; then
  spec=experiments/specs/quick-gpu.json
fi
mkdir -p out
results=out/$(basename "$spec" .json).json
"$bin" run "$spec" -o "$results" --force
"$bin" report "$results" -o out/report --format md,csv,html
echo
echo "demo: results in $results, report in out/report/ (open out/report/report.html)"
