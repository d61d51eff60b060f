#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job: the default experiment
# (experiments/specs/quick-gpu.json on a GPU, quick.json on the CPU), then its report, whose
# first screen says which variant is fastest, by how much and at what error (FLIP where
# flip-evaluator is in .venv). The same on a CPU machine and on the device: without network
# there (apt and PyPI unreachable) it goes on with what is installed and what .device-debs/
# carries (scripts/fetch-device-debs.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
scripts/install-deps.sh ||
  echo "demo: warning: install-deps failed (no network?); going on with what is installed" >&2
if [ -d .device-debs ]; then
  # shellcheck source=scripts/use-device-debs.sh
  source scripts/use-device-debs.sh
fi
# RAYLAB_DEMO_PRESET: another build preset (the device session's `gpu`, whose build it reuses).
# RAYLAB_DEMO_BIN: a raylab built already (the device session's carried one): no build.
preset=${RAYLAB_DEMO_PRESET:-default}
bin=${RAYLAB_DEMO_BIN:-}
if [ -z "$bin" ]; then
  scripts/build.sh "$preset"
  bin=build/$preset/raylab
fi
"$bin" info
spec=experiments/specs/quick.json
if "$bin" info --json | /usr/bin/python3 -c 'import json,sys; sys.exit(0 if json.load(sys.stdin)["gpus"]["devices"] else 1)'; then
  spec=experiments/specs/quick-gpu.json
fi
mkdir -p out
results=out/$(basename "$spec" .json).json
run_start=$SECONDS
"$bin" run "$spec" -o "$results" --force
"$bin" report "$results" -o out/report --format md,csv,latex,html
echo
echo "demo: $spec run and reported in $((SECONDS - run_start)) s ($((SECONDS - start)) s in all)"
echo "demo: results in $results, report in out/report/ (open out/report/report.html;" \
  "$(du -k out/report/report.html | cut -f1) KiB)"
