#!/usr/bin/env bash
# Validates raylab's CUPTI collector against Nsight Compute on the device, for each paper CUDA
# variant on the paper's scene:
#   - every catalog metric, per kernel launch, against `ncu --metrics` (same hardware metrics,
#     same formula): within 1% relative, or 0.5 points for percentages;
#   - the collector's pass count and metrics-pass wall time next to ncu's (reported);
#   - timed runs with only the Activity API on within 2% of runs without it.
# Writes a Markdown table to $OUT/metric-validation.md when $OUT is set, else to
# reports/baselines/metric-validation.md; exits 1 past a tolerance, 2 when it cannot run.
#
# Usage: scripts/validate-metrics.sh [RAYLAB_BINARY]
# Environment: NCU (ncu), SCENE (scenes/paper-benchmark.json; generated with the paper's
# generator when missing), WIDTH HEIGHT SPP DEPTH (1280 720 5 5, the paper's settings),
# VARIANTS ("cuda-baseline cuda-fixed cuda-iterative cuda-shared"), TIMING_RUNS (10).
set -euo pipefail
cd "$(dirname "$0")/.."

RAYLAB=${1:-${RAYLAB:-build/default/raylab}}
NCU=${NCU:-ncu}
SCENE=${SCENE:-scenes/paper-benchmark.json}
WIDTH=${WIDTH:-1280}
HEIGHT=${HEIGHT:-720}
SPP=${SPP:-5}
DEPTH=${DEPTH:-5}
VARIANTS=${VARIANTS:-"cuda-baseline cuda-fixed cuda-iterative cuda-shared"}
TIMING_RUNS=${TIMING_RUNS:-10}
if [[ -n "${OUT:-}" ]]; then REPORT="$OUT/metric-validation.md"; else
  REPORT=reports/baselines/metric-validation.md; fi

die() { echo "validate-metrics: $*" >&2; exit 2; }
[[ -x "$RAYLAB" ]] || die "no raylab binary at $RAYLAB (build first, or pass its path)"
command -v "$NCU" >/dev/null || [[ -x "$NCU" ]] ||
  die "ncu not found (set NCU=/path/to/ncu; it ships with the CUDA toolkit's Nsight Compute)"
command -v python3 >/dev/null || die "python3 not found"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if [[ ! -f "$SCENE" ]]; then
  echo "validate-metrics: $SCENE missing; generating the paper's 1000-sphere scene" >&2
  "$RAYLAB" scene generate --spheres 1000 --seed 1 -o "$work/paper-benchmark.json"
  SCENE="$work/paper-benchmark.json"
fi
"$RAYLAB" profile --list-metrics --json "$work/catalog.json" >/dev/null
# The hardware metrics of the whole catalog, plus the duration the collector always adds.
HW=$(python3 -c '
import json, sys
c = json.load(open(sys.argv[1]))["catalog"]
hw = sorted({h for m in c for h in m["hw_metrics"]} | {"gpu__time_duration.sum"})
print(",".join(hw))' "$work/catalog.json")

settings=(--scene "$SCENE" --width "$WIDTH" --height "$HEIGHT" --spp "$SPP" --depth "$DEPTH")
now() { date +%s.%N; }
for v in $VARIANTS; do
  echo "validate-metrics: $v: raylab profile --metrics all" >&2
  "$RAYLAB" profile "${settings[@]}" --variant "$v" --metrics all \
    --timing-runs "$TIMING_RUNS" --json "$work/$v.raylab.json" >"$work/$v.raylab.txt" ||
    die "raylab profile failed for $v: $(tail -n 1 "$work/$v.raylab.txt")"
  # The same work without any of our CUPTI (ncu must be the only CUPTI client): warm-up + one
  # frame; the frame's launches are the last ones ncu reports.
  t0=$(now)
  "$RAYLAB" profile "${settings[@]}" --variant "$v" --metrics none >/dev/null
  t1=$(now)
  echo "validate-metrics: $v: ncu --metrics (${HW//,/ })" >&2
  "$NCU" --metrics "$HW" --clock-control none --cache-control none --replay-mode kernel \
    --csv --print-units base \
    "$RAYLAB" profile "${settings[@]}" --variant "$v" --metrics none >"$work/$v.ncu.txt" 2>&1 ||
    die "ncu failed for $v: $(grep -m1 -i 'error' "$work/$v.ncu.txt" || tail -n 1 "$work/$v.ncu.txt")"
  t2=$(now)
  # ncu once more: its own run-to-run spread, the floor for metrics that depend on what the
  # caches hold when the kernel starts (DRAM reads, L2 hit rates).
  "$NCU" --metrics "$HW" --clock-control none --cache-control none --replay-mode kernel \
    --csv --print-units base \
    "$RAYLAB" profile "${settings[@]}" --variant "$v" --metrics none >"$work/$v.ncu2.txt" 2>&1 ||
    die "ncu (second run) failed for $v"
  if [[ -n "${OUT:-}" ]]; then mkdir -p "$OUT/raw"; cp "$work/$v".* "$OUT/raw/"; fi
  python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]), float(sys.argv[3]) - float(sys.argv[2]))" \
    "$t0" "$t1" "$t2" >"$work/$v.walls"
done

mkdir -p "$(dirname "$REPORT")"
python3 - "$work" "$REPORT" "$SCENE" "$WIDTH" "$HEIGHT" "$SPP" "$DEPTH" $VARIANTS <<'PY'
import csv, io, json, math, re, subprocess, sys
work, report, scene, width, height, spp, depth, *variants = sys.argv[1:]
catalog = json.load(open(f"{work}/catalog.json"))["catalog"]
TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")

def evaluate(formula, hw):
    # The catalog's formulas are sums and products of hardware metrics (+ - * and numbers).
    expr = TOKEN.sub(lambda m: repr(float(hw[m.group(0)])), formula)
    try:
        return eval(expr, {"__builtins__": {}}, {})
    except ZeroDivisionError:
        return 0.0

def number(text):
    text = text.replace(",", "").strip()
    try:
        return float(text)
    except ValueError:
        return math.nan

def ncu_launches(path):
    text = open(path, errors="replace").read()
    passes = [int(p) for p in re.findall(r"(\d+)\s+pass(?:es)?\b", text)]
    lines = [l for l in text.splitlines() if l.startswith('"')]
    launches = {}
    order = []
    for row in csv.DictReader(io.StringIO("\n".join(lines))):
        launch = row["ID"]
        if launch not in launches:
            launches[launch] = {"name": row.get("Kernel Name", ""), "hw": {}}
            order.append(launch)
        launches[launch]["hw"][row["Metric Name"]] = number(row["Metric Value"])
    return [launches[i] for i in order], passes

def deviation(a, b, pct):
    """Points for percentages, relative otherwise; NaN when either is missing."""
    if any(math.isnan(x) for x in (a, b)):
        return math.nan
    if pct:
        return abs(a - b)
    scale = max(abs(a), abs(b))
    return 0.0 if scale < 1e-12 else abs(a - b) / scale

def within(a, b, pct):
    if any(math.isnan(x) for x in (a, b)):
        return False, math.nan
    if pct:
        d = abs(a - b)
        return d <= 0.5, d
    scale = max(abs(a), abs(b))
    if scale < 1e-12:
        return True, 0.0
    d = abs(a - b) / scale
    return d <= 0.01, d

try:
    gpu = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version", "--format=csv,noheader"],
                         capture_output=True, text=True).stdout.strip() or "unknown GPU"
except OSError:
    gpu = "unknown GPU (no nvidia-smi)"
out = [f"# Metric validation: raylab's CUPTI collector against Nsight Compute", "",
       f"GPU: {gpu}. Scene {scene}, {width}x{height}, {spp} spp, depth {depth}. "
       f"ncu with --clock-control none --cache-control none --replay-mode kernel. "
       f"Tolerance: 1% relative, 0.5 points for percentages; Activity API overhead <= 2%. "
       f"ncu ran twice: where its two runs differ by more than the tolerance (metrics that depend "
       f"on what the caches hold at the kernel's start), raylab passes when it is no further from "
       f"ncu's first run than ncu's second run is (marked 'spread').", ""]
failures = []
summary = ["| variant | launches | raylab passes | ncu passes | raylab metrics pass (ms) | "
           "ncu run minus plain run (ms) | median ms without trace | with trace | overhead | ok |",
           "|---|---|---|---|---|---|---|---|---|---|"]
details = []
for v in variants:
    r = json.load(open(f"{work}/{v}.raylab.json"))
    m = r["metrics"]
    kernels = m.get("kernels", [])
    launches, ncu_passes = ncu_launches(f"{work}/{v}.ncu.txt")
    launches2, _ = ncu_launches(f"{work}/{v}.ncu2.txt")
    plain_s, ncu_s = (float(x) for x in open(f"{work}/{v}.walls").read().split())
    ok = True
    if len(launches) < len(kernels) or not kernels:
        failures.append(f"{v}: raylab saw {len(kernels)} launches, ncu {len(launches)}")
        ok = False
    compared = launches[len(launches) - len(kernels):] if kernels else []
    compared2 = launches2[len(launches2) - len(kernels):] if kernels else []
    if len(compared2) != len(compared):
        compared2 = compared
    rows = []
    for c in catalog:
        results = []
        for k, n, n2 in zip(kernels, compared, compared2):
            ours = k["values"][c["name"]]["value"]
            ours = math.nan if ours is None else ours
            try:
                theirs = evaluate(c["formula"], n["hw"])
                theirs2 = evaluate(c["formula"], n2["hw"])
            except KeyError:
                theirs = theirs2 = math.nan
            good, dev = within(ours, theirs, c["is_percentage"])
            spread = deviation(theirs2, theirs, c["is_percentage"])
            by_spread = False
            if not good and not math.isnan(dev) and not math.isnan(spread) and dev <= spread:
                good = by_spread = True
            # Failing launches first, then the largest deviation.
            results.append((not good, math.inf if math.isnan(dev) else dev, k["name"], ours,
                            theirs, dev, good, spread, by_spread))
        if not results:
            continue
        _, _, name, ours, theirs, dev, good, spread, by_spread = max(results)
        if not good:
            ok = False
            failures.append(f"{v}: {c['name']} raylab {ours} vs ncu {theirs}")
        tol = "0.5 pt" if c["is_percentage"] else "1%"
        fmt = (lambda d: f"{d:.3f} pt") if c["is_percentage"] else (lambda d: f"{d * 100:.3f}%")
        verdict = "spread" if by_spread else "yes" if good else "NO"
        rows.append(f"| {c['name']} | {c['unit']} | {name} | {ours:.6g} | {theirs:.6g} | "
                    f"{fmt(dev)} | {fmt(spread)} | {tol} | {verdict} |")
    t = r.get("timing", {})
    overhead = t.get("trace_overhead_pct", math.nan)
    if not (overhead <= 2.0):
        ok = False
        failures.append(f"{v}: Activity API overhead {overhead:.2f}% > 2%")
    np_ = max(ncu_passes) if ncu_passes else "?"
    summary.append(f"| {v} | {len(kernels)} | {m.get('passes')} | {np_} | "
                   f"{m.get('collection_ms', math.nan):.1f} | {(ncu_s - plain_s) * 1000:.1f} | "
                   f"{t.get('median_ms_without_trace', math.nan):.3f} | "
                   f"{t.get('median_ms_with_trace', math.nan):.3f} | {overhead:+.2f}% | "
                   f"{'yes' if ok else 'NO'} |")
    details += [f"## {v}", "", "Worst launch per metric.", "",
                "| metric | unit | kernel | raylab | ncu | deviation | ncu run 2 vs 1 | tolerance | ok |",
                "|---|---|---|---|---|---|---|---|---|", *rows, ""]
out += ["## Summary", "", *summary, "", *details]
if failures:
    out += ["## Past tolerance", "", *[f"- {f}" for f in failures], ""]
open(report, "w").write("\n".join(out) + "\n")
print(f"validate-metrics: wrote {report}" + (f"; {len(failures)} past tolerance" if failures else "; all within tolerance"))
sys.exit(1 if failures else 0)
PY
