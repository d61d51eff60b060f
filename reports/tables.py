"""The paper's tables, built from a results file, and writers for Markdown, CSV, LaTeX and HTML.

A `Table` holds what is shown (formatted cells, units included) and, separately, the numbers
behind it (`data`, one dict per row, raw values in the unit named by the key) for CSV. The
builders know nothing about output formats; the writers know nothing about results.

- Summary (one per sweep, or per group of unswept points): the swept values down the rows,
  the variants across, each with its median time and noise, its speed-up against the baseline
  variant, and its error against the reference. What the report leads with.
- Table 2 (one per point that no sweep covers): variant, time (median by default), spread (min -
  max and standard deviation), runs, relative time against the baseline variant.
- Table 1 (one per point with metrics): metric, description, value per variant.
- Roofline (one per point with the catalog's roofline metrics): per variant, rays per second,
  instructions and bytes per ray, and the share of the issue rate and bandwidths used.
- Sweep tables (one per sweep: the records that differ only in spheres, depth and spp, and the
  variant): the swept values down the rows, the variants across, for time, rays per second
  and error.
- Failed points: every failed record and its reason.

The baseline variant is `baseline_variant` (--baseline-variant), else the spec's "baseline",
else the paper's baseline (cpu-baseline, or cuda-baseline on a file without it), else the first
variant in the file.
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
AXIS_SHORT = {"spheres": "Spheres", "depth": "Depth", "spp": "spp"}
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
    "l1_bytes": "Bytes of global, local and texture requests at the L1TEX tags",
    "l2_bytes": "Bytes at the L2 slices' tags, every client",
    "dram_bytes": "Device memory bytes read and written",
    "issue_slots_used": "Cycles in which an SM sub-partition issued an instruction, of all elapsed",
    "l2_pct_of_peak": "L2 sector throughput, of the slices' peak",
    "dram_pct_of_peak": "Device memory throughput, of its peak",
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
    group: str | None = None  # a header spanning adjacent columns (the variant, the quantity)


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
    # (row, column) -> CSS class of the cell in HTML ("best": the fastest at that row)
    cell_classes: dict[tuple[int, int], str] = field(default_factory=dict)
    records: list[Record] = field(default_factory=list)  # the records it shows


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


def short_point(params: dict[str, Any], keys: Iterable[str] | None = None) -> str:
    """A point in few words, for lists: 'paper-random, 300 spheres, 4 spp'."""
    p = params if keys is None else {k: params[k] for k in keys if k in params}
    parts = []
    if "scene" in p:
        parts.append(str(p["scene"]))
    if "spheres" in p:
        parts.append(f"{units.param(p['spheres'])} spheres")
    if "width" in p and "height" in p:
        parts.append(f"{p['width']}\u00d7{p['height']}")
    if "depth" in p:
        parts.append(f"depth {units.param(p['depth'])}")
    if "spp" in p:
        parts.append(f"{units.param(p['spp'])} spp")
    if "seed" in p:
        parts.append(f"seed {p['seed']}")
    parts += [f"{k} {units.param(v)}" for k, v in sorted(p.items())
              if k not in ("scene", "spheres", "width", "height", "depth", "spp", "seed",
                           "variant")]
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


PAPER_BASELINES = ("cpu-baseline", "cuda-baseline")


def spec_baseline(results: Results) -> str | None:
    spec = (results.header.get("experiment") or {}).get("spec")
    b = spec.get("baseline") if isinstance(spec, dict) else None
    return b if isinstance(b, str) and b else None


def _baseline(results: Results, opts: Options) -> str | None:
    """--baseline-variant, else the spec's "baseline", else the paper's baseline, else the
    first variant in the file."""
    variants = results.variants()
    if opts.baseline_variant:
        return opts.baseline_variant
    b = spec_baseline(results)
    if b in variants:
        return b
    for b in PAPER_BASELINES:
        if b in variants:
            return b
    return variants[0] if variants else None


baseline_variant = _baseline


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


# The catalog's "roofline" group (profiling/roofline.h): what a roofline line is computed from.
ROOFLINE_METRICS = ("inst_executed", "l1_bytes", "l2_bytes", "dram_bytes", "issue_slots_used",
                    "l2_pct_of_peak", "dram_pct_of_peak")
ROOFLINE_LIMITS = (("issue_slots_used", "issue rate"), ("l2_pct_of_peak", "L2 bandwidth"),
                   ("dram_pct_of_peak", "DRAM bandwidth"))


def roofline(rec: Record) -> dict[str, Any] | None:
    """The frame's roofline figures, as `raylab profile` prints them per kernel: rays per second
    over the median kernel time, instructions and bytes per ray, and the share of the issue rate
    and of the L2 and DRAM bandwidth used, the largest being the nearest limit. None without the
    roofline metrics, rays or a kernel time."""
    m = rec.metrics()
    t = rec.kernel
    rays = rec.rays
    if not rays or t is None or not t.median or any(n not in m for n in ROOFLINE_METRICS):
        return None
    v = {n: m[n]["value"] for n in ROOFLINE_METRICS}
    limit, name = max((v[k], label) for k, label in ROOFLINE_LIMITS)
    return {"rays_per_second": rays / (t.median * 1e-3),
            "warp_instructions_per_ray": v["inst_executed"] / rays,
            "l1_bytes_per_ray": v["l1_bytes"] / rays,
            "l2_bytes_per_ray": v["l2_bytes"] / rays,
            "dram_bytes_per_ray": v["dram_bytes"] / rays,
            "issue_slots_used_pct": v["issue_slots_used"],
            "l2_pct_of_peak": v["l2_pct_of_peak"],
            "dram_pct_of_peak": v["dram_pct_of_peak"],
            "nearest_limit": name, "nearest_limit_pct": limit}


def roofline_table(results: Results, group: list[Record], key: str) -> Table | None:
    """One row per variant of a point with the roofline metrics: how far each is from its
    nearest limit, next to its rate."""
    rows_of = [(r, roofline(r)) for r in group if r.ok]
    rows_of = [(r, f) for r, f in rows_of if f]
    if not rows_of:
        return None
    columns = [Column("Variant", numeric=False), Column("Rays/s"), Column("Warp inst/ray"),
               Column("L1", group="Bytes per ray"), Column("L2", group="Bytes per ray"),
               Column("DRAM", group="Bytes per ray"), Column("Issue slots", group="Used"),
               Column("L2 bandwidth", group="Used"), Column("DRAM bandwidth", group="Used"),
               Column("Nearest limit", numeric=False)]
    rows, data = [], []
    for r, f in rows_of:
        rows.append([r.variant, units.si(f["rays_per_second"], "rays/s"),
                     units.sig(f["warp_instructions_per_ray"]),
                     units.si(f["l1_bytes_per_ray"], "B"), units.si(f["l2_bytes_per_ray"], "B"),
                     units.si(f["dram_bytes_per_ray"], "B"),
                     units.percent(f["issue_slots_used_pct"]), units.percent(f["l2_pct_of_peak"]),
                     units.percent(f["dram_pct_of_peak"]),
                     f"{f['nearest_limit']} ({units.percent(f['nearest_limit_pct'])})"])
        data.append({"variant": r.variant, **f})
    caption = (f"Distance to the limit ({describe_point(group[0].params)}): every kernel of the "
               "frame, per ray of the frame, rates over the median kernel time; issue slots are "
               "the cycles in which an SM sub-partition issued, of one a cycle.")
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title="Roofline: rays per second against the nearest limit",
                 caption=caption, columns=columns, rows=rows, data=data, kind="roofline")


# ---------------------------------------------------------------------------------------------
# Sweeps

def sweep_groups(records: list[Record], axis: str) -> list[list[Record]]:
    """Groups of records that differ only in `axis` (and the variant), two values or more: the
    slices the charts draw."""
    out = []
    for g in group_points([r for r in records if axis in r.params], ("variant", axis)):
        if len({repr(r.params[axis]) for r in g}) >= 2:
            out.append(g)
    return out


def _axis_sort(v: Any):
    return (0, v) if isinstance(v, (int, float)) else (1, str(v))


def sweep_sets(records: list[Record]) -> list[tuple[list[Record], list[str]]]:
    """The sweeps of a file: records that differ only in the swept axes (spheres, depth, spp)
    and the variant, with the axes that take two values or more among them. A full grid (every
    combination of those values) is one sweep; points that vary one axis at a time (a star of
    1-D sweeps around a centre point) are one sweep per axis. A group where no axis varies has
    `[]`: its points are not a sweep (each gets its Table 2)."""
    out = []
    for g in group_points(records, ("variant",) + SWEEP_AXES):
        axes = [a for a in SWEEP_AXES if len({repr(r.params.get(a)) for r in g}) >= 2]
        combos = {tuple(repr(r.params.get(a)) for a in axes) for r in g}
        grid = 1
        for a in axes:
            grid *= len({repr(r.params.get(a)) for r in g})
        if len(axes) <= 1 or len(combos) == grid:
            out.append((g, axes))
            continue
        covered: set[int] = set()
        for a in axes:
            for s in sweep_groups(g, a):
                out.append((s, [a]))
                covered |= {id(r) for r in s}
        rest = [r for r in g if id(r) not in covered]
        if rest:
            out.append((rest, []))
    return out


def _rows_by_axes(group: list[Record], axes: list[str]) -> list[tuple[tuple, dict[str, Record]]]:
    """The group's points in axis order: (axis values, variant -> record)."""
    rows: dict[tuple, dict[str, Record]] = {}
    for r in group:
        rows.setdefault(tuple(r.params.get(a) for a in axes), {})[r.variant] = r
    return sorted(rows.items(), key=lambda kv: tuple(_axis_sort(v) for v in kv[0]))


ERROR_FIELD_LABEL = {"error_vs_converged": "vs converged", "error_vs_same_seed": "vs same seed"}
ERROR_METRIC_LABEL = {"flip_mean": "FLIP", "rmse": "RMSE", "relative_mse": "Relative MSE"}


def error_choice(records: list[Record], metric: str | None = None) -> tuple[str, str] | None:
    """Which error the summaries show: (field, metric). Against the converged image where
    measured (total error), else the same-seed reference; FLIP where computed, else RMSE
    (`metric` forces one)."""
    for fld in ("error_vs_converged", "error_vs_same_seed"):
        errs = [r.image_error(fld) for r in records if r.ok and r.image_error(fld)]
        if not errs:
            continue
        for m in ([metric] if metric else ["flip_mean", "rmse"]):
            if any(e.get(m) is not None for e in errs):
                return fld, m
    return None


def error_label(choice: tuple[str, str] | None) -> str:
    if not choice:
        return "Error"
    return f"{ERROR_METRIC_LABEL.get(choice[1], choice[1])} {ERROR_FIELD_LABEL[choice[0]]}"


def error_value(rec: Record, choice: tuple[str, str] | None) -> float | None:
    if not choice or not rec.ok:
        return None
    e = rec.image_error(choice[0]) or {}
    v = e.get(choice[1])
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def rel_noise(t) -> float:
    """stddev / median of the timed runs (the runner's rel_noise uses the mean; close)."""
    return t.stddev / t.median if t and t.median else 0.0


def _variants_in(results: Results, group: list[Record]) -> list[str]:
    present = {r.variant for r in group}
    return [v for v in results.variants() if v in present]


def _axes_caption(group: list[Record], axes: list[str]) -> str:
    return describe_point(group[0].params, ("variant",) + tuple(axes))


def sweep_table(results: Results, group: list[Record], axes: list[str], opts: Options,
                key: str, metric: str | None = None) -> Table:
    """One table per sweep: the swept values down the rows, the variants across, for time,
    rays per second and error."""
    variants = _variants_in(results, group)
    rows_by = _rows_by_axes(group, axes)
    choice = error_choice(group, metric)
    stat = _stat_header(opts)
    columns = [Column(AXIS_LABEL.get(a, a)) for a in axes]
    columns += [Column(v, group=stat) for v in variants]
    columns += [Column(v, group="Rays per second") for v in variants]
    if choice:
        columns += [Column(v, group=error_label(choice)) for v in variants]
    # CSV: the shown error first, then the others any record of the sweep has.
    metrics = [choice[1]] + [m for m in ("flip_mean", "rmse", "relative_mse", "psnr_db")
                             if m != choice[1] and any(
                                 (r.image_error(choice[0]) or {}).get(m) is not None
                                 for r in group if r.ok)] if choice else []
    rows, data, notes = [], [], []
    for values, by_variant in rows_by:
        row = [units.param(v) for v in values]
        d: dict[str, Any] = dict(zip(axes, values))
        times, rates, errs = [], [], []
        for v in variants:
            r = by_variant.get(v)
            if r is None:
                times.append(units.MISSING)
                rates.append(units.MISSING)
                errs.append(units.MISSING)
                d[f"{v}.status"] = "not run"
                continue
            d[f"{v}.status"] = r.status
            if not r.ok:
                times.append("failed")
                rates.append(units.MISSING)
                errs.append(units.MISSING)
                where = ", ".join(f"{AXIS_CAPTION.get(a, a)} {units.param(x)}"
                                  for a, x in zip(axes, values))
                notes.append(f"{v} at {where} failed: {r.error}")
                continue
            t = r.time(opts.time)
            times.append(units.time(t.get(opts.stat)))
            rates.append(units.si(r.rays_per_second, "rays/s"))
            ev = error_value(r, choice)
            errs.append(units.sig(ev) if ev is not None else units.MISSING)
        for v in variants:
            r = by_variant.get(v)
            ok = r is not None and r.ok
            t = r.time(opts.time) if ok else None
            d[f"{v}.{opts.stat}_ms"] = t.get(opts.stat) if ok else None
            d[f"{v}.rel_noise"] = round(rel_noise(t), 6) if ok else None
        for v in variants:
            r = by_variant.get(v)
            d[f"{v}.rays_per_second"] = r.rays_per_second if r is not None and r.ok else None
        for m in metrics:
            for v in variants:
                r = by_variant.get(v)
                e = (r.image_error(choice[0]) or {}) if r is not None and r.ok else {}
                d[f"{v}.{m}"] = e.get(m)
        row += times + rates + (errs if choice else [])
        rows.append(row)
        data.append(d)
    swept = ", ".join(AXIS_CAPTION.get(a, a) for a in axes)
    caption = (f"Time, rays per second and error against {swept} "
               f"({_axes_caption(group, axes)}); {time_description(opts)}; rays per second as "
               f"the runner measured them (median kernel time for GPU variants where measured, "
               f"else median wall time).")
    if choice:
        caption += (f" Error: {error_label(choice)}"
                    + (" (mean HDR-FLIP, NVIDIA flip-evaluator)" if choice[1] == "flip_mean"
                       else " (linear radiance)") + ".")
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title=f"Sweep: {swept}", caption=caption, columns=columns, rows=rows,
                 data=data, notes=notes, kind="sweep-" + "-".join(axes), records=list(group))


def summary_table(results: Results, group: list[Record], axes: list[str], opts: Options,
                  key: str, metric: str | None = None) -> Table:
    """The headline: per point (the swept values down the rows; an unswept group has one row
    per point), per variant its median time with the noise, its speed-up against the baseline
    variant at that point, and its error."""
    variants = _variants_in(results, group)
    base_name = _baseline(results, opts)
    choice = error_choice(group, metric)
    label_keys = axes or [k for k in varying_keys(group) if k != "variant"]
    rows_by = _rows_by_axes(group, label_keys)
    columns = [Column(AXIS_SHORT.get(a, a)) for a in label_keys] or [Column("Point", False)]
    sub = ["Time", "\u00d7"] + ([error_label(choice).split(" vs ")[0]] if choice else [])
    for v in variants:
        columns += [Column(h, group=v) for h in sub]
    rows, data, classes = [], [], {}
    for i, (values, by_variant) in enumerate(rows_by):
        row = [units.param(v) for v in values] if label_keys else ["(the one point)"]
        d: dict[str, Any] = dict(zip(label_keys, values))
        base = by_variant.get(base_name)
        base_t = base.time(opts.time).get(opts.stat) if base is not None and base.ok else None
        best, best_t = None, None
        for v in variants:
            r = by_variant.get(v)
            if r is None or not r.ok:
                row += ["failed" if r is not None else units.MISSING] + \
                    [units.MISSING] * (len(sub) - 1)
                d.update({f"{v}.status": "failed" if r is not None else "not run"})
                continue
            t = r.time(opts.time)
            value = t.get(opts.stat)
            noise = rel_noise(t)
            speedup = base_t / value if base_t and value else None
            ev = error_value(r, choice)
            row += [f"{units.time(value)} \u00b1{units.sig(noise * 100, 2)}%",
                    units.speedup(speedup)] + ([units.sig(ev) if ev is not None
                                                else units.MISSING] if choice else [])
            d.update({f"{v}.status": "ok", f"{v}.{opts.stat}_ms": value,
                      f"{v}.rel_noise": round(noise, 6), f"{v}.speedup": speedup})
            if choice:
                d[f"{v}.{choice[1]}"] = ev
            if best_t is None or value < best_t:
                best, best_t = v, value
        if best is not None:
            col = len(row) - len(variants) * len(sub) + variants.index(best) * len(sub)
            classes[(i, col)] = "best"
            classes[(i, col + 1)] = "best"
            d["fastest"] = best
        rows.append(row)
        data.append(d)
    what = (f"against {', '.join(AXIS_CAPTION.get(a, a) for a in axes)}" if axes
            else "at each point")
    caption = (f"Time, speed-up and error {what} ({_axes_caption(group, axes) if axes else describe_point(group[0].params, ['variant'] + label_keys)}): "
               f"{time_description(opts)} \u00b1 standard deviation over median; \u00d7: "
               f"speed-up, {base_name}'s time / the variant's at the same point"
               + (f"; {error_label(choice)}" + (" (mean HDR-FLIP)" if choice[1] == "flip_mean"
                                                 else "") if choice else "")
               + ". The fastest at each point is marked.")
    hw = hardware_line(results, group)
    if hw:
        caption += f" {hw}."
    return Table(key=key, title="Summary", caption=caption, columns=columns, rows=rows,
                 data=data, kind="summary", cell_classes=classes, records=list(group))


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


def summary_tables(results: Results, opts: Options | None = None,
                   metric: str | None = None) -> list[Table]:
    """The headline tables: one per sweep, and one per group of points no sweep covers."""
    opts = opts or Options()
    keys = varying_keys(results.records)
    out = []
    for g, axes in sweep_sets(results.records):
        s = slug(g[0].params, [k for k in keys if k not in axes])
        out.append(summary_table(results, g, axes, opts, key="summary" + (f"-{s}" if s else ""),
                                 metric=metric))
    return out


def build_tables(results: Results, opts: Options | None = None,
                 metric: str | None = None, summaries: bool = False) -> list[Table]:
    """Table 2 per unswept point, Table 1 per point with metrics, one table per sweep, the
    failed points; with `summaries`, the summary tables first."""
    opts = opts or Options()
    check_options(results, opts)
    tables: list[Table] = summary_tables(results, opts, metric) if summaries else []
    keys = varying_keys(results.records)
    sets = sweep_sets(results.records)
    swept = {id(r) for g, axes in sets if axes for r in g}
    points = group_points(results.records)
    for g in points:
        if not opts.per_point and all(id(r) in swept for r in g):
            continue
        s = slug(g[0].params, keys)
        t = table2(results, g, opts, key="table2" + (f"-{s}" if s else ""))
        t.records = list(g)
        tables.append(t)
    for g in points:
        s = slug(g[0].params, keys)
        t = table1(results, g, key="table1" + (f"-{s}" if s else ""))
        if t:
            t.records = list(g)
            tables.append(t)
        t = roofline_table(results, g, key="roofline" + (f"-{s}" if s else ""))
        if t:
            t.records = list(g)
            tables.append(t)
    for g, axes in sets:
        if not axes:
            continue
        s = slug(g[0].params, [k for k in keys if k not in axes])
        tables.append(sweep_table(results, g, axes, opts,
                                  key="sweep-" + "-".join(axes) + (f"-{s}" if s else ""),
                                  metric=metric))
    f = failures_table(results)
    if f:
        tables.append(f)
    return tables


def shared_notes(tables: list[Table]) -> list[str]:
    """Notes that two tables or more carry (a CPU variant's "hardware counters unavailable" at
    every point): said once, after the tables, instead of under each."""
    seen: dict[str, int] = {}
    for t in tables:
        for n in dict.fromkeys(t.notes):
            seen[n] = seen.get(n, 0) + 1
    return [n for n, c in seen.items() if c > 1]


# ---------------------------------------------------------------------------------------------
# Writers

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def column_header(c: Column) -> str:
    """A column's header on one line (Markdown has one header row): 'group: header'."""
    return f"{c.group}: {c.header}" if c.group else c.header


def to_markdown(tables: list[Table], heading: str | None = None,
                preamble: list[str] | None = None) -> str:
    out = []
    if heading:
        out += [f"# {heading}", ""]
    if preamble:
        out += preamble + [""]
    common = set(shared_notes(tables))
    for t in tables:
        out += [f"## {t.title}", "", t.caption, ""]
        out.append("| " + " | ".join(_md_cell(column_header(c)) for c in t.columns) + " |")
        out.append("|" + "|".join("---:" if c.numeric else ":---" for c in t.columns) + "|")
        for row in t.rows:
            out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
        notes = [n for n in t.notes if n not in common]
        if notes:
            out.append("")
            out += [f"- {n}" for n in notes]
        out.append("")
    if common:
        out += ["## Notes", "", "Notes that hold for several tables above:", ""]
        out += [f"- {n}" for n in sorted(common)] + [""]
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
                f"\\begin{{tabular}}{{{spec}}}", "\\toprule"]
        if any(c.group for c in t.columns):
            cells, rules = [], []
            for start, span, name in column_groups(t.columns):
                cells.append(f"\\multicolumn{{{span}}}{{c}}{{{latex_escape(name)}}}" if name
                             else " & ".join([""] * span))
                if name:
                    rules.append(f"\\cmidrule(lr){{{start + 1}-{start + span}}}")
            out += [" & ".join(cells) + " \\\\", " ".join(rules)]
        out += [" & ".join(latex_escape(c.header) for c in t.columns) + " \\\\", "\\midrule"]
        out += [" & ".join(latex_cell(c) for c in row) + " \\\\" for row in t.rows]
        out += ["\\bottomrule", "\\end{tabular}"]
        if t.notes:
            out.append("\\par\\footnotesize " + "; ".join(latex_escape(n) for n in t.notes))
        out += ["\\end{table}", ""]
    return "\n".join(out)


def column_groups(columns: list[Column]) -> list[tuple[int, int, str | None]]:
    """Runs of adjacent columns with one group: (first index, count, group or None)."""
    out: list[tuple[int, int, str | None]] = []
    for i, c in enumerate(columns):
        if out and out[-1][2] == c.group and c.group is not None:
            out[-1] = (out[-1][0], out[-1][1] + 1, c.group)
        else:
            out.append((i, 1, c.group))
    return out


def to_html(table: Table, skip_notes: set[str] | frozenset = frozenset(),
            css_class: str = "results", element_id: str | None = None) -> str:
    e = html.escape
    out = [f'<table class="{e(css_class)}" id="{e(element_id or table.key)}">',
           f"<caption><b>{e(table.title)}.</b> {e(table.caption)}</caption>", "<thead>"]
    grouped = any(c.group for c in table.columns)
    if grouped:
        out.append("<tr>" + "".join(
            f'<th class="group" colspan="{span}">{e(name)}</th>' if name else
            f'<th class="blank" colspan="{span}"></th>'
            for _, span, name in column_groups(table.columns)) + "</tr>")
    out.append("<tr>")
    starts = {start for start, _, name in column_groups(table.columns) if name} if grouped \
        else set()

    def cls(i: int, c: Column, extra: str = "") -> str:
        names = ["num" if c.numeric else "text"] + (["first"] if i in starts else [])
        return " ".join(names + ([extra] if extra else []))
    out += [f'<th class="{cls(i, c)}">{e(c.header)}</th>' for i, c in enumerate(table.columns)]
    out.append("</tr></thead><tbody>")
    for r, row in enumerate(table.rows):
        out.append("<tr>" + "".join(
            f'<td class="{cls(i, c, table.cell_classes.get((r, i), ""))}">{e(v)}</td>'
            for i, (c, v) in enumerate(zip(table.columns, row))) + "</tr>")
    out.append("</tbody></table>")
    notes = [n for n in table.notes if n not in skip_notes]
    if notes:
        out.append('<ul class="notes">' + "".join(f"<li>{e(n)}</li>" for n in notes) +
                   "</ul>")
    return "\n".join(out)
