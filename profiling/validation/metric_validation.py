"""The report of scripts/validate-metrics.sh: raylab's CUPTI collector against Nsight Compute.

For each variant and each cache mode ("none": caches as the pass finds them; "all": L2 flushed
before each pass), the work directory holds
  VARIANT.MODE.raylab.json   raylab profile --metrics all --cache-control MODE --json
  VARIANT.MODE.raylab2.json  the same, second run (optional): the collector's own spread
  VARIANT.MODE.ncu1.csv      ncu --csv --print-units base (details page), first run
  VARIANT.MODE.ncu2.csv      the same, second run: ncu's own run-to-run spread
  VARIANT.MODE.ncu1.log      the first run's progress lines ("... - 5 passes")
  VARIANT.MODE.walls         seconds of a plain run and of the first ncu run
and catalog.json is `raylab profile --list-metrics --json`. Every catalog metric is evaluated
from ncu's hardware values with the catalog's own formula and compared per launch: within 1%
relative, or 0.5 points for percentages. Where a tool's two runs differ by more than that (metrics
that depend on what the caches hold, or on clocks), raylab also passes when it is no further from
ncu's first run than the larger of the two tools' own spreads ("spread"). Exit status 1 when
anything is past tolerance.
"""

import argparse
import csv
import io
import json
import math
import re
import sys

MODES = ("none", "all")
MODE_TITLES = {"none": "caches as found (kernel replay; ncu --cache-control none)",
               "all": "L2 flushed before each pass (raylab user replay; ncu --cache-control all)"}
RELATIVE_TOLERANCE = 0.01
POINT_TOLERANCE = 0.5
OVERHEAD_LIMIT_PCT = 2.0
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")


def evaluate(formula, hw):
    """The catalog's formulas are sums, products and quotients of hardware metrics and numbers.
    A hardware metric missing from `hw` raises KeyError; a zero denominator gives 0, as the
    collector's evaluator does."""
    expr = _TOKEN.sub(lambda m: repr(float(hw[m.group(0)])), formula)
    try:
        return eval(expr, {"__builtins__": {}}, {})  # noqa: S307 - only numbers and + - * / ( )
    except ZeroDivisionError:
        return 0.0


def number(text):
    text = text.replace(",", "").strip()
    try:
        return float(text)
    except ValueError:
        return math.nan


def ncu_launches(text):
    """Launches in order, each {"name", "hw": {metric: value}}, from ncu's details-page CSV."""
    lines = [line for line in text.splitlines() if line.startswith('"')]
    launches, order = {}, []
    for row in csv.DictReader(io.StringIO("\n".join(lines))):
        launch = row["ID"]
        if launch not in launches:
            launches[launch] = {"name": row.get("Kernel Name", ""), "hw": {}}
            order.append(launch)
        launches[launch]["hw"][row["Metric Name"]] = number(row["Metric Value"])
    return [launches[i] for i in order]


def ncu_passes(log_text):
    """The largest pass count in ncu's progress lines ("... 100% - 5 passes"), or None."""
    passes = [int(p) for p in re.findall(r"(\d+)\s+pass(?:es)?\b", log_text)]
    return max(passes) if passes else None


def deviation(a, b, is_percentage):
    """Points for percentages, relative otherwise; NaN when either is missing."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if is_percentage:
        return abs(a - b)
    scale = max(abs(a), abs(b))
    return 0.0 if scale < 1e-12 else abs(a - b) / scale


def tolerance(is_percentage):
    return POINT_TOLERANCE if is_percentage else RELATIVE_TOLERANCE


def verdict(ours, ours2, theirs, theirs2, is_percentage):
    """("yes" | "spread" | "NO", deviation, ncu's own spread, the collector's own spread).
    Past the tolerance, a deviation no larger than the larger of the two tools' own run-to-run
    spreads cannot be told from noise: marked "spread". A spread is NaN without a second run."""
    dev = deviation(ours, theirs, is_percentage)
    spread = deviation(theirs2, theirs, is_percentage)
    own = deviation(ours2, ours, is_percentage)
    limit = tolerance(is_percentage)
    if math.isnan(dev):
        return "NO", dev, spread, own
    if dev <= limit:
        return "yes", dev, spread, own
    noise = max((x for x in (spread, own) if not math.isnan(x)), default=math.nan)
    if not math.isnan(noise) and dev <= noise:
        return "spread", dev, spread, own
    return "NO", dev, spread, own


def value_of(kernel, metric_name):
    """A launch's value of a catalog metric in raylab's JSON, NaN when it has none."""
    value = kernel["values"].get(metric_name, {}).get("value")
    return math.nan if value is None else float(value)


def compare_mode(catalog, raylab, ncu1, ncu2, raylab2=None):
    """Per catalog metric, the worst launch: (metric, kernel, ours, theirs, verdict, dev, spread,
    own spread), plus a list of failures. raylab's launches are matched with ncu's last ones (ncu
    also sees the warm-up frame); `raylab2`, the collector's second run, with raylab's."""
    kernels = raylab.get("metrics", {}).get("kernels", [])
    failures = []
    if not kernels or len(ncu1) < len(kernels):
        failures.append(f"raylab saw {len(kernels)} launches, ncu {len(ncu1)}")
        return [], failures
    first = ncu1[len(ncu1) - len(kernels):]
    second = ncu2[len(ncu2) - len(kernels):] if len(ncu2) >= len(kernels) else first
    again = (raylab2 or {}).get("metrics", {}).get("kernels", [])
    if len(again) != len(kernels):
        again = [{"values": {}}] * len(kernels)
    rows = []
    for metric in catalog:
        results = []
        for k, k2, n1, n2 in zip(kernels, again, first, second):
            ours, ours2 = value_of(k, metric["name"]), value_of(k2, metric["name"])
            try:
                theirs, theirs2 = evaluate(metric["formula"], n1["hw"]), evaluate(metric["formula"], n2["hw"])
            except KeyError:
                theirs = theirs2 = math.nan
            v, dev, spread, own = verdict(ours, ours2, theirs, theirs2, metric["is_percentage"])
            # Failing launches first, then the largest deviation.
            results.append((v == "NO", math.inf if math.isnan(dev) else dev,
                            (metric, k["name"], ours, theirs, v, dev, spread, own)))
        row = max(results, key=lambda r: (r[0], r[1]))[2]
        if row[4] == "NO":
            failures.append(f"{metric['name']}: raylab {row[2]:.6g} against ncu {row[3]:.6g}")
        rows.append(row)
    return rows, failures


def fmt_dev(d, is_percentage):
    if math.isnan(d):
        return "n/a"
    return f"{d:.3f} pt" if is_percentage else f"{d * 100:.3f}%"


def fmt_num(x):
    return "n/a" if isinstance(x, float) and math.isnan(x) else f"{x:.6g}"


def read(path):
    with open(path, errors="replace") as f:
        return f.read()


def calibration_rows(raylab, ncu_launch_list):
    """The calibration's checks (raylab profile --calibration) with ncu's reading of the same
    counters beside raylab's: [(kernel, quantity, low, high, ours, ok, theirs, ncu_ok)]."""
    checks = raylab.get("calibration", {}).get("checks", [])
    kernels = raylab.get("metrics", {}).get("kernels", [])
    launches = ncu_launch_list[len(ncu_launch_list) - len(kernels):] if kernels else []
    by_kernel = {}
    for k, launch in zip(kernels, launches):
        hw = launch["hw"]
        sectors = hw.get("lts__t_sectors_srcunit_tex_op_read.sum", math.nan)
        hits = hw.get("lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum", math.nan)
        by_kernel[k["name"]] = {
            "L2 TEX read sectors": sectors,
            "L2 TEX read hit %": 100 * hits / sectors if sectors else math.nan,
            "DRAM bytes read": hw.get("dram__bytes_read.sum", math.nan)}
    rows = []
    for c in checks:
        theirs = next((q[c["quantity"]] for name, q in by_kernel.items() if c["kernel"] in name),
                      math.nan)
        ours = math.nan if c["measured"] is None else float(c["measured"])
        rows.append((c["kernel"], c["quantity"], c["low"], c["high"], ours, c["ok"], theirs,
                     c["low"] <= theirs <= c["high"]))
    return rows


def own_spread(catalog, first, second):
    """Catalog metrics whose value differs between the collector's two runs by more than the
    tolerance, worst launch each: [(metric, kernel, value, value2, deviation)], and how many
    metrics were compared."""
    k1 = first.get("metrics", {}).get("kernels", [])
    k2 = second.get("metrics", {}).get("kernels", [])
    rows, compared = [], 0
    for metric in catalog:
        worst = None
        for a, b in zip(k1, k2):
            x, y = value_of(a, metric["name"]), value_of(b, metric["name"])
            if math.isnan(x) or math.isnan(y):
                continue
            dev = deviation(y, x, metric["is_percentage"])
            if worst is None or dev > worst[4]:
                worst = (metric, a["name"], x, y, dev)
        if worst is None:
            continue
        compared += 1
        if worst[4] > tolerance(metric["is_percentage"]):
            rows.append(worst)
    return rows, compared


def build_report(work, catalog, variants, header):
    out = ["# Metric validation: raylab's CUPTI collector against Nsight Compute", "", header, "",
           f"Tolerance: 1% relative, 0.5 points for percentages; Activity API overhead <= "
           f"{OVERHEAD_LIMIT_PCT:g}%. Each cache mode ran ncu twice, and the collector twice "
           f"where the spread columns say so. Past the tolerance, raylab passes when its "
           f"deviation from ncu's first run is no larger than either tool's own run-to-run "
           f"spread (marked 'spread'): such a deviation cannot be told from noise.", "",
           "Modes:", *[f"- `{m}`: {MODE_TITLES[m]}" for m in MODES], ""]
    summary = ["| variant | cache | launches | raylab passes | ncu passes | raylab metrics pass (ms) "
               "| ncu run minus plain run (ms) | median ms without trace | with trace | overhead | "
               "metrics past tolerance |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    details, failures, calibration, spread_rows = [], [], [], []
    for v in variants:
        compared = {}
        for mode in MODES:
            raylab = json.loads(read(f"{work}/{v}.{mode}.raylab.json"))
            ncu1 = ncu_launches(read(f"{work}/{v}.{mode}.ncu1.csv"))
            ncu2 = ncu_launches(read(f"{work}/{v}.{mode}.ncu2.csv"))
            passes = ncu_passes(read(f"{work}/{v}.{mode}.ncu1.log"))
            plain_s, ncu_s = (float(x) for x in read(f"{work}/{v}.{mode}.walls").split())
            try:
                second = json.loads(read(f"{work}/{v}.{mode}.raylab2.json"))
            except OSError:
                second = None
            rows, fails = compare_mode(catalog, raylab, ncu1, ncu2, second)
            compared[mode] = rows
            if second is not None:
                moved, count = own_spread(catalog, raylab, second)
                spread_rows.append(f"| {v} | {mode} | {count - len(moved)} of {count} | " + (
                    "; ".join(f"{m['name']} {fmt_dev(d, m['is_percentage'])} ({kernel})"
                              for m, kernel, _, _, d in moved) or "none") + " |")
            for kernel, quantity, low, high, ours, ok, theirs, ncu_ok in calibration_rows(
                    raylab, ncu1):
                calibration.append(f"| {mode} | {kernel} | {quantity} | [{low:.6g}, {high:.6g}] | "
                                   f"{fmt_num(ours)} | {'yes' if ok else 'NO'} | "
                                   f"{fmt_num(theirs)} | {'yes' if ncu_ok else 'NO'} |")
                if not ok:
                    fails.append(f"calibration {kernel} {quantity}: raylab {ours:.6g} not in "
                                 f"[{low:.6g}, {high:.6g}]")
            failures += [f"{v}, cache {mode}: {f}" for f in fails]
            m = raylab.get("metrics", {})
            if m.get("cache_control", "none") != mode:
                failures.append(f"{v}: raylab recorded cache control {m.get('cache_control')!r}, "
                                f"asked for {mode!r}")
            timing = raylab.get("timing")
            timing_cells = ["", "", ""]
            if timing:
                overhead = timing.get("trace_overhead_pct", math.nan)
                timing_cells = [f"{timing.get('median_ms_without_trace', math.nan):.3f}",
                                f"{timing.get('median_ms_with_trace', math.nan):.3f}",
                                f"{overhead:+.2f}%"]
                if not overhead <= OVERHEAD_LIMIT_PCT:
                    failures.append(f"{v}: Activity API overhead {overhead:.2f}% > "
                                    f"{OVERHEAD_LIMIT_PCT:g}%")
            summary.append(
                f"| {v} | {mode} | {len(m.get('kernels', []))} | {m.get('passes', '?')} | "
                f"{passes if passes is not None else '?'} | {m.get('collection_ms', math.nan):.1f} | "
                f"{(ncu_s - plain_s) * 1000:.1f} | {' | '.join(timing_cells)} | {len(fails)} |")
        details += [f"## {v}", "", "Worst launch per metric; deviation is raylab against ncu's first "
                    "run; ncu spread is ncu's second run against its first, raylab spread the "
                    "collector's second run against its first (n/a: one run).", "",
                    "| metric | unit | kernel | " + " | ".join(
                        f"{m}: raylab | {m}: ncu | {m}: deviation | {m}: ncu spread | "
                        f"{m}: raylab spread | {m}: ok" for m in MODES) + " |",
                    "|---|---|---|" + "---|" * (6 * len(MODES))]
        by_name = {mode: {r[0]["name"]: r for r in compared[mode]} for mode in MODES}
        for metric in catalog:
            cells = []
            kernel = ""
            for mode in MODES:
                row = by_name[mode].get(metric["name"])
                if row is None:
                    cells.append("n/a | n/a | n/a | n/a | n/a | NO")
                    continue
                _, kernel, ours, theirs, ok, dev, spread, own = row
                pct = metric["is_percentage"]
                cells.append(f"{fmt_num(ours)} | {fmt_num(theirs)} | {fmt_dev(dev, pct)} | "
                             f"{fmt_dev(spread, pct)} | {fmt_dev(own, pct)} | {ok}")
            details.append(f"| {metric['name']} | {metric['unit']} | {kernel} | "
                           + " | ".join(cells) + " |")
        details.append("")
    out += ["## Summary", "", *summary, ""]
    if calibration:
        out += ["## Calibration: counters against the kernels' arithmetic", "",
                "`raylab profile --calibration` (profiling/calibration.h): 32 sweeps over a buffer "
                "8x the L2's size, and a quarter-L2 buffer read 1024 times, L2-only loads. The "
                "accepted range follows from the code: L2 read sectors = bytes / 32 (1%); DRAM "
                "reads at most what the kernel must fetch (+3%), and from an evicted L2 at least "
                "97% of it; the hit-rate bounds of each kernel. ncu's reading of the same counters is checked against the same "
                "ranges.", "",
                "| cache | kernel | quantity | accepted | raylab | ok | ncu | ncu ok |",
                "|---|---|---|---|---|---|---|---|", *calibration, ""]
    if spread_rows:
        out += ["## The collector's own spread", "",
                "A second `raylab profile` run per mode against the first: how many catalog "
                "metrics stay within the tolerance, and how far the others moved (worst launch).",
                "", "| variant | cache | within tolerance | moved further |", "|---|---|---|---|",
                *spread_rows, ""]
    out += details
    if failures:
        out += ["## Past tolerance", "", *[f"- {f}" for f in failures], ""]
    return "\n".join(out) + "\n", failures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, help="directory with the runs' files")
    ap.add_argument("--report", required=True, help="Markdown file to write")
    ap.add_argument("--header", default="", help="a paragraph naming the GPU, scene and settings")
    ap.add_argument("variants", nargs="+")
    args = ap.parse_args(argv)
    catalog = json.loads(read(f"{args.work}/catalog.json"))["catalog"]
    text, failures = build_report(args.work, catalog, args.variants, args.header)
    with open(args.report, "w") as f:
        f.write(text)
    print(f"validate-metrics: wrote {args.report}; "
          + (f"{len(failures)} past tolerance" if failures else "all within tolerance"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
