#!/usr/bin/env bash
# A small speed difference between builds on a noisy machine: each build's `raylab render` of
# the same frame, one thread pinned to one core, the builds taking turns ROUNDS times, so drifts
# in the machine's load fall on all of them. Prints per build the fastest and the median render
# time and both as ratios to the first build. On a shared VM the fastest of many is the steadier
# figure: interference only ever adds time. (scripts/spawn-cost.sh measures whole specs with all
# cores, for reports/baselines/; this is for changes of a few percent on a 2-core machine.)
# Usage: scripts/render-ab.sh ROUNDS "RAYLAB_A RAYLAB_B ..." RENDER_ARGS...
#   e.g. scripts/render-ab.sh 30 ".spawn-base/build/cpu/raylab build/cpu/raylab" \
#          --scene scenes/paper-benchmark.json --variant cpu-bvh --width 320 --height 180 --spp 2 --depth 5
set -euo pipefail
rounds=$1 builds=$2
shift 2
core=$(($(nproc) - 1))
image=$(mktemp --suffix=.pfm)
trap 'rm -f "$image"' EXIT
for ((i = 1; i <= rounds; i++)); do
  for bin in $builds; do
    out=$(taskset -c "$core" "$bin" render --threads 1 -o "$image" "$@") ||
      { echo "render-ab: $bin render failed" >&2; exit 1; }
    ms=$(awk '/^render:/ { print $2 }' <<<"$out")
    [ -n "$ms" ] || { echo "render-ab: $bin printed no render time" >&2; exit 1; }
    echo "$bin $ms"
  done
done | /usr/bin/python3 -c '
import statistics, sys
times = {}
for line in sys.stdin:
    name, ms = line.split()
    times.setdefault(name, []).append(float(ms))
if not times:
    sys.exit(1)
first = next(iter(times.values()))
print("| build | runs | fastest (ms) | median (ms) | fastest / first | median / first |")
print("|---|---|---|---|---|---|")
for name, t in times.items():
    print(f"| {name} | {len(t)} | {min(t):.2f} | {statistics.median(t):.2f} | "
          f"{min(t) / min(first):.4f} | {statistics.median(t) / statistics.median(first):.4f} |")
'
