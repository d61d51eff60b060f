#!/usr/bin/env bash
# Variants side by side on a noisy machine: each variant's `raylab render` of the same frame, all
# cores, the variants taking turns ROUNDS times, so drifts in the machine's load fall on all of
# them. Prints per variant the fastest and the median render time, both as ratios to the first
# variant, and the first variant's speed-up over each. (scripts/render-ab.sh does the same for
# builds, one thread pinned; raylab run measures each variant's frames one after the other.)
# Usage: scripts/variants-ab.sh ROUNDS "VARIANT_A VARIANT_B ..." RENDER_ARGS...
#   e.g. RAYLAB=build/cpu/raylab scripts/variants-ab.sh 10 "cpu-bvh cpu-embree cpu-embree-packet" \
#          --scene scenes/paper-benchmark.json --width 1280 --height 720 --spp 5 --depth 5
set -euo pipefail
rounds=$1 variants=$2
shift 2
bin=${RAYLAB:-build/cpu/raylab}
image=$(mktemp --suffix=.pfm)
trap 'rm -f "$image"' EXIT
for ((i = 1; i <= rounds; i++)); do
  for v in $variants; do
    out=$("$bin" render --variant "$v" -o "$image" "$@") ||
      { echo "variants-ab: $v render failed" >&2; exit 1; }
    ms=$(awk '/^render:/ { print $2 }' <<<"$out")
    [ -n "$ms" ] || { echo "variants-ab: $v printed no render time" >&2; exit 1; }
    echo "$v $ms"
  done
done | /usr/bin/python3 -c '
import statistics, sys
times = {}
for line in sys.stdin:
    name, ms = line.split()
    times.setdefault(name, []).append(float(ms))
if not times:
    sys.exit(1)
first_name, first = next(iter(times.items()))
print(f"| variant | runs | fastest (ms) | median (ms) | fastest / {first_name} | median / {first_name} |")
print("|---|---|---|---|---|---|")
for name, t in times.items():
    print(f"| {name} | {len(t)} | {min(t):.1f} | {statistics.median(t):.1f} | "
          f"{min(t) / min(first):.3f} | {statistics.median(t) / statistics.median(first):.3f} |")
'
