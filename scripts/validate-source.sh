#!/usr/bin/env bash
# Validates `raylab profile --source` (per-source-line CUPTI SASS counters and PC sampling)
# against Nsight Compute's source page, for each variant on the paper's scene:
#   - raylab profile --source --json: the frame's kernels, per source line;
#   - ncu on the same frame of the same inputs (`raylab profile --metrics none`, warm-up then
#     the frame: ncu profiles only the frame's launches, found by a first cheap ncu run), with
#     the SourceCounters and WarpStateStats sections, PC sampling at raylab's period, the source
#     page exported as CSV (--print-source cuda,sass, and the SASS view: every instruction);
#   - profiling/validation/source_validation.py: per kernel, every PC's warp and thread
#     instructions equal to the SASS view's at the same offset; per line, both tools' counts
#     grouped by raylab's line of each PC: instructions executed and divergent branch targets
#     equal on every line, the five lines with the most PC samples the same in both, each
#     line's share of the samples within 5 points; and ncu's source-page rows (which add the
#     inlined callees ncu also lists under a call site) equal to raylab's per-PC counts summed
#     at ncu's level. It reruns offline on the recorded files: source_validation.py --from DIR.
# Writes the Markdown report to $OUT/source-validation-<gpu>-<commit>.md when $OUT is set, else
# to reports/baselines/source-validation-<gpu>-<commit>.md; every run's files (logs, raylab's
# JSON, ncu's CSVs, the exact commands) go to $OUT/source-validation/ (without $OUT:
# out/source-validation/). Exits 0 when every check passes, 1 when one fails, 2 when it cannot
# run (a variant the tools could not profile is reported as such and the others still are).
#
# Usage: scripts/validate-source.sh [RAYLAB_BINARY]
# Environment: RAYLAB_BIN (build/gpu/raylab), NCU (ncu on PATH, else
# /opt/nvidia/nsight-compute/2025.3.1/ncu), SCENE (scenes/paper-benchmark.json; generated with
# the paper's generator when missing), WIDTH HEIGHT SPP DEPTH (1280 720 5 5, the paper's
# settings), VARIANTS ("cuda-fixed cuda-iterative cuda-bvh"), SAMPLING_PERIOD (log2 cycles,
# 5..31, for both tools; default: CUPTI's choice, which ncu is then given), LAUNCH_SKIP and
# LAUNCH_COUNT (the frame's launches among those of `--metrics none`, when they are not the
# second half), MIN_SAMPLES (1000: fewer samples in a kernel and its sampling is not judged),
# KEEP_REPORTS=1 (also keep ncu's .ncu-rep files with the logs).
set -euo pipefail
cd "$(dirname "$0")/.."

RAYLAB=${1:-${RAYLAB_BIN:-build/gpu/raylab}}
if [[ -z ${NCU:-} ]]; then
  NCU=ncu
  command -v ncu >/dev/null || [[ ! -x /opt/nvidia/nsight-compute/2025.3.1/ncu ]] ||
    NCU=/opt/nvidia/nsight-compute/2025.3.1/ncu
fi
SCENE=${SCENE:-scenes/paper-benchmark.json}
WIDTH=${WIDTH:-1280}
HEIGHT=${HEIGHT:-720}
SPP=${SPP:-5}
DEPTH=${DEPTH:-5}
VARIANTS=${VARIANTS:-"cuda-fixed cuda-iterative cuda-bvh"}
MIN_SAMPLES=${MIN_SAMPLES:-1000}
LOGS=${OUT:-out}/source-validation
PY=/usr/bin/python3
COMPARE=profiling/validation/source_validation.py

die() { echo "validate-source: $*" >&2; exit 2; }
[[ -x "$RAYLAB" ]] || die "no raylab binary at $RAYLAB (build first: cmake --preset gpu && cmake --build --preset gpu; or pass its path)"
command -v "$NCU" >/dev/null || [[ -x "$NCU" ]] ||
  die "ncu not found (set NCU=/path/to/ncu; it ships with the CUDA toolkit's Nsight Compute)"
[[ -x $PY ]] || die "$PY not found (scripts/install-deps.sh installs it)"
if [[ -n ${SAMPLING_PERIOD:-} ]] && ! [[ $SAMPLING_PERIOD =~ ^[0-9]+$ && $SAMPLING_PERIOD -ge 5 &&
  $SAMPLING_PERIOD -le 31 ]]; then
  die "SAMPLING_PERIOD is log2 of the period in cycles, 5 to 31 (got $SAMPLING_PERIOD)"
fi

mkdir -p "$LOGS"
work=$(mktemp -d)  # ncu's reports, which can be large, stay out of $OUT unless KEEP_REPORTS=1
trap 'rm -rf "$work"' EXIT
if [[ ! -f "$SCENE" ]]; then
  echo "validate-source: $SCENE missing; generating the paper's 1000-sphere scene" >&2
  "$RAYLAB" scene generate --spheres 1000 --seed 1 -o "$work/paper-benchmark.json"
  SCENE="$work/paper-benchmark.json"
fi
settings=(--scene "$SCENE" --width "$WIDTH" --height "$HEIGHT" --spp "$SPP" --depth "$DEPTH")
: >"$LOGS/commands.txt"
run() {  # log file, command...: runs it, the command line recorded in commands.txt
  local log=$1; shift
  printf '%q ' "$@" >>"$LOGS/commands.txt"
  printf '> %q\n' "$log" >>"$LOGS/commands.txt"
  "$@" >"$log" 2>&1
}
# Why a step failed: ncu's first error line, else the log's last line.
why() { grep -m1 -E '==ERROR==|error' "$1" || tail -n 1 "$1"; }

# One variant; on failure the reason goes to $LOGS/$v.error (the report shows it) and the
# function returns 1.
profile_variant() {
  local v=$1 stem="$LOGS/$1" rep="$work/$1"
  local -a target=("${settings[@]}" --variant "$v") period=()
  local interval skip count
  [[ -n ${SAMPLING_PERIOD:-} ]] && period=(--sampling-period "$SAMPLING_PERIOD")
  fail() { echo "$*" >"$stem.error"; echo "validate-source: $v: $*" >&2; return 1; }

  echo "validate-source: $v: raylab profile --source" >&2
  if ! run "$stem.raylab.txt" "$RAYLAB" profile "${target[@]}" --source "${period[@]}" \
    --json "$stem.raylab.json"; then
    # A failed per-line check (exit 1) still writes the profile: the report shows raylab's check.
    [[ -s "$stem.raylab.json" ]] ||
      { fail "raylab profile --source failed: $(why "$stem.raylab.txt")"; return 1; }
    echo "validate-source: $v: raylab profile --source exited non-zero: $(tail -n 1 "$stem.raylab.txt")" >&2
  fi
  # ncu samples every 2^(5 + interval) cycles; raylab's period_cycles is 2^period.
  interval=$("$PY" "$COMPARE" --sampling-interval "$stem.raylab.json" 2>"$stem.interval.err") ||
    { fail "$(cat "$stem.interval.err")"; return 1; }

  # Which launches are the frame's: every launch of warm-up + frame, timed only (one pass).
  echo "validate-source: $v: ncu, the launches of warm-up and frame" >&2
  run "$stem.launches.log" "$NCU" --metrics gpu__time_duration.sum --clock-control none \
    -f -o "$rep.launches" "$RAYLAB" profile "${target[@]}" --metrics none ||
    { fail "ncu failed listing the launches: $(why "$stem.launches.log")"; return 1; }
  run "$stem.launches.csv" "$NCU" --import "$rep.launches.ncu-rep" --page raw --csv ||
    { fail "ncu --import failed: $(why "$stem.launches.csv")"; return 1; }
  if [[ -n ${LAUNCH_SKIP:-} ]]; then
    skip=$LAUNCH_SKIP
    count=${LAUNCH_COUNT:-$(( $("$PY" "$COMPARE" --count-launches "$stem.launches.csv") - skip ))}
  else
    read -r skip count < <("$PY" "$COMPARE" --launch-skip "$stem.launches.csv" 2>"$stem.skip.err" ||
      echo "error")
    [[ $skip != error ]] || { fail "$(cat "$stem.skip.err")"; return 1; }
  fi

  echo "validate-source: $v: ncu --section SourceCounters --section WarpStateStats on launches $skip..$((skip + count - 1))" >&2
  run "$stem.ncu.log" "$NCU" --section SourceCounters --section WarpStateStats \
    --warp-sampling-interval "$interval" --import-source yes \
    --clock-control none --cache-control none --replay-mode kernel \
    --launch-skip "$skip" --launch-count "$count" \
    -f -o "$rep.source" "$RAYLAB" profile "${target[@]}" --metrics none ||
    { fail "ncu failed: $(why "$stem.ncu.log")"; return 1; }
  run "$stem.frame.csv" "$NCU" --import "$rep.source.ncu-rep" --page raw --csv ||
    { fail "ncu --import failed: $(why "$stem.frame.csv")"; return 1; }
  "$PY" "$COMPARE" --check-launches "$stem.launches.csv" "$stem.frame.csv" "$skip" "$count" \
    2>"$stem.check.err" || { fail "$(cat "$stem.check.err")"; return 1; }
  # The source page: each CUDA line with the SASS listed under it (only this view and the
  # SASS view carry the metrics), and the SASS view (every instruction) for the kernel totals.
  run "$stem.source.csv" "$NCU" --import "$rep.source.ncu-rep" --page source --csv \
    --print-source cuda,sass ||
    { fail "ncu --page source failed: $(why "$stem.source.csv")"; return 1; }
  run "$stem.sass.csv" "$NCU" --import "$rep.source.ncu-rep" --page source --csv \
    --print-source sass ||
    { fail "ncu --page source --print-source sass failed: $(why "$stem.sass.csv")"; return 1; }
  if [[ -n ${KEEP_REPORTS:-} ]]; then cp "$rep.source.ncu-rep" "$LOGS/"; fi
  rm -f "$stem".*.err
}

for v in $VARIANTS; do
  rm -f "$LOGS/$v".*
  profile_variant "$v" || true
done

gpu_full=$(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null | head -n 1 || true)
gpu=$(echo "$gpu_full" | grep -o -i -E 'h100|h200|a100|l40s?' | head -n 1 | tr '[:upper:]' '[:lower:]' || true)
# The commit of the binary measured (its profile's git_commit), else the checkout's.
commit=$(for v in $VARIANTS; do
  [[ -s "$LOGS/$v.raylab.json" ]] &&
    "$PY" -c 'import json, sys; print(json.load(open(sys.argv[1])).get("git_commit", "")[:7])' \
      "$LOGS/$v.raylab.json" 2>/dev/null && break
done | head -n 1 || true)
[[ -n $commit ]] || commit=$(git rev-parse --short=7 HEAD 2>/dev/null || echo unknown)
name="source-validation-${gpu:-gpu}-$commit.md"
if [[ -n "${OUT:-}" ]]; then REPORT="$OUT/$name"; else REPORT="reports/baselines/$name"; fi
ncu_version=$("$NCU" --version 2>/dev/null | tail -n 1 || echo "version unknown")
header="GPU: ${gpu_full:-unknown}. ncu: $ncu_version. Scene $SCENE, ${WIDTH}x${HEIGHT}, $SPP spp, \
depth $DEPTH. ncu with --section SourceCounters --section WarpStateStats, --warp-sampling-interval \
at raylab's period, --clock-control none --cache-control none --replay-mode kernel, on the frame's \
launches of \`raylab profile --metrics none\`; the source page exported with --page source --csv \
--print-source cuda,sass (and sass). Every command: $LOGS/commands.txt."
mkdir -p "$(dirname "$REPORT")"
# shellcheck disable=SC2086  # VARIANTS is a list
"$PY" "$COMPARE" --work "$LOGS" --report "$REPORT" --header "$header" \
  --min-samples "$MIN_SAMPLES" $VARIANTS
