"""One self-contained HTML file that leads with the findings.

Order, top to bottom:

1. One line naming the run (experiment, records, machine, build), with links to the rest.
2. The summary: per sweep (or group of unswept points), a sentence saying which variant is
   fastest, by how much against the baseline variant and at what error; the headline table
   (the swept values down the rows, the variants across: median time and noise, speed-up,
   error; the fastest marked); and beside it the key charts (time against the swept axis, speed
   against error with its Pareto front, the paper's metrics where collected), each linking to
   its SVG.
3. Anomalies: failed points with their reason, noisy points, throttled clocks, errors that
   could not be measured, regressions against a baseline results file, FLIP missing.
4. The gallery, per scene: each point's reference, each variant's render, its per-pixel FLIP
   map and its absolute error map, as compressed thumbnails that open the full image.
5. Details, folded (<details>): the run header, the sweep tables, Table 1 and Table 2 of every
   point, the remaining charts, source profiles. A note that several tables carry is said once.

Everything the page shows is inlined (charts as palette PNGs, thumbnails as JPEG data URIs, CSS
in a <style> element, no script, no network); the full-size images, chart SVGs and source pages
are files beside it that the page links to.
"""

from __future__ import annotations

import html
import math
import os
import re
from typing import Any

import numpy as np

import flip_errors
import images
import source_report
import tables
import units
from images import ImageError, read_pfm, srgb_encode  # noqa: F401  (the old names, for callers)
from raylab_results import Record, Results

REFERENCE_VARIANT = "reference"
THUMB_WIDTH = 240  # thumbnails are at most this wide; the full image is a file beside the page
THUMB_QUALITY = 80


def png_data_uri(png: bytes) -> str:
    return images.data_uri(png, "png")


CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: .8em auto 2em;
       max-width: 1500px; color: #222; line-height: 1.35; padding: 0 1em; }
h1 { font-size: 1.35em; margin: 0 0 .15em; }
h2 { font-size: 1.15em; border-bottom: 1px solid #ccc; padding-bottom: .15em; margin: 1em 0 .4em; }
h3 { font-size: 1em; margin: .8em 0 .3em; }
p.runline { margin: 0 0 .4em; font-size: .85em; color: #444; }
p.runline a { margin-left: .6em; }
p.verdict { margin: .2em 0 .5em; max-width: 75em; }
.summary-row { display: flex; gap: 1em; flex-wrap: wrap; align-items: flex-start; }
.summary-row > .summary-table { flex: 0 1 auto; overflow-x: auto; }
.summary-row > .key-charts { flex: 1 1 360px; display: flex; flex-wrap: wrap; gap: .5em;
                             min-width: 320px; }
.key-charts figure { margin: 0; flex: 1 1 360px; max-width: 480px; }
.key-charts img.chart { width: 100%; }
table.results, table.summary, table.header { border-collapse: collapse; font-size: .85em; }
table.results, table.summary { margin: .3em 0 .8em; }
table.results th, table.results td, table.summary th, table.summary td {
  border-bottom: 1px solid #ddd; padding: .2em .45em; white-space: nowrap; }
table.summary td, table.summary th { padding: .2em .35em; }
table.results thead th, table.summary thead tr:last-child th { border-bottom: 2px solid #444; }
table.summary th.group, table.results th.group { text-align: center; border-bottom: 1px solid #888;
  font-weight: 600; }
table.summary .first, table.results .first { border-left: 1px solid #ccc; }
table.summary td.best { background: #e3f4e1; font-weight: 600; }
table.results caption, table.summary caption { caption-side: bottom; text-align: left;
  padding-top: .3em; font-size: .85em; color: #555; max-width: 70em; white-space: normal; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; }
td.text, th.text { text-align: left; }
table.header th { text-align: left; padding: .15em 1em .15em 0; color: #555; font-weight: normal;
                  vertical-align: top; }
table.header td { padding: .15em 0; }
figure { margin: .5em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: .8em; color: #444; }
ul.anomalies { margin: .2em 0; padding-left: 1.3em; } ul.anomalies li { margin: .15em 0; }
ul.anomalies .kind { font-weight: 600; }
ul.notes { font-size: .85em; color: #444; } .warn { color: #a40; }
details { margin: .3em 0; } details > summary { cursor: pointer; font-weight: 600; }
details.point > summary, details.scene > summary { font-weight: normal; }
details > .inner { margin: .3em 0 .6em 1.2em; }
table.gallery { border-collapse: collapse; margin: .3em 0 1em; }
table.gallery th { font-size: .8em; font-weight: 600; text-align: left; padding: .1em .3em; }
table.gallery th.row { writing-mode: vertical-rl; transform: rotate(180deg); font-weight: normal;
                       color: #555; }
table.gallery td { padding: .15em .3em; vertical-align: top; font-size: .75em; color: #444; }
table.gallery img { display: block; width: 200px; image-rendering: pixelated; border: 0; }
.legend { display: inline-block; width: 160px; height: .8em; vertical-align: middle;
          border: 1px solid #999; margin: 0 .3em; }
img.source-chart { max-width: 100%; } ul.source-links { font-size: .9em; }
p.notes { font-size: .9em; color: #444; }
"""


def _e(text: Any) -> str:
    return html.escape(str(text))


def _href(path: str, report_dir: str) -> str:
    return _e(os.path.relpath(path, report_dir).replace(os.sep, "/"))


# ---------------------------------------------------------------------------------------------
# The run

def _header_rows(results: Results) -> list[tuple[str, str]]:
    env = results.environment
    build = env.get("build") or {}
    host = env.get("host") or {}
    gpus = env.get("gpus") or {}
    clocks = env.get("clocks") or {}
    rows = [("Experiment", results.experiment_name),
            ("Results file", os.path.basename(results.path)),
            ("Date", str(env.get("date", "unknown"))),
            ("Machine", f"{host.get('hostname', 'unknown')}: {host.get('cpu_model', '?')}, "
                        f"{host.get('logical_cores', '?')} logical cores"
                        + (f", {host['memory_bytes'] / 2**30:.0f} GiB memory"
                           if isinstance(host.get("memory_bytes"), (int, float)) and
                           host.get("memory_bytes") else ""))]
    devs = gpus.get("devices") or []
    if devs:
        gpu_text = "; ".join(
            f"[{d.get('index')}] {d.get('name')} (compute capability "
            f"{d.get('compute_capability', '?')}, {d.get('sm_count', '?')} SMs)" for d in devs)
        gpu_text += f"; driver {gpus.get('driver_version', '?')}, runtime " \
                    f"{gpus.get('runtime_version', '?')}"
    else:
        gpu_text = f"none ({gpus.get('reason_none', 'not recorded')})"
    rows.append(("GPU", gpu_text))
    if clocks:
        start, end = clocks.get("start") or {}, clocks.get("end") or {}
        rows.append(("Clocks", f"SM {start.get('sm_mhz', '?')} \u2192 {end.get('sm_mhz', '?')} "
                               f"MHz, memory {start.get('memory_mhz', '?')} \u2192 "
                               f"{end.get('memory_mhz', '?')} MHz"
                               + (", THROTTLED" if clocks.get("throttled") else "")))
    rows.append(("Timing", _timing_method(results)))
    rows.append(("Build", f"raylab {build.get('version', '?')}, commit "
                          f"{build.get('git_commit', '?')}, {build.get('build_type', '?')}, "
                          f"{build.get('compiler', '?')} {build.get('cxx_flags', '')}".strip()))
    feats = build.get("features") or {}
    if feats:
        def show(v):
            return ("yes" if v else "no") if isinstance(v, bool) else str(v)
        rows.append(("Features", ", ".join(f"{k} {show(v)}" for k, v in feats.items()
                                           if v not in ("", None))))
    if results.flip_info:
        f = results.flip_info
        rows.append(("FLIP", f"{f.get('package', 'flip-evaluator')} {f.get('version', '?')}, "
                             f"{f.get('mode', '?')}-FLIP, {units.sig(f['ppd'])} pixels per "
                             f"degree, {f.get('tonemapper', '?')} tone mapper"
                     if isinstance(f.get("ppd"), (int, float)) else
                     f"{f.get('package', 'flip-evaluator')} {f.get('version', '?')}"))
    return rows


def _timing_method(results: Results) -> str:
    """How the frames were timed: the spec's stopping rule, and whether the variants of a
    setting took turns (repetitions.interleave) or ran one point after another."""
    spec = (results.header.get("experiment") or {}).get("spec") or {}
    reps = spec.get("repetitions") if isinstance(spec, dict) else None
    if isinstance(reps, (int, float)):
        rule = f"1 warm-up, then {int(reps)} runs a point"
    elif isinstance(reps, dict):
        rule = (f"{reps.get('warmup_runs', 1)} warm-up, then {reps.get('min_runs', 5)} to "
                f"{reps.get('max_runs', 1000)} runs a point until the noise is at most "
                f"{100 * float(reps.get('target_rel_noise', 0.05)):g}% (at least "
                f"{float(reps.get('min_time_s', 0.5)):g} s measured, at most "
                f"{float(reps.get('max_time_s', 60)):g} s)")
    else:
        rule = "the default stopping rule"
    interleaved = isinstance(reps, dict) and reps.get("interleave") is True
    return rule + ("; the variants of each setting took their frames in turns"
                   if interleaved else "; one point after another")


def _run_line(results: Results, n_anomalies: int, has_gallery: bool) -> str:
    env = results.environment
    build = env.get("build") or {}
    host = env.get("host") or {}
    ok = sum(r.ok for r in results.records)
    failed = len(results.records) - ok
    gpus = results.gpu_names()
    parts = [f"{len(results.records)} records ({ok} ok" + (f", {failed} failed" if failed else "")
             + ")",
             f"{host.get('cpu_model', 'CPU ?')}, {host.get('logical_cores', '?')} cores",
             ", ".join(gpus) if gpus else "no GPU",
             f"raylab {build.get('version', '?')} {build.get('git_commit', '?')} "
             f"{build.get('build_type', '')}".strip(),
             str(env.get("date", ""))]
    links = ['<a href="#anomalies">' + (f"{n_anomalies} anomal{'y' if n_anomalies == 1 else 'ies'}"
                                         if n_anomalies else "no anomalies") + "</a>"]
    if has_gallery:
        links.append('<a href="#gallery">images</a>')
    links += ['<a href="#details">details</a>', '<a href="#run">run</a>']
    sep = " \u00b7 "
    return (f'<p class="runline">{_e(sep.join(p for p in parts if p))}'
            + "".join(links) + "</p>")


# ---------------------------------------------------------------------------------------------
# Charts

def _chart_uri(c: dict[str, Any], cache: dict[str, str]) -> str:
    png = next(f for f in c["files"] if f.endswith(".png"))
    if png not in cache:
        with open(png, "rb") as f:
            cache[png] = png_data_uri(images.compress_chart_png(f.read()))
    return cache[png]


def _chart_figure(c: dict[str, Any], report_dir: str, cache: dict[str, str]) -> str:
    svg = next((f for f in c["files"] if f.endswith(".svg")), None)
    img = (f'<img class="chart" alt="{_e(c["title"])}" src="{_chart_uri(c, cache)}">')
    if svg:
        img = f'<a href="{_href(svg, report_dir)}">{img}</a>'
    return (f'<figure class="chart" id="chart-{_e(c["name"])}">{img}<figcaption>'
            f'{_e(c["title"])}</figcaption></figure>')


def _param_sort(v: Any):
    return (0, v) if isinstance(v, (int, float)) else (1, str(v))


def key_charts(table: tables.Table, charts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The charts beside a summary table: time against its first swept axis and speed against
    error, each for the slice of the sweep with the most work (the largest values of the other
    axes), and the paper's metrics where collected."""
    ids = {r.id for r in table.records}
    mine = [c for c in charts if c.get("records") and set(c["records"]) <= ids]
    axes = [a for a in tables.SWEEP_AXES
            if len({repr(r.params.get(a)) for r in table.records}) >= 2]

    def heaviest(cands: list[dict[str, Any]]) -> dict[str, Any] | None:
        if not cands:
            return None
        return max(cands, key=lambda c: tuple(_param_sort((c.get("params") or {}).get(a, 0))
                                              for a in tables.SWEEP_AXES))
    out = []
    for axis in axes[:1]:
        c = heaviest([c for c in mine if c["kind"] == f"time-vs-{axis}"])
        if c:
            out.append(c)
    c = heaviest([c for c in mine if c["kind"] == "speed-vs-error"])
    if c:
        out.append(c)
    c = heaviest([c for c in mine if c["kind"] == "metrics" and c.get("gpu_metrics")])
    if c:
        out.append(c)
    return out


# ---------------------------------------------------------------------------------------------
# Summary

def _geomean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x and x > 0 and math.isfinite(x)]
    return math.exp(sum(math.log(x) for x in xs) / len(xs)) if xs else None


def verdict(table: tables.Table, baseline: str | None,
            choice: tuple[str, str] | None) -> str:
    """One sentence per summary: the fastest variant, its speed-up against the baseline (the
    geometric mean over the points both ran, and the range), and the error of both."""
    variants = [c.group for c in table.columns if c.group]
    variants = list(dict.fromkeys(variants))
    wins: dict[str, int] = {}
    for d in table.data:
        if d.get("fastest"):
            wins[d["fastest"]] = wins.get(d["fastest"], 0) + 1
    if not wins:
        return "No variant ran successfully here."
    speed = {v: [d.get(f"{v}.speedup") for d in table.data if d.get(f"{v}.speedup")]
             for v in variants}
    gm = {v: _geomean(speed[v]) for v in variants}
    best = max(wins, key=lambda v: (wins[v], gm.get(v) or 0))
    n = len(table.data)
    parts = [f"Fastest: <b>{_e(best)}</b>" + (f" at {wins[best]} of {n} points" if n > 1 else "")]
    if baseline and best != baseline and gm.get(best):
        xs = speed[best]
        rng = (f", {units.speedup(min(xs))} \u2013 {units.speedup(max(xs))}"
               if len(xs) > 1 and min(xs) != max(xs) else "")
        parts.append(f"<b>{units.speedup(gm[best])}</b> faster than {_e(baseline)}"
                     + (f" (geometric mean of {len(xs)} points{rng})" if len(xs) > 1 else ""))
    elif best == baseline:
        parts.append("the baseline itself")
    others = [f"{_e(v)} {units.speedup(gm[v])}" for v in variants
              if v not in (best, baseline) and gm.get(v)]
    text = "; ".join(parts) + "."
    if others and baseline:
        text += f" Others against {_e(baseline)}: " + ", ".join(others) + "."
    if choice:
        metric = choice[1]
        label = tables.error_label(choice)
        rows = [{v: d[f"{v}.{metric}"] for v in variants if d.get(f"{v}.{metric}") is not None}
                for d in table.data]
        rows = [r for r in rows if r]
        same = all(max(r.values()) <= min(r.values()) * 1.01 + 1e-12 for r in rows)
        # Means over the points every variant with an error ran, so a variant that failed at
        # the hardest point does not look more accurate.
        have = [v for v in variants if any(v in r for r in rows)]
        common = [r for r in rows if all(v in r for v in have)]
        mean = {v: sum(r[v] for r in common) / len(common) for v in have} if common else {}
        if rows:
            if same:
                # The fastest variant's own error, so the first screen says at what error it
                # is fastest, not only that the others match it.
                own = [r[best] for r in rows if best in r]
                if own:
                    lo, hi = min(own), max(own)
                    value = (units.sig(lo) if lo == hi else
                             f"{units.sig(lo)} \u2013 {units.sig(hi)} over the points")
                    text += (f" Error of {_e(best)} ({_e(label)}): <b>{value}</b>, the same for "
                             "every variant at each point (within 1%): the variants draw the "
                             "same image.")
                else:
                    text += (f" Error ({_e(label)}) is the same for every variant at each point "
                             "(within 1%): the variants draw the same image.")
            elif mean:
                most = min(mean, key=mean.get)
                text += (f" Error ({_e(label)}, mean over the {len(common)} points all ran): "
                         f"{_e(best)} "
                         f"{units.sig(mean.get(best)) if best in mean else units.MISSING}"
                         + (f", {_e(baseline)} {units.sig(mean[baseline])}"
                            if baseline in mean and baseline != best else "")
                         + (f"; lowest {_e(most)} {units.sig(mean[most])}"
                            if most not in (best, baseline) else "") + ".")
    return text


def _summary_title(table: tables.Table) -> str:
    recs = table.records
    scenes = sorted({str(r.params.get("scene")) for r in recs if "scene" in r.params})
    axes = [tables.AXIS_CAPTION.get(a, a) for a in tables.SWEEP_AXES
            if len({repr(r.params.get(a)) for r in recs}) >= 2]
    return (", ".join(scenes) or "all points") + (f": against {' and '.join(axes)}" if axes
                                                  else "")


def _summary_section(results: Results, summaries: list[tables.Table],
                     charts: list[dict[str, Any]], opts: tables.Options, report_dir: str,
                     cache: dict[str, str], shown: set[str], metric: str | None) -> str:
    out = ['<section id="summary">']
    baseline = tables.baseline_variant(results, opts)
    for i, t in enumerate(summaries):
        choice = tables.error_choice(t.records, metric)
        out.append(f'<div class="summary-group" id="summary-{i + 1}">')
        out.append(f"<h2>{_e(_summary_title(t))}</h2>")
        out.append(f'<p class="verdict">{verdict(t, baseline, choice)}</p>')
        out.append('<div class="summary-row"><div class="summary-table">')
        out.append(tables.to_html(t, css_class="summary", element_id=f"table-{t.key}"))
        out.append('</div><div class="key-charts">')
        for c in key_charts(t, charts):
            if c["name"] in shown:
                continue
            shown.add(c["name"])
            out.append(_chart_figure(c, report_dir, cache))
        out.append("</div></div></div>")
    out.append("</section>")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# Anomalies

def _point_label(rec: Record, keys: list[str]) -> str:
    return tables.short_point(rec.params, keys) or "the one point"


def anomalies(results: Results, opts: tables.Options, flip_note: str | None = None,
              comparison: Any = None, against: str | None = None) -> list[tuple[str, str]]:
    """(kind, text) per anomaly, most serious first: failed points (one line per variant and
    reason), errors not measured, throttled clocks, noisy points, regressions against a
    baseline file, FLIP missing."""
    out: list[tuple[str, str]] = []
    keys = [k for k in tables.varying_keys(results.records) if k != "variant"]
    failed: dict[tuple[str, str], list[Record]] = {}
    for r in results.records:
        if not r.ok:
            failed.setdefault((r.variant, r.error or "no reason given"), []).append(r)
    per_variant = {v: sum(1 for r in results.records if r.variant == v)
                   for v in results.variants()}
    for (variant, reason), recs in failed.items():
        where = ("at every point" if len(recs) == per_variant.get(variant) and len(recs) > 1
                 else "at " + "; ".join(_point_label(r, keys) for r in recs[:6])
                 + (f" and {len(recs) - 6} more" if len(recs) > 6 else ""))
        out.append(("failed", f"{variant} {where}: {reason}"))
    ref_errors: dict[str, list[Record]] = {}
    for r in results.records:
        if r.raw.get("reference_error"):
            ref_errors.setdefault(str(r.raw["reference_error"]), []).append(r)
    for reason, recs in ref_errors.items():
        out.append(("error not measured", f"{len(recs)} record{'s' * (len(recs) != 1)}: "
                                          f"{reason}"))
    clocks = results.environment.get("clocks") or {}
    if clocks.get("throttled"):
        s, e = clocks.get("start") or {}, clocks.get("end") or {}
        out.append(("throttled", f"GPU clocks fell during the run: SM {s.get('sm_mhz', '?')} "
                                 f"\u2192 {e.get('sm_mhz', '?')} MHz; GPU times are suspect"))
    spec = (results.header.get("experiment") or {}).get("spec") or {}
    reps = spec.get("repetitions") if isinstance(spec, dict) else None
    target = reps.get("target_rel_noise") if isinstance(reps, dict) else None
    target = float(target) if isinstance(target, (int, float)) else 0.05
    noisy: dict[str, list[str]] = {}
    for r in results.records:
        if not r.ok:
            continue
        t = r.time(opts.time)
        timing = r.raw.get("timing") or {}
        stats = timing.get("kernel_ms_stats" if t is r.kernel else "wall_ms_stats") or {}
        # The runner's own measure (stddev / mean) and its verdict: a point that reached its
        # target is not noisy, whatever the rounding says.
        n = stats.get("rel_noise") if isinstance(stats.get("rel_noise"), (int, float)) else \
            (t.stddev / t.mean if t.mean else 0.0)
        if n > target and timing.get("stop_reason") != "target noise reached":
            why = str(timing.get("stop_reason") or "")
            why = re.sub(r"\s*\(noise .*\)$", "", why)
            noisy.setdefault(r.variant, []).append(
                f"{_point_label(r, keys)} \u00b1{units.sig(n * 100, 2)}%"
                + (f" ({why})" if why and why != "target noise reached" else ""))
    for variant, pts in noisy.items():
        out.append(("noisy", f"{variant} above the {units.sig(target * 100, 2)}% noise target "
                             f"at {len(pts)} point{'s' * (len(pts) != 1)}: " + "; ".join(pts)))
    if comparison is not None:
        regs = [t for t in comparison.times if t.regression] + \
            [m for m in comparison.metrics if m.regression]
        for t in comparison.times:
            if t.regression:
                out.append(("regression", f"{t.variant} at {t.point}: time {units.time(t.base)}"
                                          f" \u2192 {units.time(t.cur)}: {t.verdict} "
                                          f"({t.detail})"))
        for m in comparison.metrics:
            if m.regression:
                out.append(("regression", f"{m.variant} at {m.point}: {m.metric} {m.base} "
                                          f"\u2192 {m.cur} ({m.change}; budget {m.budget})"))
        if not regs:
            out.append(("checked", f"against {against}: no metric or time past the regression "
                                   f"budget ({len(comparison.times)} records matched)"))
    for w in results.warnings:
        out.append(("warning", w))
    if flip_note:
        out.append(("FLIP missing", flip_note))
    return out


def _anomalies_section(items: list[tuple[str, str]]) -> str:
    out = ['<section id="anomalies"><h2>Anomalies</h2>']
    real = [i for i in items if i[0] != "checked"]
    if not real:
        out.append("<p>None: every point ran, within its noise target.</p>")
    out.append('<ul class="anomalies">')
    out += [f'<li><span class="kind">{_e(k)}</span>: {_e(text)}</li>' for k, text in items]
    out.append("</ul></section>")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# Gallery

def _stem(path: str) -> str:
    base = os.path.basename(path)
    return base[:-4] if base.endswith(".pfm") else base


class Gallery:
    """Per scene, per point: the reference, each variant's render, its FLIP map and its
    absolute error map, as thumbnails linking to full-size PNGs in DIR/images/."""

    def __init__(self, results: Results, report_dir: str, flip_state: Any = None,
                 metric: str | None = None):
        self.results = results
        self.dir = report_dir
        self.img_dir = os.path.join(report_dir, "images")
        self.flip_state = flip_state
        self.flip_ok = flip_errors.flip_module() is not None
        self.cache: dict[str, np.ndarray | str] = {}
        self.written: list[str] = []

    def load(self, path: str, label: str) -> np.ndarray | str:
        if path not in self.cache:
            try:
                self.cache[path] = read_pfm(path)
            except (OSError, ImageError) as err:
                self.cache[path] = f"cannot read {label}: {getattr(err, 'strerror', None) or err}"
        return self.cache[path]

    def thumb(self, pixels: np.ndarray, name: str, alt: str, cls: str) -> str:
        os.makedirs(self.img_dir, exist_ok=True)
        full = os.path.join(self.img_dir, name + ".png")
        if full not in self.written:
            with open(full, "wb") as f:
                f.write(images.encode(pixels, "png"))
            self.written.append(full)
        small = images.downsample(pixels, THUMB_WIDTH)
        uri = images.data_uri(images.encode(small, "jpeg", THUMB_QUALITY), "jpeg")
        return (f'<a href="{_href(full, self.dir)}"><img class="{cls}" alt="{_e(alt)}" '
                f'src="{uri}" width="{small.shape[1]}" height="{small.shape[0]}"></a>')

    def reference_for(self, rec: Record) -> tuple[str | None, str | None, str]:
        """(path, error field, label) of the reference this point is shown against: the
        converged image where the run kept one (total error), else the same-seed one."""
        refs = flip_errors.reference_paths(self.results, rec)
        spec = flip_errors._reference_spec(self.results)
        if refs.get("error_vs_converged"):
            c = spec["converged"]
            return refs["error_vs_converged"], "error_vs_converged", \
                f"{c['variant']}, {c['spp']} spp, converged"
        if refs.get("error_vs_same_seed"):
            return refs["error_vs_same_seed"], "error_vs_same_seed", \
                f"{spec['variant']}, same seed"
        return None, None, ""

    def flip_map(self, test_path: str, ref_path: str, test: np.ndarray,
                 ref: np.ndarray) -> np.ndarray | None:
        if self.flip_state is not None and (test_path, ref_path) in self.flip_state.maps:
            return self.flip_state.maps[(test_path, ref_path)]
        if not self.flip_ok:
            return None
        emap, _, _ = flip_errors.evaluate(ref, test)
        return emap

    def section(self) -> str:
        recs = [r for r in self.results.records if r.ok and r.raw.get("image")]
        if not recs:
            return ""
        out = ['<section id="gallery"><h2>Images</h2>',
               "<p>Per point: the reference, then each variant's render (tone-mapped as raylab "
               "writes PNGs: clamped to [0, 1], sRGB), its per-pixel FLIP map (NVIDIA "
               f'flip-evaluator, HDR-FLIP; 0 <span class="legend" style="background: '
               f'{images.gradient_css("magma")}"></span> 1) and its absolute error '
               "|test \u2212 reference| (linear radiance, mean of R, G, B; 0 "
               f'<span class="legend" style="background: {images.gradient_css("inferno")}">'
               "</span> the scene's largest, named under each gallery). Thumbnails open the "
               "full image.</p>"]
        if not self.flip_ok:
            out.append(f'<p class="warn">No FLIP maps: {_e(flip_errors.INSTALL_HINT)}.</p>')
        order = {v: i for i, v in enumerate(self.results.variants())}
        by_scene: dict[str, list[Record]] = {}
        for r in recs:
            by_scene.setdefault(str(r.params.get("scene", "")), []).append(r)
        keys = [k for k in tables.varying_keys(recs) if k not in ("variant", "scene")]
        for scene, srecs in by_scene.items():
            out.append(self._scene(scene, srecs, keys, order))
        out.append("</section>")
        return "\n".join(out)

    def _scene(self, scene: str, recs: list[Record], keys: list[str],
               order: dict[str, int]) -> str:
        points = tables.group_points(recs)
        blocks, vmax = [], 0.0
        prepared = []
        for group in points:
            group = sorted(group, key=lambda r: order.get(r.variant, 0))
            ref_path, fld, ref_label = self.reference_for(group[0])
            ref = self.load(ref_path, os.path.basename(ref_path)) if ref_path else None
            cells = []
            for rec in group:
                if rec.variant == REFERENCE_VARIANT and fld == "error_vs_same_seed":
                    continue
                test_path = self.results.resolve(rec.raw["image"])
                img = self.load(test_path, rec.raw["image"])
                diff = None
                if isinstance(img, np.ndarray) and isinstance(ref, np.ndarray) and \
                        img.shape == ref.shape:
                    diff = images.abs_error(img, ref)
                    vmax = max(vmax, float(np.percentile(diff, 99.5)))
                cells.append((rec, test_path, img, diff))
            prepared.append((group, ref_path, fld, ref_label, ref, cells))
        vmax = vmax or 1e-6
        for group, ref_path, fld, ref_label, ref, cells in prepared:
            label = _point_label(group[0], keys) if keys else tables.describe_point(
                group[0].params)
            head = ['<th class="row"></th>', f"<th>{_e(ref_label)}</th>"
                    if ref_path else "<th>reference</th>"]
            row_r = ['<th class="row">render</th>']
            row_f = ['<th class="row">FLIP</th>', "<td></td>"]
            row_a = ['<th class="row">|error|</th>', "<td></td>"]
            if isinstance(ref, np.ndarray):
                row_r.append("<td>" + self.thumb(images.tone_map(ref), "ref-" + _stem(ref_path),
                                                 f"reference {ref_label}", "render ref") +
                             "</td>")
            else:
                row_r.append(f'<td class="warn">{_e(ref or "no reference image kept")}</td>')
            for rec, test_path, img, diff in cells:
                head.append(f"<th>{_e(rec.variant)}</th>")
                stem = _stem(test_path)
                if isinstance(img, str):
                    row_r.append(f'<td class="warn">{_e(img)}</td>')
                    row_f.append("<td></td>")
                    row_a.append("<td></td>")
                    continue
                row_r.append("<td>" + self.thumb(images.tone_map(img), stem,
                                                 f"{rec.variant} render", "render") + "</td>")
                if diff is None:
                    why = ("no reference" if not isinstance(ref, np.ndarray) else
                           f"reference is {ref.shape[1]}\u00d7{ref.shape[0]}, this image "
                           f"{img.shape[1]}\u00d7{img.shape[0]}")
                    row_f.append(f'<td class="warn">{_e(why)}</td>')
                    row_a.append("<td></td>")
                    continue
                err = rec.image_error(fld) or {}
                emap = self.flip_map(test_path, ref_path, img, ref)
                flip_mean = err.get("flip_mean")
                if emap is not None:
                    row_f.append("<td>" + self.thumb(images.to_8bit(emap), stem + ".flip",
                                                     f"{rec.variant} FLIP map", "flip") +
                                 (f"mean {units.sig(flip_mean)}" if flip_mean is not None
                                  else "") + "</td>")
                else:
                    row_f.append('<td class="warn">FLIP missing</td>')
                rmse = err.get("rmse")
                if rmse is None:
                    rmse = float(np.sqrt(np.mean((img.astype(np.float64) - ref) ** 2)))
                row_a.append("<td>" + self.thumb(images.false_colour(diff, vmax), stem + ".abs",
                                                 f"{rec.variant} error heat map", "heat") +
                             f"RMSE {units.sig(rmse)}</td>")
            blocks.append(f"<h3>{_e(label)}</h3><table class=\"gallery\"><tr>{''.join(head)}"
                          f"</tr><tr>{''.join(row_r)}</tr><tr>{''.join(row_f)}</tr><tr>"
                          f"{''.join(row_a)}</tr></table>")
        return (f'<details class="scene" open><summary>scene <b>{_e(scene)}</b>: '
                f"{len(points)} point{'s' * (len(points) != 1)}; absolute error scale 0 to "
                f"{units.sig(vmax)} (99.5th percentile)</summary><div class=\"inner\">"
                + "\n".join(blocks) + "</div></details>")


# ---------------------------------------------------------------------------------------------
# Source profiles

def _source_section(sources: list[Any], report_dir: str) -> str:
    """Each point's source profiles (source_report.SourceEntry): links to the kernels' pages,
    and their two charts inlined (each a link to its SVG). A profile that could not be read is
    a note; the pages themselves are separate files beside the report."""
    e = html.escape
    if not sources:
        return ""

    def href(p: str) -> str:
        return e(os.path.relpath(p, report_dir).replace(os.sep, "/"))
    out = ['<section id="source"><h2>Source profiles</h2>',
           "<p>Per source line: SASS counters (instructions, threads per instruction, divergent "
           "branch targets, memory sectors) and PC samples by stall reason, from "
           "<code>raylab profile --source</code>. Each kernel's page shows its annotated "
           "source; the charts are the top lines by divergent branch targets and by PC "
           "samples.</p>"]
    for group in tables.group_points([s.record for s in sources]):
        point = tables.describe_point(group[0].params)
        out.append(f"<h3>{e(point)}</h3>")
        for entry in (s for s in sources if any(s.record is r for r in group)):
            variant = e(entry.record.variant)
            anchor = f' id="source-{e(entry.stem)}"' if entry.stem else ""
            out.append(f'<div class="source-profile"{anchor}><h4>{variant}</h4>')
            if entry.note:  # why the runner wrote none (a CPU variant), or what is wrong
                out.append(f'<p class="{"warn" if entry.path else "notes"}">{e(entry.note)}</p>')
            if entry.error:
                out.append(f'<p class="warn">source profile {e(entry.error)}</p>')
            if entry.output is None:
                out.append("</div>")
                continue
            o = entry.output
            links = [f'<li><a href="{href(o.index)}">all kernels</a></li>']
            for k in o.kernels:
                links.append(f'<li><a href="{href(k.page)}"><code>{e(k.kernel.name)}</code></a>'
                             f" ({units.count(k.kernel.samples)} samples, "
                             f"{len(k.kernel.lines)} lines)</li>")
            out.append('<ul class="source-links">' + "".join(links) + "</ul>")
            for k in o.kernels:
                if not k.charts:
                    continue
                out.append('<div class="source-charts">')
                for c in k.charts:
                    png = next(f for f in c["files"] if f.endswith(".png"))
                    svg = next(f for f in c["files"] if f.endswith(".svg"))
                    with open(png, "rb") as f:
                        uri = png_data_uri(f.read())
                    out.append(f'<figure><a href="{href(svg)}"><img class="source-chart" '
                               f'alt="{e(c["title"])}" src="{uri}"></a><figcaption>'
                               f'{e(c["title"])}</figcaption></figure>')
                out.append("</div>")
            out.append("</div>")
    out.append("</section>")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# Details

def _point_summary(group: list[Record], keys: list[str], what: list[str]) -> str:
    label = _point_label(group[0], keys) if keys else tables.describe_point(group[0].params)
    return f"{_e(label)} \u2014 {_e(', '.join(what))}"


def _details_section(results: Results, table_list: list[tables.Table],
                     charts: list[dict[str, Any]], shown: set[str], report_dir: str,
                     cache: dict[str, str], source: str) -> str:
    out = ['<section id="details"><h2>Details</h2>',
           '<details id="run"><summary>Run</summary><div class="inner"><table class="header">']
    out += [f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in _header_rows(results)]
    out.append("</table>")
    out.append(f"<p>Variants: {_e(', '.join(results.variants()))}.</p></div></details>")
    common = set(tables.shared_notes(table_list))
    sweeps = [t for t in table_list if t.kind.startswith("sweep")]
    if sweeps:
        out.append(f'<details id="sweep-tables"><summary>Sweep tables ({len(sweeps)}): time, '
                   'rays per second and error</summary><div class="inner">')
        out += [tables.to_html(t, common) for t in sweeps]
        out.append("</div></details>")
    # Per point: its Table 2 (points no sweep covers), its Table 1, its metric chart.
    per_point = [t for t in table_list if t.kind in ("table1", "roofline", "table2")]
    chart_by_ids = {tuple(sorted(c.get("records") or [])): c for c in charts
                    if c["kind"] == "metrics"}
    keys = [k for k in tables.varying_keys(results.records) if k != "variant"]
    if per_point:
        out.append(f'<details id="points"><summary>Per point: Table 2 and Table 1 '
                   f"({len(tables.group_points(results.records))} points)</summary>"
                   '<div class="inner">')
        for group in tables.group_points(results.records):
            ids = {r.id for r in group}
            mine = [t for t in per_point if {r.id for r in t.records} == ids]
            chart = chart_by_ids.get(tuple(sorted(r.id for r in group if r.ok and r.metrics())))
            if not mine:
                continue
            what = [t.title.split(":")[0] for t in mine] + \
                (["metric chart"] if chart and chart["name"] not in shown else [])
            out.append(f'<details class="point"><summary>{_point_summary(group, keys, what)}'
                       '</summary><div class="inner">')
            out += [tables.to_html(t, common) for t in mine]
            if chart and chart["name"] not in shown:
                shown.add(chart["name"])
                out.append(_chart_figure(chart, report_dir, cache))
            out.append("</div></details>")
        out.append("</div></details>")
    failed = [t for t in table_list if t.kind == "failed"]
    for t in failed:
        out.append(f'<details id="failed-points"><summary>Failed points ({len(t.rows)})'
                   f'</summary><div class="inner">{tables.to_html(t, common)}</div></details>')
    rest = [c for c in charts if c["name"] not in shown]
    if rest:
        out.append(f'<details id="charts"><summary>More charts ({len(rest)})</summary>'
                   '<div class="inner">')
        for c in rest:
            shown.add(c["name"])
            out.append(_chart_figure(c, report_dir, cache))
        out.append("</div></details>")
    if common:
        out.append('<div id="shared-notes"><h3>Notes</h3><p class="notes">Said once here, '
                   'though several tables above carry them:</p><ul class="notes">' +
                   "".join(f"<li>{_e(n)}</li>" for n in sorted(common)) + "</ul></div>")
    if source:
        out.append('<details id="source-profiles" open><summary>Source profiles</summary>'
                   f'<div class="inner">{source}</div></details>')
    out.append("</section>")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------

def write_html(results: Results, table_list: list[tables.Table], charts: list[dict[str, Any]],
               path: str, sources: list[Any] | None = None, opts: tables.Options | None = None,
               flip_state: Any = None, comparison: Any = None, against: str | None = None,
               metric: str | None = None) -> str:
    """The report; `table_list` as tables.build_tables returns it (summary tables are built
    here when it has none)."""
    opts = opts or tables.Options()
    report_dir = os.path.dirname(os.path.abspath(path))
    summaries = [t for t in table_list if t.kind == "summary"] or \
        (tables.summary_tables(results, opts, metric) if results.records else [])
    others = [t for t in table_list if t.kind != "summary"]
    flip_note = None
    with_images = [r for r in results.records if r.ok and r.raw.get("image")]
    if flip_errors.flip_module() is None:
        flip_note = (f"mean FLIP and FLIP maps not computed: {flip_errors.INSTALL_HINT}"
                     if with_images else None)
    items = anomalies(results, opts, flip_note, comparison, against)
    items += source_report.finding_anomalies(results)
    cache: dict[str, str] = {}
    shown: set[str] = set()
    gallery = Gallery(results, report_dir, flip_state, metric).section()
    title = f"raylab report: {results.experiment_name}"
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{_e(title)}</title>", f"<style>{CSS}</style></head><body>",
           f"<h1>{_e(title)}</h1>",
           _run_line(results, sum(k != "checked" for k, _ in items), bool(gallery))]
    if summaries:
        out.append(_summary_section(results, summaries, charts, opts, report_dir, cache, shown,
                                    metric))
    else:
        out.append('<section id="summary"><p>The results file has no records.</p></section>')
    out.append(_anomalies_section(items))
    out.append(gallery)
    source = _source_section(sources or [], report_dir)
    out.append(_details_section(results, others, charts, shown, report_dir, cache, source))
    out.append("</body></html>\n")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(out))
    return path
