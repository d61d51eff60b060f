#!/usr/bin/env bash
# Validates raylab's CUPTI collector against Nsight Compute on the device, for each paper CUDA
# variant on the paper's scene, in both cache modes (none: kernel replay, caches as each pass
# finds them; all: L2 flushed before each pass, raylab by user replay):
#   - every catalog metric, per kernel launch, against `ncu --metrics` (same hardware metrics,
#     same formula): within 1% relative, or 0.5 points for percentages; ncu runs twice per mode
#     and its own spread is reported next to each deviation, and so does the collector (its
#     second run's moves are listed apart);
#   - the collector's pass count and metrics-pass wall time next to ncu's (reported);
#   - timed runs with only the Activity API on within 2% of runs without it.
# Writes a Markdown table to $OUT/metric-validation.md when $OUT is set, else to
# reports/baselines/metric-validation.md; exits 1 past a tolerance, 2 when it cannot run.
#
# With $OUT set, every run's files also go to $OUT/raw. Runs of different VARIANTS (one device
# call each) make one report when their raw/ folders are merged into one folder D:
#   /usr/bin/python3 profiling/validation/metric_validation.py --work D --report R.md VARIANT...
#
# Usage: scripts/validate-metrics.sh [RAYLAB_BINARY]
# Environment: NCU (ncu), SCENE (scenes/paper-benchmark.json; generated with the paper's
# generator when missing), WIDTH HEIGHT SPP DEPTH (1280 720 5 5, the paper's settings),
# VARIANTS ("calibration cuda-baseline cuda-fixed cuda-iterative cuda-shared"; "calibration" is
# raylab profile --calibration, kernels of known L2 and DRAM traffic), TIMING_RUNS (10).
set -euo pipefail
cd "$(dirname "$0")/.."

RAYLAB=${1:-${RAYLAB:-build/default/raylab}}
NCU=${NCU:-ncu}
SCENE=${SCENE:-scenes/paper-benchmark.json}
WIDTH=${WIDTH:-1280}
HEIGHT=${HEIGHT:-720}
SPP=${SPP:-5}
DEPTH=${DEPTH:-5}
VARIANTS=${VARIANTS:-"calibration cuda-baseline cuda-fixed cuda-iterative cuda-shared"}
TIMING_RUNS=${TIMING_RUNS:-10}
if [[ -n "${OUT:-}" ]]; then REPORT="$OUT/metric-validation.md"; else
  REPORT=reports/baselines/metric-validation.md; fi

die() { echo "validate-metrics: $*" >&2; exit 2; }
[[ -x "$RAYLAB" ]] || die "no raylab binary at $RAYLAB (build first, or pass its path)"
command -v "$NCU" >/dev/null || [[ -x "$NCU" ]] ||
  die "ncu not found (set NCU=/path/to/ncu; it ships with the CUDA toolkit's Nsight Compute)"
[[ -x /usr/bin/python3 ]] || die "/usr/bin/python3 not found (scripts/install-deps.sh installs it)"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if [[ ! -f "$SCENE" ]]; then
  echo "validate-metrics: $SCENE missing; generating the paper's 1000-sphere scene" >&2
  "$RAYLAB" scene generate --spheres 1000 --seed 1 -o "$work/paper-benchmark.json"
  SCENE="$work/paper-benchmark.json"
fi
"$RAYLAB" profile --list-metrics --json "$work/catalog.json" >/dev/null
# The hardware metrics of the whole catalog, plus the duration the collector always adds.
HW=$(/usr/bin/python3 -c '
import json, sys
c = json.load(open(sys.argv[1]))["catalog"]
# Name order, as the collector configures them (metrics_collector.cpp, configured_hw_metrics).
hw = sorted({h for m in c for h in m["hw_metrics"]} | {"gpu__time_duration.sum"})
print(",".join(hw))' "$work/catalog.json")

settings=(--scene "$SCENE" --width "$WIDTH" --height "$HEIGHT" --spp "$SPP" --depth "$DEPTH")
now() { date +%s.%N; }
# ncu's progress lines (with the pass count) are printed only without --csv: the first run of a
# mode exports a report, whose CSV is read back with --import.
run_ncu() {  # variant, cache mode, output stem; the target is in ${target[@]}, metrics in $hw
  local v=$1 mode=$2 stem=$3
  "$NCU" --metrics "$hw" --clock-control none --cache-control "$mode" --replay-mode kernel \
    -f -o "$stem" "$RAYLAB" profile "${target[@]}" --metrics none \
    >"$stem.log" 2>&1 ||
    die "ncu failed for $v (cache $mode): $(grep -m1 -i 'error' "$stem.log" || tail -n 1 "$stem.log")"
  "$NCU" --import "$stem.ncu-rep" --csv --print-units base >"$stem.csv" 2>&1 ||
    die "ncu --import failed for $stem: $(tail -n 1 "$stem.csv")"
}
run_raylab() {  # output stem, extra arguments; the target in ${target[@]}, mode in $mode
  local stem=$1; shift
  "$RAYLAB" profile "${target[@]}" --metrics all --cache-control "$mode" "$@" \
    --json "$stem.json" >"$stem.txt" ||
    # A failed calibration check exits 1 after writing its JSON: the report shows it.
    [[ $v == calibration && -s "$stem.json" ]] ||
    die "raylab profile failed for $v: $(tail -n 1 "$stem.txt")"
}
# The variant "calibration" is `raylab profile --calibration`: kernels of known traffic, whose
# checks read raw counters besides the catalog's (the JSON lists them); ncu collects them too.
calibration_hw() {
  "$RAYLAB" profile --calibration --metrics none --json "$work/calibration.counters.json" \
    >/dev/null || die "raylab profile --calibration failed"
  /usr/bin/python3 -c '
import json, sys
extra = json.load(open(sys.argv[2]))["calibration"]["counters"]
print(",".join(sorted(set(sys.argv[1].split(",")) | set(extra))))' "$HW" \
    "$work/calibration.counters.json"
}
for v in $VARIANTS; do
  target=("${settings[@]}" --variant "$v") hw=$HW
  if [[ $v == calibration ]]; then
    target=(--calibration)
    hw=$(calibration_hw) || exit 2
  fi
  for mode in none all; do
    # Timed runs (the Activity API's overhead) once per variant, with the kernel-replay pass.
    timing=(); [[ $mode == none ]] && timing=(--timing-runs "$TIMING_RUNS")
    echo "validate-metrics: $v: raylab profile --metrics all --cache-control $mode" >&2
    run_raylab "$work/$v.$mode.raylab" "${timing[@]}"
    run_raylab "$work/$v.$mode.raylab2"  # a second run: the collector's own spread
    # The same work without any of our CUPTI (ncu must be the only CUPTI client): warm-up + one
    # frame; the frame's launches are the last ones ncu reports.
    t0=$(now)
    "$RAYLAB" profile "${target[@]}" --metrics none >/dev/null
    t1=$(now)
    echo "validate-metrics: $v: ncu --cache-control $mode, twice" >&2
    run_ncu "$v" "$mode" "$work/$v.$mode.ncu1"
    t2=$(now)
    run_ncu "$v" "$mode" "$work/$v.$mode.ncu2"
    /usr/bin/python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]), float(sys.argv[3]) - float(sys.argv[2]))" \
      "$t0" "$t1" "$t2" >"$work/$v.$mode.walls"
  done
  if [[ -n "${OUT:-}" ]]; then
    mkdir -p "$OUT/raw"
    cp "$work/catalog.json" "$work/$v".*.{json,txt,csv,log,walls} "$OUT/raw/" 2>/dev/null || true
  fi
done

gpu=$(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null | head -n 1 || true)
header="GPU: ${gpu:-unknown}. Scene $SCENE, ${WIDTH}x${HEIGHT}, $SPP spp, depth $DEPTH. ncu with \
--clock-control none --replay-mode kernel and the same hardware metrics, in the same order."
mkdir -p "$(dirname "$REPORT")"
/usr/bin/python3 profiling/validation/metric_validation.py --work "$work" --report "$REPORT" \
  --header "$header" $VARIANTS
