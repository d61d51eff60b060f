"""Charts of a results file, drawn with matplotlib (Agg), written as PNG and SVG.

- time against sphere count: log-log, one line per variant, the fitted slope in the legend
  (time ~ spheres^slope; 1 is linear, what a renderer without acceleration structure shows);
- time against max depth and against samples per pixel;
- speed against error: time on x, RMSE (or relative MSE) against the converged image on y, one
  line per variant, the Pareto front (no other point is both faster and more accurate) marked;
- metric bars: one panel per metric, one bar per variant (points with GPU metrics; CPU counters
  alone are left to Table 1).

Every chart is also described in the manifest `draw_charts` returns (and report.py writes as
charts/charts.json): its title, axes, and the series with their data, so tests and other tools
can check what was drawn without reading pixels.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

import tables  # noqa: E402
import units  # noqa: E402
from raylab_results import Record, Results  # noqa: E402

# svg.fonttype none: text stays text in the SVG, so it can be edited and searched.
plt.rcParams.update({"svg.hashsalt": "raylab", "svg.fonttype": "none", "figure.dpi": 110, "axes.grid": True,
                     "grid.alpha": 0.3, "font.size": 9})
MARKERS = "osD^vP*Xh<>"
ERROR_LABEL = {"rmse": "RMSE vs converged image (linear radiance)",
               "relative_mse": "Relative MSE vs converged image (unitless)",
               "flip_mean": "Mean FLIP vs converged image (HDR-FLIP, 0 to 1)"}
ERROR_METRICS = {"rmse": "rmse", "relative_mse": "relative_mse", "flip": "flip_mean",
                 "flip_mean": "flip_mean"}


def pick_error_metric(records: list[Record], requested: str = "auto") -> str:
    """The speed-against-error chart's error: `requested`, or with "auto" mean FLIP where
    computed for every record that has an error, else RMSE."""
    if requested != "auto":
        return ERROR_METRICS.get(requested, requested)
    errs = [r.image_error() for r in records if r.ok and r.image_error()]
    if errs and all(e.get("flip_mean") is not None for e in errs):
        return "flip_mean"
    return "rmse"


def fit_slope(x: list[float], y: list[float]) -> float | None:
    """Least-squares slope of log10(y) against log10(x); None with fewer than two x values."""
    if len(set(x)) < 2 or any(v <= 0 for v in list(x) + list(y)):
        return None
    slope, _ = np.polyfit(np.log10(x), np.log10(y), 1)
    return float(slope)


def pareto_front(points: list[tuple[float, float, Any]]) -> list[tuple[float, float, Any]]:
    """Points (time, error, tag) that no other point beats on both: sorted by time."""
    front = []
    best_err = math.inf
    for t, e, tag in sorted(points, key=lambda p: (p[0], p[1])):
        if e < best_err:
            front.append((t, e, tag))
            best_err = e
    return front


def _scene_gpu(results: Results, records: list[Record]) -> str:
    scenes = sorted({str(r.params.get("scene")) for r in records if "scene" in r.params})
    gpus = sorted({r.gpu for r in records if r.gpu}) or results.gpu_names()
    parts = []
    if scenes:
        parts.append("scene " + ", ".join(scenes))
    if gpus:
        parts.append("GPU " + ", ".join(gpus))
    else:
        cpu = (results.environment.get("host") or {}).get("cpu_model")
        parts.append("no GPU" + (f", CPU {cpu}" if cpu else ""))
    return "; ".join(parts)


def _plain_log_ticks(ax, which: str) -> None:
    """Tick labels on a log axis as plain numbers (0.5, 8, 20, 1,000), not 8x10^0."""
    fmt = matplotlib.ticker.FuncFormatter(lambda v, _: f"{units.round_sig(v):,g}" if v > 0
                                          else "")
    axis = ax.xaxis if which == "x" else ax.yaxis
    axis.set_major_formatter(fmt)
    lo, hi = (ax.get_xlim() if which == "x" else ax.get_ylim())
    if lo > 0 and hi / lo < 20:  # less than about a decade: label the minor ticks too
        axis.set_minor_formatter(fmt)
    else:
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def _time_label(opts: tables.Options) -> str:
    what = "kernel time" if opts.time == "kernel" else "wall time"
    return f"{opts.stat.capitalize()} {what} per frame (ms)"


def _save(fig, outdir: str, name: str) -> list[str]:
    files = []
    for ext in ("png", "svg"):
        path = os.path.join(outdir, f"{name}.{ext}")
        fig.savefig(path, bbox_inches="tight", metadata={"Date": None} if ext == "svg" else None)
        files.append(path)
    plt.close(fig)
    return files


def _style(results: Results, variant: str) -> dict[str, str]:
    """One colour and marker per variant, the same in every chart of a report."""
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    variants = results.variants()
    i = variants.index(variant) if variant in variants else len(variants)
    return {"color": colors[i % len(colors)], "marker": MARKERS[i % len(MARKERS)]}


def _by_variant(results: Results, records: list[Record]) -> dict[str, list[Record]]:
    out: dict[str, list[Record]] = {}
    for v in results.variants():
        rs = [r for r in records if r.variant == v and r.ok]
        if rs:
            out[v] = rs
    return out


def sweep_chart(results: Results, group: list[Record], axis: str, opts: tables.Options,
                outdir: str, name: str) -> dict[str, Any]:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    series = []
    all_y = []
    for variant, recs in _by_variant(results, group).items():
        recs = sorted(recs, key=lambda r: r.params[axis])
        x = [float(r.params[axis]) for r in recs]
        ts = [r.time(opts.time) for r in recs]
        y = [t.get(opts.stat) for t in ts]
        lo = [yy - t.min for yy, t in zip(y, ts)]
        hi = [t.max - yy for yy, t in zip(y, ts)]
        all_y += y
        slope = fit_slope(x, y) if axis == "spheres" else None
        label = variant if slope is None else f"{variant} (slope {slope:.2f})"
        ax.errorbar(x, y, yerr=[lo, hi], capsize=3, label=label, linewidth=1.3,
                    markersize=5, **_style(results, variant))
        series.append({"label": label, "variant": variant, "x": x, "y": y, "slope": slope})
    log_y = axis == "spheres" or (all_y and max(all_y) / max(min(all_y), 1e-12) > 30)
    if axis == "spheres":
        ax.set_xscale("log")
        _plain_log_ticks(ax, "x")
    if log_y:
        ax.set_yscale("log")
        _plain_log_ticks(ax, "y")
    xlabel = {"spheres": "Sphere count", "depth": "Max depth (bounces)",
              "spp": "Samples per pixel"}.get(axis, axis)
    ax.set_xlabel(xlabel + (" (log scale)" if axis == "spheres" else ""))
    ylabel = _time_label(opts) + (" (log scale)" if log_y else "")
    ax.set_ylabel(ylabel)
    if axis != "spheres":
        xs = sorted({float(r.params[axis]) for r in group})
        ax.set_xticks(xs)
    title = f"Time against {xlabel.split(' (')[0].lower()}\n{_scene_gpu(results, group)}"
    ax.set_title(title)
    ax.legend(title="variant (error bars: min \u2013 max)", fontsize=8, title_fontsize=8)
    fixed = tables.describe_point(group[0].params, ("variant", axis))
    fig.text(0.01, -0.02, fixed, fontsize=7, ha="left", va="top")
    files = _save(fig, outdir, name)
    return {"name": name, "kind": f"time-vs-{axis}", "title": title.replace("\n", " \u2014 "),
            "xlabel": ax.get_xlabel(), "ylabel": ylabel,
            "xscale": "log" if axis == "spheres" else "linear",
            "yscale": "log" if log_y else "linear", "series": series, "files": files,
            "point": fixed, "records": [r.id for r in group],
            "params": {k: v for k, v in group[0].params.items() if k not in ("variant", axis)}}


def error_groups(records: list[Record], metric: str) -> list[list[Record]]:
    with_err = [r for r in records if r.ok and (r.image_error() or {}).get(metric) is not None]
    return [g for g in tables.group_points(with_err, ("variant", "spp")) if len(g) >= 2]


def speed_error_chart(results: Results, group: list[Record], opts: tables.Options, metric: str,
                      outdir: str, name: str) -> dict[str, Any]:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    series, points = [], []
    for variant, recs in _by_variant(results, group).items():
        recs = sorted(recs, key=lambda r: r.time(opts.time).get(opts.stat))
        x = [r.time(opts.time).get(opts.stat) for r in recs]
        y = [r.image_error()[metric] for r in recs]
        spp = [r.params.get("spp") for r in recs]
        ax.plot(x, y, label=variant, linewidth=1.3, markersize=5, **_style(results, variant))
        for xx, yy, s in zip(x, y, spp):
            ax.annotate(f"{s}", (xx, yy), textcoords="offset points", xytext=(4, 3), fontsize=6)
        series.append({"label": variant, "variant": variant, "x": x, "y": y, "spp": spp})
        points += [(xx, yy, (variant, s)) for xx, yy, s in zip(x, y, spp)]
    front = pareto_front(points)
    fx = [p[0] for p in front]
    fy = [p[1] for p in front]
    ax.step(fx, fy, where="post", color="black", linestyle="--", linewidth=1, zorder=1)
    ax.scatter(fx, fy, s=120, facecolors="none", edgecolors="black", linewidths=1.4,
               label="Pareto front", zorder=3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log_ticks(ax, "x")
    _plain_log_ticks(ax, "y")
    xlabel = _time_label(opts) + " (log scale)"
    ylabel = ERROR_LABEL.get(metric, metric) + " (log scale)"
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    title = f"Speed against error (labels: samples per pixel)\n{_scene_gpu(results, group)}"
    ax.set_title(title)
    ax.legend(fontsize=8)
    fixed = tables.describe_point(group[0].params, ("variant", "spp"))
    fig.text(0.01, -0.02, fixed, fontsize=7, ha="left", va="top")
    files = _save(fig, outdir, name)
    return {"name": name, "kind": "speed-vs-error", "title": title.replace("\n", " \u2014 "),
            "xlabel": xlabel, "ylabel": ylabel, "xscale": "log", "yscale": "log",
            "error_metric": metric, "series": series,
            "pareto": [{"variant": t[0], "spp": t[1], "time_ms": x, "error": y}
                       for x, y, t in front],
            "files": files, "point": fixed, "records": [r.id for r in group],
            "params": {k: v for k, v in group[0].params.items() if k not in ("variant", "spp")}}


def metric_chart(results: Results, group: list[Record], outdir: str,
                 name: str) -> dict[str, Any] | None:
    recs = [r for r in group if r.ok and r.metrics()]
    # The paper's metrics are GPU counters; a point with CPU counters only has them in its
    # Table 1, and a chart of them would say the same again.
    if not any(isinstance((r.raw.get("metrics") or {}).get("values"), dict) and
               (r.raw.get("metrics") or {}).get("values") for r in recs):
        return None
    names: dict[str, str] = {}
    for r in recs:
        for n, e in r.metrics().items():
            names.setdefault(n, e["unit"])
    order = sorted(names, key=lambda n: (tables.METRIC_ORDER.index(n)
                                         if n in tables.METRIC_ORDER else 999, n))
    ncols = min(3, len(order))
    nrows = math.ceil(len(order) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 2.9 * nrows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    all_variants = results.variants()
    series = []
    for k, metric in enumerate(order):
        ax = axes[k // ncols][k % ncols]
        vs = [r.variant for r in recs if metric in r.metrics()]
        vals = [r.metrics()[metric]["value"] for r in recs if metric in r.metrics()]
        unit = names[metric]
        bars = ax.bar(range(len(vs)), vals,
                      color=[colors[all_variants.index(v) % len(colors)] for v in vs])
        ax.bar_label(bars, labels=[units.metric(v, unit) for v in vals], fontsize=6,
                     padding=1)
        ax.set_xticks(range(len(vs)), vs, rotation=30, ha="right", fontsize=7)
        ax.set_title(metric, fontsize=8)
        ax.set_ylabel(unit or "count", fontsize=7)
        ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(
            lambda v, _, u=unit: units.metric(v, u) if v >= 0 else ""))
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="x", visible=False)
        ax.margins(y=0.18)
        series.append({"label": metric, "unit": unit, "x": vs, "y": vals})
    for k in range(len(order), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    title = f"Metrics per variant \u2014 {_scene_gpu(results, group)}"
    fig.suptitle(title + "\n" + tables.describe_point(group[0].params), fontsize=9)
    fig.tight_layout()
    files = _save(fig, outdir, name)
    return {"name": name, "kind": "metrics", "title": title, "xlabel": "variant",
            "ylabel": "metric value (unit per panel)", "series": series, "files": files,
            "point": tables.describe_point(group[0].params), "records": [r.id for r in group],
            "params": {k: v for k, v in group[0].params.items() if k != "variant"},
            "gpu_metrics": True}


def draw_charts(results: Results, outdir: str, opts: tables.Options | None = None,
                error_metric: str = "auto") -> list[dict[str, Any]]:
    opts = opts or tables.Options()
    error_metric = pick_error_metric(results.records, error_metric)
    os.makedirs(outdir, exist_ok=True)
    keys = tables.varying_keys(results.records)
    charts = []
    ok = [r for r in results.records if r.ok]
    for axis in tables.SWEEP_AXES:
        for g in tables.sweep_groups(ok, axis):
            s = tables.slug(g[0].params, [k for k in keys if k != axis])
            charts.append(sweep_chart(results, g, axis, opts, outdir,
                                      f"time-vs-{axis}" + (f"-{s}" if s else "")))
    for g in error_groups(ok, error_metric):
        s = tables.slug(g[0].params, [k for k in keys if k != "spp"])
        charts.append(speed_error_chart(results, g, opts, error_metric, outdir,
                                        "speed-vs-error" + (f"-{s}" if s else "")))
    for g in tables.group_points(ok):
        s = tables.slug(g[0].params, keys)
        c = metric_chart(results, g, outdir, "metrics" + (f"-{s}" if s else ""))
        if c:
            charts.append(c)
    with open(os.path.join(outdir, "charts.json"), "w", encoding="utf-8") as f:
        json.dump(charts, f, indent=1)
    return charts
