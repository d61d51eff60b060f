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
#   /usr/bin/python3 reports/metric_validation.py --work D --report R.md VARIANT...
#
# PROCESSES=one compares the two tools inside one process (scripts/probe-in-ncu.sh found why:
# the paper kernels' cache counts differ between two processes of the same code): ncu profiles
# the warm-up frame's launches only (--launch-count), and the collector, without launch
# callbacks, which CUPTI refuses beside ncu (RAYLAB_PROBE_NO_SUBSCRIBE), and without its trace
# (RAYLAB_PROBE_NO_TRACE), profiles the next frame's launches in the same process. Each tool
# also runs alone: the collector for its timed runs, pass count and metrics-pass time, ncu for
# its pass count and wall time.
#
# Usage: scripts/validate-metrics.sh [RAYLAB_BINARY]
# Environment: NCU (ncu), SCENE (scenes/paper-benchmark.json; generated with the paper's
# generator when missing), WIDTH HEIGHT SPP DEPTH (1280 720 5 5, the paper's settings),
# VARIANTS ("calibration cuda-baseline cuda-fixed cuda-iterative cuda-shared"; "calibration" is
# raylab profile --calibration, kernels of known L2 and DRAM traffic), TIMING_RUNS (10),
# PROCESSES (two: each tool in its own process; one: both in one process, above).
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
PROCESSES=${PROCESSES:-two}
if [[ -n "${OUT:-}" ]]; then REPORT="$OUT/metric-validation.md"; else
  REPORT=reports/baselines/metric-validation.md; fi

die() { echo "validate-metrics: $*" >&2; exit 2; }
[[ $PROCESSES == one || $PROCESSES == two ]] || die "PROCESSES must be one or two, not '$PROCESSES'"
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
run_ncu() {  # variant, cache mode, output stem, [extra ncu arguments -- raylab profile arguments]
  # The target is in ${target[@]}, metrics in $hw; without raylab arguments, --metrics none.
  local v=$1 mode=$2 stem=$3 ncu_extra=() profile_args=(--metrics none)
  shift 3
  while (($#)) && [[ $1 != -- ]]; do ncu_extra+=("$1"); shift; done
  (($#)) && { shift; profile_args=("$@"); }
  "$NCU" --metrics "$hw" --clock-control none --cache-control "$mode" --replay-mode kernel \
    "${ncu_extra[@]}" -f -o "$stem" "$RAYLAB" profile "${target[@]}" "${profile_args[@]}" \
    >"$stem.log" 2>&1 ||
    [[ $v == calibration && ${#ncu_extra[@]} -gt 0 && -s "${profile_args[-1]}" ]] ||
    die "ncu failed for $v (cache $mode): $(grep -m1 -i 'error' "$stem.log" || tail -n 1 "$stem.log")"
  "$NCU" --import "$stem.ncu-rep" --csv --print-units base >"$stem.csv" 2>&1 ||
    die "ncu --import failed for $stem: $(tail -n 1 "$stem.csv")"
}
# One process (PROCESSES=one): ncu profiles the warm-up frame's $launches launches, the collector
# the next frame's; the collector's JSON is the comparison's raylab side, ncu's report its ncu side.
run_both() {  # variant, cache mode, output stem of the ncu side, JSON of the collector's side
  local v=$1 mode=$2 stem=$3 json=$4
  RAYLAB_PROBE_NO_SUBSCRIBE=1 RAYLAB_PROBE_NO_TRACE=1 run_ncu "$v" "$mode" "$stem" \
    --launch-count "$launches" -- --metrics all --cache-control "$mode" --json "$json"
  [[ -s $json ]] || die "the collector wrote no $json beside ncu: $(grep -m1 -i 'error' "$stem.log")"
}
launch_count() {  # the kernel launches of one frame, from a collector's JSON
  /usr/bin/python3 -c 'import json, sys; print(len(json.load(open(sys.argv[1]))["metrics"]["kernels"]))' "$1"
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
    if [[ $PROCESSES == two ]]; then
      run_raylab "$work/$v.$mode.raylab" "${timing[@]}"
      run_raylab "$work/$v.$mode.raylab2"  # a second run: the collector's own spread
    else
      run_raylab "$work/$v.$mode.raylab.alone" "${timing[@]}"
      launches=$(launch_count "$work/$v.$mode.raylab.alone.json")
    fi
    # The same work without any of our CUPTI (ncu must be the only CUPTI client): warm-up + one
    # frame; the frame's launches are the last ones ncu reports.
    t0=$(now)
    "$RAYLAB" profile "${target[@]}" --metrics none >/dev/null
    t1=$(now)
    if [[ $PROCESSES == two ]]; then
      echo "validate-metrics: $v: ncu --cache-control $mode, twice" >&2
      run_ncu "$v" "$mode" "$work/$v.$mode.ncu1"
      t2=$(now)
      run_ncu "$v" "$mode" "$work/$v.$mode.ncu2"
    else
      echo "validate-metrics: $v: ncu --cache-control $mode alone, then twice with the collector" >&2
      run_ncu "$v" "$mode" "$work/$v.$mode.ncu.alone"
      t2=$(now)
      run_both "$v" "$mode" "$work/$v.$mode.ncu1" "$work/$v.$mode.raylab.json"
      run_both "$v" "$mode" "$work/$v.$mode.ncu2" "$work/$v.$mode.raylab2.json"
    fi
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
[[ $PROCESSES == one ]] && header+=" Both tools in one process: ncu profiled the warm-up \
frame's launches, the collector the next frame's (PROCESSES=one); pass counts, wall times and \
timed runs are each tool's run alone."

mkdir -p "$(dirname "$REPORT")"
/usr/bin/python3 reports/metric_validation.py --work "$work" --report "$REPORT" --header "$header" \
  $VARIANTS
