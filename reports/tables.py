"""The paper's tables, built from a results file, and writers for Markdown, CSV, LaTeX and HTML.

A `Table` holds what is shown (formatted cells, units included) and, separately, the numbers
behind it (`data`, one dict per row, raw values in the unit named by the key) for CSV. The
builders know nothing about output formats; the writers know nothing about results.

- Table 2 (one per point): variant, time (median by default), spread (min - max and standard
  deviation), runs, relative time against the first variant (or `baseline_variant`).
- Table 1 (one per point with metrics): metric, description, value per variant.
- Sweep tables (spheres, depth, spp): time and rays per second against the swept parameter,
  with the image error where the record has one.
- Failed points: every failed record and its reason.
"""

from __future__ import annotations

import csv
import html
import io
import re
from dataclasses import dataclass, field
from typing import Any, Iterable

import units
from raylab_results import Record, Results

SWEEP_AXES = ("spheres", "depth", "spp")
AXIS_LABEL = {"spheres": "Spheres", "depth": "Max depth", "spp": "Samples per pixel"}
AXIS_CAPTION = {"spheres": "sphere count", "depth": "max depth", "spp": "samples per pixel"}

# The paper's metric names (nvprof) and what they mean; other names print their source metric.
# The metric catalog's descriptions (profiling/metric_catalog.cpp), the paper's Table 1 first and
# in its order; names not listed here are described by their source metric.
METRIC_DESCRIPTIONS = {
    "shared_efficiency": "Shared memory usage efficiency",
    "shared_load_throughput": "Shared memory load throughput",
    "gld_efficiency": "Global memory load efficiency",
    "gld_throughput": "Global memory load throughput",
    "flop_count_dp": "Double-precision floating-point operations (add, mul, 2 x fma)",
    "branch_efficiency": "Ratio of uniform branches to all branches",
    "divergent_branch": "Branch targets where the threads of a warp diverged",
    "gst_efficiency": "Global memory store efficiency",
    "gst_throughput": "Global memory store throughput",
    "shared_store_throughput": "Shared memory store throughput",
    "shared_load_wavefront_throughput": "Shared memory load wavefronts per second",
    "shared_store_wavefront_throughput": "Shared memory store wavefronts per second",
    "shared_ld_bank_conflict": "Shared memory load bank conflicts",
    "shared_st_bank_conflict": "Shared memory store bank conflicts",
    "flop_count_sp": "Single-precision floating-point operations (add, mul, 2 x fma)",
    "achieved_occupancy": "Active warps per active cycle over the maximum warps per SM",
    "warp_execution_efficiency": "Average active threads per warp instruction over the warp size",
    "ipc": "Warp instructions executed per active cycle, per SM",
    "inst_executed": "Warp instructions executed",
    "sm_efficiency": "Cycles with at least one warp active, per SM sub-partition",
    "dram_read_throughput": "Device memory read throughput",
    "l2_tex_hit_rate": "L2 hit rate over all sector lookups",
    "l2_tex_read_hit_rate": "L2 hit rate for reads",
    "local_load_transactions": "Local memory load sectors (register spills)",
    "local_store_transactions": "Local memory store sectors (register spills)",
    "local_load_bytes": "Local memory bytes loaded",
    "local_store_bytes": "Local memory bytes stored",
    "gpu_time_duration": "Kernel duration during the metrics pass",
    # CPU counters (metrics.cpu of CPU variants)
    "wall_ms": "Wall time of the counter pass",
    "cpu_time_ms": "CPU time (user + system) of the counter pass",
    "peak_rss_bytes": "Peak resident set size of the process",
    "instructions": "CPU instructions retired",
    "cycles": "CPU cycles",
    "branch_misses": "CPU branch mispredictions",
}
METRIC_ORDER = list(METRIC_DESCRIPTIONS)


@dataclass
class Column:
    header: str
    numeric: bool = True


@dataclass
class Table:
    key: str  # file-name-safe identifier, unique within a report
    title: str
    caption: str
    columns: list[Column]
    rows: list[list[str]]
    data: list[dict[str, Any]] = field(default_factory=list)  # CSV: raw values, units in keys
    notes: list[str] = field(default_factory=list)
    kind: str = ""


@dataclass
class Options:
    stat: str = "median"  # or "mean"
    time: str = "wall"  # or "kernel" (kernel time where a record has it, else wall)
    baseline_variant: str | None = None
    # Table 2 for every point. By default a point that a sweep table covers (its variants at
    # every value of a swept axis) gets no Table 2 of its own: the sweep table has its times.
    per_point: bool = False


# ---------------------------------------------------------------------------------------------
# Points and their description

def describe_point(params: dict[str, Any], exclude: Iterable[str] = ("variant",)) -> str:
    """'scene paper-random, 1,000 spheres, 1280x720, depth 5, 5 spp, seed 1'."""
    ex = set(exclude)
    parts = []
    p = {k: v for k, v in params.items() if k not in ex}
    if "scene" in p:
        parts.append(f"scene {p.pop('scene')}")
    if "spheres" in p:
        parts.append(f"{units.param(p.pop('spheres'))} spheres")
    if "width" in p and "height" in p:
        parts.append(f"{p.pop('width')}\u00d7{p.pop('height')}")
    if "depth" in p:
        parts.append(f"max depth {units.param(p.pop('depth'))}")
    if "spp" in p:
        spp = p.pop("spp")
        parts.append(f"{units.param(spp)} sample{'' if spp == 1 else 's'} per pixel")
    if "seed" in p:
        parts.append(f"seed {p.pop('seed')}")
    parts += [f"{k} {units.param(v)}" for k, v in sorted(p.items())]
    return ", ".join(parts)


def varying_keys(records: list[Record]) -> list[str]:
    """Parameters (not the variant) that take more than one value in the file."""
    values: dict[str, set] = {}
    for r in records:
        for k, v in r.params.items():
            if k != "variant":
                values.setdefault(k, set()).add(repr(v))
    return [k for k in sorted(values) if len(values[k]) > 1]


def slug(params: dict[str, Any], keys: Iterable[str]) -> str:
    text = "-".join(f"{k}{params[k]}" for k in keys if k in params)
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text)


def group_points(records: list[Record], exclude: tuple[str, ...] = ("variant",)):
    """Records grouped by their parameters without `exclude`, in first-seen order."""
    groups: dict[tuple, list[Record]] = {}
    for r in records:
        groups.setdefault(r.point_key(exclude), []).append(r)
    return list(groups.values())


def hardware_line(results: Results, records: list[Record]) -> str:
    env = results.environment
    gpus = sorted({r.gpu for r in records if r.gpu}) or results.gpu_names()
    cpu = (env.get("host") or {}).get("cpu_model")
    parts = []
    if cpu:
        parts.append(f"CPU: {cpu}")
    if gpus:
        parts.append(f"GPU: {', '.join(gpus)}")
    return "; ".join(parts)


def time_description(opts: Options) -> str:
    what = "kernel time per frame where measured, else wall time" if opts.time == "kernel" \
        else "wall time per frame"
    return f"{opts.stat} {what} over the timed runs"


def _stat_header(opts: Options) -> str:
    return f"{opts.stat.capitalize()} time"


def _baseline(results: Results, opts: Options) -> str | None:
    if opts.baseline_variant:
        return opts.baseline_variant
    variants = results.variants()
    return variants[0] if variants else None


def check_options(results: Results, opts: Options) -> None:
    if opts.stat not in ("median", "mean"):
        raise ValueError(f"--stat must be median or mean, got {opts.stat!r}")
    if opts.time not in ("wall", "kernel"):
        raise ValueError(f"--time must be wall or kernel, got {opts.time!r}")
    if opts.baseline_variant and opts.baseline_variant not in results.variants():
        raise ValueError(f"--baseline-variant {opts.baseline_variant}: no such variant in the "
                         f"file (variants: {', '.join(results.variants())})")


# ---------------------------------------------------------------------------------------------
# Table 2: render time per variant at one point

def table2(results: Results, group: list[Record], opts: Options, key: str) -> Table:
    base_name = _baseline(results, opts)
    base = next((r for r in group if r.variant == base_name and r.ok), None)
    base_t = base.time(opts.time).get(opts.stat) if base else None
    stat = _stat_header(opts)
    columns = [Column("Variant", numeric=False), Column(stat), Column("Min \u2013 max"),
               Column("Std. dev."), Column("Runs"), Column(f"Relative time (vs {base_name})")]
    rows, data, notes = [], [], []
    for r in group:
        if not r.ok:
            rows.append([r.variant, "failed", units.MISSING, units.MISSING, units.MISSING,
                         units.MISSING])
            data.append({"variant": r.variant, "status": "failed", "error": r.error})
            notes.append(f"{r.variant} failed: {r.error}")
            continue
        t = r.time(opts.time)
        value = t.get(opts.stat)
        rel = (value / base_t - 1.0) if base_t else None
        unit = units.time_unit(value)
        rows.append([r.variant, units.time(value), units.time_range(t.min, t.max),
                     f"\u00b1 {units.time(t.stddev, unit)}", str(len(t.samples) or
                                                            r.raw["timing"].get("runs", 0)),
                     units.relative(rel)])
        data.append({"variant": r.variant, "status": "ok", f"{opts.stat}_ms": value,
                     "min_ms": t.min, "max_ms": t.max, "stddev_ms": t.stddev,
                     "runs": len(t.samples), "relative_time_pct":
                         None if rel is None else round(rel * 100, 6)})
    if base is None:
        notes.append(f"no relative times: the baseline variant {base_name} has no successful "
                     f"record at this point")
    if opts.time == "kernel" and any(r.ok and r.kernel is None for r in group):
        notes.append("variants without kernel timing show wall time")
    caption = (f"Render time of each variant ({describe_point(group[0].params)}); "
               f"{time_description(opts)}, spread as min \u2013 max and standard deviation.")
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title="Table 2: Rendering time of each variant", caption=caption,
                 columns=columns, rows=rows, data=data, notes=notes, kind="table2")


# ---------------------------------------------------------------------------------------------
# Table 1: metrics per variant at one point

def table1(results: Results, group: list[Record], key: str) -> Table | None:
    with_metrics = [r for r in group if r.ok and r.metrics()]
    if not with_metrics:
        return None
    names: dict[str, dict[str, Any]] = {}
    for r in with_metrics:
        for name, entry in r.metrics().items():
            names.setdefault(name, entry)
    order = sorted(names, key=lambda n: (METRIC_ORDER.index(n) if n in METRIC_ORDER
                                         else len(METRIC_ORDER), n))
    variants = [r.variant for r in with_metrics]
    columns = [Column("Metric", numeric=False), Column("Description", numeric=False)] + \
        [Column(v) for v in variants]
    rows, data = [], []
    for name in order:
        entry = names[name]
        desc = METRIC_DESCRIPTIONS.get(name) or ", ".join(entry["source"]) or name
        row = [name, desc]
        d: dict[str, Any] = {"metric": name, "description": desc, "unit": entry["unit"],
                             "source": " + ".join(entry["source"])}
        for r in with_metrics:
            m = r.metrics().get(name)
            row.append(units.metric(m["value"], m["unit"]) if m else units.MISSING)
            d[r.variant] = m["value"] if m else None
        rows.append(row)
        data.append(d)
    notes = []
    for r in with_metrics:
        cpu = (r.raw.get("metrics") or {}).get("cpu")
        if isinstance(cpu, dict) and cpu.get("hw_counters_reason"):
            notes.append(f"{r.variant}: hardware counters unavailable "
                         f"({cpu['hw_counters_reason']})")
    others = [r for r in group if r.ok and not r.metrics()]
    for r in others:
        m = r.raw.get("metrics") or {}
        why = m.get("reason") or m.get("status") or "none recorded"
        notes.append(f"{r.variant}: no metrics ({why})")
    caption = f"Metrics of each variant ({describe_point(group[0].params)}), one frame."
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title="Table 1: Metrics of each variant", caption=caption,
                 columns=columns, rows=rows, data=data, notes=notes, kind="table1")


# ---------------------------------------------------------------------------------------------
# Sweeps

def sweep_groups(records: list[Record], axis: str) -> list[list[Record]]:
    """Groups of ok records that differ only in `axis` (and the variant), two values or more."""
    out = []
    for g in group_points([r for r in records if axis in r.params], ("variant", axis)):
        if len({repr(r.params[axis]) for r in g}) >= 2:
            out.append(g)
    return out


def _axis_sort(v: Any):
    return (0, v) if isinstance(v, (int, float)) else (1, str(v))


def sweep_table(results: Results, group: list[Record], axis: str, opts: Options,
                key: str) -> Table:
    order = {v: i for i, v in enumerate(results.variants())}
    recs = sorted(group, key=lambda r: (_axis_sort(r.params[axis]), order[r.variant]))
    has_error = any(r.image_error() for r in recs)
    stat = _stat_header(opts)
    base_name = _baseline(results, opts)
    # The baseline's time at each value of the axis, for the relative times.
    base_t = {repr(r.params[axis]): r.time(opts.time).get(opts.stat)
              for r in recs if r.ok and r.variant == base_name}
    columns = [Column(AXIS_LABEL.get(axis, axis)), Column("Variant", numeric=False),
               Column(stat), Column("Min \u2013 max"), Column("Rays per second"),
               Column(f"Relative time (vs {base_name})")]
    if has_error:
        columns += [Column("RMSE vs converged"), Column("Relative MSE vs converged")]
    rows, data, notes = [], [], []
    for r in recs:
        row = [units.param(r.params[axis]), r.variant]
        d: dict[str, Any] = {axis: r.params[axis], "variant": r.variant,
                             "status": r.status}
        if not r.ok:
            row += ["failed"] + [units.MISSING] * (len(columns) - 3)
            notes.append(f"{r.variant} at {axis} {units.param(r.params[axis])} failed: "
                         f"{r.error}")
            d["error"] = r.error
        else:
            t = r.time(opts.time)
            value = t.get(opts.stat)
            base = base_t.get(repr(r.params[axis]))
            rel = (value / base - 1.0) if base else None
            row += [units.time(value), units.time_range(t.min, t.max),
                    units.si(r.rays_per_second, "rays/s"), units.relative(rel)]
            d.update({f"{opts.stat}_ms": value, "min_ms": t.min, "max_ms": t.max,
                      "rays_per_second": r.rays_per_second,
                      "relative_time_pct": None if rel is None else round(rel * 100, 6)})
            if has_error:
                e = r.image_error() or {}
                row += [units.sig(e["rmse"]) if e.get("rmse") is not None else units.MISSING,
                        units.sig(e["relative_mse"]) if e.get("relative_mse") is not None
                        else units.MISSING]
                d.update({"rmse": e.get("rmse"), "relative_mse": e.get("relative_mse")})
        rows.append(row)
        data.append(d)
    caption = (f"Time and rays per second against {AXIS_CAPTION.get(axis, axis)} "
               f"({describe_point(group[0].params, ('variant', axis))}); "
               f"{time_description(opts)}; rays per second as the runner measured them (median "
               f"kernel time for GPU variants where measured, else median wall time).")
    if has_error:
        caption += " Error against the converged reference image (linear radiance, unitless)."
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title=f"Sweep: {AXIS_CAPTION.get(axis, axis)}", caption=caption,
                 columns=columns, rows=rows, data=data, notes=notes, kind=f"sweep-{axis}")


def failures_table(results: Results) -> Table | None:
    failed = [r for r in results.records if not r.ok]
    if not failed:
        return None
    rows = [[r.variant, describe_point(r.params), r.error or ""] for r in failed]
    data = [{"id": r.id, "variant": r.variant, "error": r.error} for r in failed]
    return Table(key="failed", title="Failed points",
                 caption=f"{len(failed)} of {len(results.records)} records failed; the sweep "
                         "went on.",
                 columns=[Column("Variant", False), Column("Point", False),
                          Column("Reason", False)],
                 rows=rows, data=data, kind="failed")


def build_tables(results: Results, opts: Options | None = None) -> list[Table]:
    opts = opts or Options()
    check_options(results, opts)
    tables: list[Table] = []
    keys = varying_keys(results.records)
    sweeps = {axis: sweep_groups(results.records, axis) for axis in SWEEP_AXES}
    swept = {id(r) for groups in sweeps.values() for g in groups for r in g}
    points = group_points(results.records)
    for g in points:
        if not opts.per_point and all(id(r) in swept for r in g):
            continue
        s = slug(g[0].params, keys)
        tables.append(table2(results, g, opts, key="table2" + (f"-{s}" if s else "")))
    for g in points:
        s = slug(g[0].params, keys)
        t = table1(results, g, key="table1" + (f"-{s}" if s else ""))
        if t:
            tables.append(t)
    for axis, groups in sweeps.items():
        for g in groups:
            s = slug(g[0].params, [k for k in keys if k != axis])
            tables.append(sweep_table(results, g, axis, opts,
                                      key=f"sweep-{axis}" + (f"-{s}" if s else "")))
    f = failures_table(results)
    if f:
        tables.append(f)
    return tables


# ---------------------------------------------------------------------------------------------
# Writers

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(tables: list[Table], heading: str | None = None) -> str:
    out = []
    if heading:
        out += [f"# {heading}", ""]
    for t in tables:
        out += [f"## {t.title}", "", t.caption, ""]
        out.append("| " + " | ".join(_md_cell(c.header) for c in t.columns) + " |")
        out.append("|" + "|".join("---:" if c.numeric else ":---" for c in t.columns) + "|")
        for row in t.rows:
            out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
        if t.notes:
            out.append("")
            out += [f"- {n}" for n in t.notes]
        out.append("")
    return "\n".join(out)


def to_csv(table: Table) -> str:
    keys: list[str] = []
    for d in table.data:
        for k in d:
            if k not in keys:
                keys.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for d in table.data:
        w.writerow(["" if d.get(k) is None else d[k] for k in keys])
    return buf.getvalue()


_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "\u2013": "--", "\u00b1": r"$\pm$", "\u00d7": r"$\times$", "\u00b5": r"\textmu{}",
}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)


def latex_cell(text: str) -> str:
    """Escaped, with a minus sign (not a hyphen) before negative numbers: $-$65.11\\%."""
    return re.sub(r"(^|[\s(])-(?=[0-9.])", r"\1$-$", latex_escape(text))


def to_latex(tables: list[Table]) -> str:
    """Tables for \\usepackage{booktabs}; one table environment each."""
    out = ["% raylab report tables; needs \\usepackage{booktabs}", ""]
    for t in tables:
        spec = "".join("r" if c.numeric else "l" for c in t.columns)
        out += ["\\begin{table}[htbp]", "\\centering", "\\small",
                f"\\caption{{{latex_escape(re.sub(r'^Table [0-9]+: ', '', t.title))}. "
                f"{latex_escape(t.caption)}}}",
                f"\\label{{tab:{t.key}}}",
                f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
                " & ".join(latex_escape(c.header) for c in t.columns) + " \\\\", "\\midrule"]
        out += [" & ".join(latex_cell(c) for c in row) + " \\\\" for row in t.rows]
        out += ["\\bottomrule", "\\end{tabular}"]
        if t.notes:
            out.append("\\par\\footnotesize " + "; ".join(latex_escape(n) for n in t.notes))
        out += ["\\end{table}", ""]
    return "\n".join(out)


def to_html(table: Table) -> str:
    e = html.escape
    out = [f'<table class="results" id="{e(table.key)}">',
           f"<caption><b>{e(table.title)}.</b> {e(table.caption)}</caption>", "<thead><tr>"]
    out += [f'<th class="{"num" if c.numeric else "text"}">{e(c.header)}</th>'
            for c in table.columns]
    out.append("</tr></thead><tbody>")
    for row in table.rows:
        out.append("<tr>" + "".join(
            f'<td class="{"num" if c.numeric else "text"}">{e(v)}</td>'
            for c, v in zip(table.columns, row)) + "</tr>")
    out.append("</tbody></table>")
    if table.notes:
        out.append('<ul class="notes">' + "".join(f"<li>{e(n)}</li>" for n in table.notes) +
                   "</ul>")
    return "\n".join(out)
