#!/usr/bin/env -S /usr/bin/python3
"""raylab compare: is CURRENT a regression against BASELINE?

  compare.py BASELINE CURRENT [--budget FILE] [--alpha 0.05] [--time wall|kernel]
             [--allow-different-experiments] [-o SUMMARY.md]

Records are matched by `id` (it encodes the point and the variant). For each pair:

- Time (median of the timed runs): the change is *significant* when
  - both records have >= 5 repetitions: a two-sided Mann-Whitney U test on the per-repetition
    times rejects "same distribution" at `--alpha` (exact distribution when there are no ties
    and both sides have <= 20 samples, else the normal approximation with tie and continuity
    correction);
  - otherwise: the intervals median +- max(2 x stddev, 1% of median) of the two runs do not
    overlap.
  A *regression* is a significant slowdown larger than the budget (default +5%). A change
  inside the runs' noise is never a regression, however large it looks.
- Metrics (where both records have them), against the budget: gld_efficiency and
  branch_efficiency must not drop more than 2 points, achieved_occupancy not more than 5
  points, flop_count_dp must not rise above 0 (more precisely: above `flop_count_dp_max` and
  above the baseline's count), local memory traffic (local load + store sectors) must not rise
  more than 10%.
- A point that was ok and now fails is a regression; points present in only one file are
  listed.

Budget file (JSON, every key optional): {"time_pct": 5, "gld_efficiency_points": 2,
"branch_efficiency_points": 2, "achieved_occupancy_points": 5, "flop_count_dp_max": 0,
"local_traffic_pct": 10}

Prints a Markdown summary. Exit status: 0 within budget, 1 regression, 2 bad input
(unreadable or invalid file, different experiments, bad budget, nothing in common).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass, field
from functools import lru_cache

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import raylab_results  # noqa: E402
import tables  # noqa: E402
import units  # noqa: E402
from raylab_results import Record, Results  # noqa: E402

DEFAULT_BUDGET = {"time_pct": 5.0, "gld_efficiency_points": 2.0,
                  "branch_efficiency_points": 2.0, "achieved_occupancy_points": 5.0,
                  "flop_count_dp_max": 0.0, "local_traffic_pct": 10.0}
MIN_SAMPLES_FOR_U = 5
POINTS_METRICS = (("gld_efficiency", "gld_efficiency_points"),
                  ("branch_efficiency", "branch_efficiency_points"),
                  ("achieved_occupancy", "achieved_occupancy_points"))
# Local memory traffic: sectors where measured, else bytes.
LOCAL_TRAFFIC = (("local_load_transactions", "local_store_transactions"),
                 ("local_load_bytes", "local_store_bytes"))


class InputError(ValueError):
    pass


# ---------------------------------------------------------------------------------------------
# Statistics

@lru_cache(maxsize=None)
def _u_counts(m: int, n: int) -> tuple[int, ...]:
    """Number of rank arrangements giving each U = 0..m*n (no ties), samples of sizes m, n."""
    if m == 0 or n == 0:
        return (1,)
    a = _u_counts(m - 1, n)  # the largest value is from the second sample: U unchanged
    b = _u_counts(m, n - 1)  # ... or from the first: U grows by n
    out = [0] * (m * n + 1)
    for u, c in enumerate(b):
        out[u] += c
    for u, c in enumerate(a):
        out[u + n] += c
    return tuple(out)


def mann_whitney_u(a: list[float], b: list[float]) -> tuple[float, float, str]:
    """Two-sided Mann-Whitney U test: (U of `a`, p-value, method)."""
    n1, n2 = len(a), len(b)
    pooled = sorted([(v, 0) for v in a] + [(v, 1) for v in b])
    ranks = [0.0] * len(pooled)
    ties = []
    i = 0
    while i < len(pooled):
        j = i
        while j + 1 < len(pooled) and pooled[j + 1][0] == pooled[i][0]:
            j += 1
        for k in range(i, j + 1):
            ranks[k] = (i + j) / 2 + 1
        if j > i:
            ties.append(j - i + 1)
        i = j + 1
    r1 = sum(r for r, (_, g) in zip(ranks, pooled) if g == 0)
    u1 = r1 - n1 * (n1 + 1) / 2
    if not ties and n1 <= 20 and n2 <= 20:
        counts = _u_counts(n1, n2)
        total = sum(counts)
        u = int(round(u1))
        lower = sum(counts[: u + 1]) / total
        upper = sum(counts[u:]) / total
        return u1, min(1.0, 2 * min(lower, upper)), "exact"
    n = n1 + n2
    mu = n1 * n2 / 2
    tie_term = sum(t ** 3 - t for t in ties) / (n * (n - 1))
    sigma = math.sqrt(n1 * n2 / 12 * ((n + 1) - tie_term))
    if sigma == 0:
        return u1, 1.0, "normal approximation"
    z = (abs(u1 - mu) - 0.5) / sigma
    p = math.erfc(max(z, 0.0) / math.sqrt(2))
    return u1, min(1.0, p), "normal approximation"


def noise_interval(t: raylab_results.TimeStats) -> tuple[float, float]:
    half = max(2 * t.stddev, 0.01 * t.median)
    return t.median - half, t.median + half


# ---------------------------------------------------------------------------------------------
# Comparison

@dataclass
class TimeResult:
    point: str
    variant: str
    base: float | None
    cur: float | None
    change_pct: float | None
    test: str
    detail: str
    significant: bool
    verdict: str
    regression: bool


@dataclass
class MetricResult:
    point: str
    variant: str
    metric: str
    base: str
    cur: str
    change: str
    budget: str
    verdict: str
    regression: bool


@dataclass
class Comparison:
    times: list[TimeResult] = field(default_factory=list)
    metrics: list[MetricResult] = field(default_factory=list)
    only_baseline: list[Record] = field(default_factory=list)
    only_current: list[Record] = field(default_factory=list)
    unmeasured: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> int:
        return sum(t.regression for t in self.times) + sum(m.regression for m in self.metrics)


def load_budget(path: str | None) -> dict[str, float]:
    budget = dict(DEFAULT_BUDGET)
    if not path:
        return budget
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as e:
        raise InputError(f"--budget {path}: cannot read ({e.strerror})") from None
    except json.JSONDecodeError as e:
        raise InputError(f"--budget {path}: not valid JSON ({e.msg}, line {e.lineno})") from None
    if not isinstance(doc, dict):
        raise InputError(f"--budget {path}: must be a JSON object")
    for k, v in doc.items():
        if k not in DEFAULT_BUDGET:
            raise InputError(f"--budget {path}: unknown key {k!r} (known: "
                             f"{', '.join(DEFAULT_BUDGET)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0:
            raise InputError(f"--budget {path}: {k} must be a number >= 0")
        budget[k] = float(v)
    return budget


def compare_time(point: str, b: Record, c: Record, budget: dict[str, float], alpha: float,
                 which: str) -> TimeResult:
    if which == "kernel" and (b.kernel is None) != (c.kernel is None):
        which = "wall"  # only one side has kernel timing: compare what both have
    tb, tc = b.time(which), c.time(which)
    change = (tc.median / tb.median - 1) * 100 if tb.median > 0 else math.inf
    if len(tb.samples) >= MIN_SAMPLES_FOR_U and len(tc.samples) >= MIN_SAMPLES_FOR_U:
        _, p, method = mann_whitney_u(tb.samples, tc.samples)
        significant = p < alpha
        test = "Mann-Whitney U"
        detail = f"p = {p:.3g} ({method}, n = {len(tb.samples)}, {len(tc.samples)})"
    else:
        lb, hb = noise_interval(tb)
        lc, hc = noise_interval(tc)
        significant = hc < lb or lc > hb
        test = "noise intervals"
        detail = (f"[{units.sig(lb)}, {units.sig(hb)}] vs [{units.sig(lc)}, {units.sig(hc)}] "
                  f"ms, {'disjoint' if significant else 'overlap'}")
    limit = budget["time_pct"]
    if not significant:
        verdict, regression = "same (within noise)", False
    elif change > limit:
        verdict, regression = f"REGRESSION (slower by more than {units.sig(limit)}%)", True
    elif change > 0:
        verdict, regression = "slower, within budget", False
    elif change < -limit:
        verdict, regression = "faster", False
    else:
        verdict, regression = "faster, within budget", False
    return TimeResult(point, b.variant, tb.median, tc.median, change, test, detail, significant,
                      verdict, regression)


def compare_metrics(point: str, b: Record, c: Record,
                    budget: dict[str, float]) -> list[MetricResult]:
    mb, mc = b.metrics(), c.metrics()
    out = []
    for name, key in POINTS_METRICS:
        if name in mb and name in mc:
            vb, vc = mb[name]["value"], mc[name]["value"]
            delta = vc - vb
            regression = delta < -budget[key]
            out.append(MetricResult(point, b.variant, name, units.metric(vb, mb[name]["unit"]),
                                    units.metric(vc, mc[name]["unit"]),
                                    f"{delta:+.2f} points", f"-{units.sig(budget[key])} points",
                                    "REGRESSION" if regression else "ok", regression))
    if "flop_count_dp" in mb and "flop_count_dp" in mc:
        vb, vc = mb["flop_count_dp"]["value"], mc["flop_count_dp"]["value"]
        limit = budget["flop_count_dp_max"]
        regression = vc > limit and vc > vb
        out.append(MetricResult(point, b.variant, "flop_count_dp", units.count(vb),
                                units.count(vc), f"{vc - vb:+,.0f}",
                                f"<= {units.count(limit)} or not rising",
                                "REGRESSION" if regression else "ok", regression))
    names = []
    for pair in LOCAL_TRAFFIC:
        names = [n for n in pair if n in mb and n in mc]
        if names:
            break
    if names:
        vb = sum(mb[n]["value"] for n in names)
        vc = sum(mc[n]["value"] for n in names)
        pct = (vc / vb - 1) * 100 if vb > 0 else (math.inf if vc > 0 else 0.0)
        regression = pct > budget["local_traffic_pct"]
        unit = mb[names[0]]["unit"] or "count"
        out.append(MetricResult(point, b.variant, "local memory traffic (" + " + ".join(names)
                                + ")", units.metric(vb, unit), units.metric(vc, unit),
                                "new" if math.isinf(pct) else units.relative(pct / 100),
                                f"+{units.sig(budget['local_traffic_pct'])}%",
                                "REGRESSION" if regression else "ok", regression))
    return out


def compare(base: Results, cur: Results, budget: dict[str, float], alpha: float = 0.05,
            which: str = "wall") -> Comparison:
    result = Comparison()
    cur_by_id = {r.id: r for r in cur.records}
    base_ids = {r.id for r in base.records}
    keys = tables.varying_keys(base.records + cur.records)
    for b in base.records:
        c = cur_by_id.get(b.id)
        if c is None:
            result.only_baseline.append(b)
            continue
        point = tables.describe_point({k: b.params[k] for k in keys if k in b.params}) or \
            "(the one point)"
        if b.ok and not c.ok:
            result.times.append(TimeResult(point, b.variant, b.wall.median, None, None, "-",
                                           f"now fails: {c.error}", True,
                                           "REGRESSION (now fails)", True))
            continue
        if not b.ok:
            verdict = "still failing" if not c.ok else "fixed (baseline failed)"
            result.times.append(TimeResult(point, b.variant, None,
                                           c.wall.median if c.ok else None, None, "-",
                                           f"baseline failed: {b.error}", False, verdict, False))
            continue
        result.times.append(compare_time(point, b, c, budget, alpha, which))
        metrics = compare_metrics(point, b, c, budget)
        result.metrics += metrics
        if not metrics and bool(b.metrics()) != bool(c.metrics()):
            result.unmeasured.append(f"{b.variant} at {point}: metrics in only one file")
    result.only_current = [r for r in cur.records if r.id not in base_ids]
    return result


# ---------------------------------------------------------------------------------------------
# Output

def _run_line(label: str, res: Results) -> str:
    build = res.environment.get("build") or {}
    gpus = ", ".join(res.gpu_names()) or "no GPU"
    return (f"- {label}: `{res.path}` (experiment {res.experiment_name}, commit "
            f"{build.get('git_commit', '?')}, {gpus}, {len(res.records)} records)")


def markdown(base: Results, cur: Results, comp: Comparison, budget: dict[str, float],
             alpha: float) -> str:
    out = ["# raylab compare", "", _run_line("Baseline", base), _run_line("Current", cur), ""]
    out.append(f"Noise test: two-sided Mann-Whitney U on the per-repetition times at "
               f"alpha = {alpha:g} when both runs have >= {MIN_SAMPLES_FOR_U} repetitions, else "
               f"non-overlap of median \u00b1 max(2 stddev, 1%). A regression is a significant "
               f"change beyond the budget.")
    out.append("Budget: " + ", ".join(f"{k} {units.sig(v)}" for k, v in budget.items()) + ".")
    out.append("")
    n = comp.regressions
    out.append(f"**Result: {'FAIL' if n else 'PASS'}**: {n} regression{'s' * (n != 1)}, "
               f"{len(comp.times)} matched records, {len(comp.only_baseline)} only in baseline, "
               f"{len(comp.only_current)} only in current.")
    out.append("")
    if comp.times:
        out += ["## Time", "",
                "| Point | Variant | Baseline | Current | Change | Test | Detail | Verdict |",
                "|:---|:---|---:|---:|---:|:---|:---|:---|"]
        for t in comp.times:
            change = units.MISSING if t.change_pct is None else \
                units.relative(t.change_pct / 100)
            out.append(f"| {t.point} | {t.variant} | {units.time(t.base)} | "
                       f"{units.time(t.cur)} | {change} | {t.test} | "
                       f"{t.detail.replace('|', '/')} | {t.verdict} |")
        out.append("")
    if comp.metrics:
        out += ["## Metrics", "",
                "| Point | Variant | Metric | Baseline | Current | Change | Budget | Verdict |",
                "|:---|:---|:---|---:|---:|---:|:---|:---|"]
        for m in comp.metrics:
            out.append(f"| {m.point} | {m.variant} | {m.metric} | {m.base} | {m.cur} | "
                       f"{m.change} | {m.budget} | {m.verdict} |")
        out.append("")
    for title, recs in (("Only in baseline", comp.only_baseline),
                        ("Only in current", comp.only_current)):
        if recs:
            out += [f"## {title}", ""] + [f"- `{r.id}` ({r.status})" for r in recs] + [""]
    if comp.unmeasured:
        out += ["## Not compared", ""] + [f"- {u}" for u in comp.unmeasured] + [""]
    return "\n".join(out)


def run(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="raylab compare",
                                description="Compare two results files against a budget.")
    p.add_argument("baseline")
    p.add_argument("current")
    p.add_argument("--budget", help="JSON budget file (defaults: " +
                                    json.dumps(DEFAULT_BUDGET) + ")")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level (0.05)")
    p.add_argument("--time", choices=("wall", "kernel"), default="wall")
    p.add_argument("--allow-different-experiments", action="store_true")
    p.add_argument("-o", "--output", help="also write the Markdown summary here")
    args = p.parse_args(argv)
    try:
        if not 0 < args.alpha < 1:
            raise InputError("--alpha must be between 0 and 1")
        budget = load_budget(args.budget)
        base = raylab_results.load(args.baseline)
        cur = raylab_results.load(args.current)
        if base.experiment_name != cur.experiment_name and not args.allow_different_experiments:
            raise InputError(f"different experiments: baseline {base.experiment_name!r}, "
                             f"current {cur.experiment_name!r} (--allow-different-experiments "
                             "to compare anyway)")
        comp = compare(base, cur, budget, args.alpha, args.time)
        if not comp.times and (base.records or cur.records):
            raise InputError("no record ids in common: these runs measured different points")
    except (InputError, raylab_results.ResultsError) as e:
        print(f"raylab compare: error: {e}", file=sys.stderr)
        return 2
    text = markdown(base, cur, comp, budget, args.alpha)
    print(text)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
    return 1 if comp.regressions else 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
