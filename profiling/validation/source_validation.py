"""The report of scripts/validate-source.sh: raylab's per-source-line counters against Nsight
Compute's source page.

For each variant the work directory holds
  VARIANT.raylab.json   raylab profile --source --json (docs/results-schema.md, "Source profile
                        schema")
  VARIANT.source.csv    ncu --import R --page source --csv --print-source cuda,sass: the
                        CUDA-C lines of each profiled launch, each followed by its SASS rows
  VARIANT.sass.csv      ncu --import R --page source --csv --print-source sass (optional): every
                        SASS instruction of each launch, line information or not
  VARIANT.frame.csv     ncu --import R --page raw --csv (optional): the launches ncu profiled,
                        which each page must show as many of
  VARIANT.error         (optional) why the script could not produce the files above
Per kernel, line by line:
  - instructions executed (raylab smsp__sass_inst_executed, ncu "Instructions Executed") and
    divergent branch targets (raylab smsp__sass_branch_targets_threads_divergent, ncu "Divergent
    Branches") equal exactly on every line (SASS counters are deterministic for the same inputs),
    and the kernel's total over all PCs equal to ncu's SASS view;
  - the five lines with the most PC samples the same set in both tools (raylab's line samples,
    ncu's "Warp Stall Sampling (All Samples)"), and each of those lines' share of the kernel's
    samples within 5 percentage points.
Files are matched by path suffix (raylab records paths relative to the checkout, ncu prints
them as the compiler saw them). ncu lists an inlined instruction under every line of its
inlining stack; raylab counts it once, on the innermost line. Each instruction is counted once
here too: on the line of its listed lines that no shallower instruction also lists (the call
sites have instructions of their own one level up), and where that leaves several, on the one
raylab has (the report says how many went which way).

Exit status: 0 every check passes, 1 a check fails, 2 bad input (the report names the file and
what is wrong).

Helpers for the script (each exits 2 on bad input):
  --sampling-interval RAYLAB.json     ncu's --warp-sampling-interval for raylab's period
  --launch-skip RAW.csv               "SKIP COUNT": the frame's launches among ncu's launches of
                                      `raylab profile --metrics none` (warm-up, then the frame)
  --check-launches RAW.csv FRAME.csv SKIP COUNT   the profiled launches are the frame's
  --count-launches RAW.csv            how many launches ncu saw
"""

import argparse
import csv
import io
import json
import math
import os
import re
import sys
from collections import defaultdict

INST = "smsp__sass_inst_executed"
DIVERGENT = "smsp__sass_branch_targets_threads_divergent"
COUNTERS = (INST, DIVERGENT)
COUNTER_TITLES = {INST: "instructions executed", DIVERGENT: "divergent branch targets"}
TOP_N = 5
SHARE_TOLERANCE_PTS = 5.0
MIN_SAMPLES = 1000  # below this many samples in a kernel, the sampling checks are not judged
MAX_LISTED = 40  # differing lines listed per counter

# Column names, first match wins, compared without case. The first of each is what ncu
# 2025.3 prints with the default --print-metric-name label; the others are the metric names
# (--print-metric-name name) and older labels.
COLUMNS = {
    "line": ("Line No", "Line", "# Line", "Line Number", "Source Line"),
    "address": ("Address", "# Address", "PC", "Address (SASS)"),
    "file": ("File", "File Path", "File Name", "Source File"),
    "code": ("Source", "# Source", "CUDA", "Source (CUDA)"),
    INST: ("Instructions Executed", "inst_executed", "smsp__sass_inst_executed",
           "smsp__sass_inst_executed.sum"),
    DIVERGENT: ("Divergent Branches", "smsp__sass_branch_targets_threads_divergent",
                "smsp__sass_branch_targets_threads_divergent.sum",
                "smsp__branch_targets_threads_divergent",
                "smsp__branch_targets_threads_divergent.sum"),
    "samples": ("Warp Stall Sampling (All Samples)", "# Samples", "smsp__pcsamp_sample_count",
                "Sampling Data (All)"),
}
METRIC_KEYS = (INST, DIVERGENT, "samples")
FILE_BANNERS = ("file path", "file name", "file")
FUNCTION_BANNERS = ("function name", "kernel name", "function")


class BadInput(Exception):
    """Input that cannot be compared; the message names the file and what is wrong."""


# ---------------------------------------------------------------------------------------------
# ncu's source page

class NcuLaunch:
    """One profiled launch on ncu's source page: its SASS rows by address, each with the
    (file, line) rows it is listed under, in order, and ncu's own per-line rows."""

    def __init__(self, function):
        self.function = function
        self.blocks = set()  # files (or None) whose block has been read for this launch
        self.sass = {}  # address -> {"values": {key: float}, "locs": [(file, line)], "text"}
        self.line_rows = {}  # (file, line) -> {"values": {key: float}, "code": str}


def _norm(name):
    return re.sub(r"\s+", " ", name.strip().lower())


def _find(header, key):
    cells = [_norm(c) for c in header]
    for alias in COLUMNS[key]:
        if _norm(alias) in cells:
            return cells.index(_norm(alias))
    return None


def _is_header(cells):
    return _find(cells, "address") is not None and any(
        _find(cells, k) is not None for k in METRIC_KEYS)


def _columns(header, path, need_line):
    cols = {k: _find(header, k) for k in COLUMNS}
    required = ["address", *METRIC_KEYS] + (["line"] if need_line else [])
    for key in required:
        if cols[key] is None:
            raise BadInput(
                f"{path}: ncu's source page has no column '{COLUMNS[key][0]}' (looked for "
                f"{', '.join(repr(a) for a in COLUMNS[key])}; the header is "
                f"{', '.join(repr(c) for c in header)})")
    cols["header"] = [c.strip() for c in header]
    return cols


def _number(cell, path, row_no, column):
    text = cell.strip().replace(",", "").replace(" ", "")
    if text in ("", "-", "--", "n/a", "N/A"):
        return 0.0
    try:
        value = float(text)
    except ValueError:
        raise BadInput(f"{path}, row {row_no}: column '{column}' holds {cell!r}, not a number")
    if not math.isfinite(value):
        raise BadInput(f"{path}, row {row_no}: column '{column}' holds {cell!r}")
    return value


def _is_address(cell):
    return re.fullmatch(r"0[xX][0-9a-fA-F]+", cell.strip()) is not None


def parse_ncu_source(text, path, need_line=True):
    """The launches of ncu's source page CSV, in order ([NcuLaunch]). Accepts the per-file
    blocks ncu 2025.3 prints ("File Path" and "Function Name" rows, then a header, then each
    CUDA line with its SASS rows below it) and a table with a File column; the SASS view
    (need_line=False) has "Kernel Name" rows and no line column. A launch ends where the
    function changes or a file's block comes again."""
    rows = list(csv.reader(io.StringIO(text)))
    cols = None
    cur_file, cur_func, cur_line = None, None, None
    pending = True  # a banner or header since the last data row: resolve the launch again
    launches, cur, errors = [], None, []
    for row_no, row in enumerate(rows, 1):
        cells = [c.strip() for c in row]
        if not any(cells):
            continue
        first = cells[0]
        if first.startswith("=="):  # ==PROF==, ==WARNING==, ==ERROR== lines
            if first.startswith("==ERROR=="):
                errors.append(first)
            continue
        filled = [c for c in cells if c]
        lowered = _norm(first)
        if lowered in FILE_BANNERS and len(filled) <= 2 and not _is_header(cells):
            cur_file = cells[1] if len(cells) > 1 else ""
            cur_line, pending = None, True
            continue
        if lowered in FUNCTION_BANNERS and len(filled) <= 2 and not _is_header(cells):
            cur_func = cells[1] if len(cells) > 1 else ""
            cur_line, pending = None, True
            continue
        if _is_header(cells):
            cols = _columns(cells, path, need_line)
            pending = True
            continue
        if cols is None:
            continue  # text before the first table
        cell = lambda key: row[cols[key]].strip() if cols[key] is not None and cols[key] < len(
            row) else ""
        if pending:
            block = cur_file if cols["file"] is None else None
            if (cur is None or (cur_func is not None and cur_func != cur.function)
                    or block in cur.blocks):
                cur = NcuLaunch(cur_func)
                launches.append(cur)
            cur.blocks.add(block)
            pending = False
        file = cell("file") if cols["file"] is not None else cur_file
        line_text = cell("line")
        if line_text.isdigit():
            cur_line = int(line_text)
        address = cell("address")
        values = None
        if _is_address(address) or (line_text.isdigit() and address in ("", "-")):
            values = {k: _number(cell(k), path, row_no, cols["header"][cols[k]])
                      for k in METRIC_KEYS}
        if _is_address(address):
            key = address.lower()
            loc = (file, cur_line) if cols["line"] is not None and cur_line is not None else None
            entry = cur.sass.get(key)
            if entry is None:
                entry = cur.sass[key] = {"values": values, "locs": []}
            elif entry["values"] != values:
                raise BadInput(
                    f"{path}, row {row_no}: address {address} of "
                    f"{cur.function or 'the kernel'} is listed twice with different values "
                    f"({entry['values']} and {values}): two launches read as one?")
            if loc is not None and loc not in entry["locs"]:
                entry["locs"].append(loc)
        elif values is not None:
            cur.line_rows[(file, cur_line)] = {"values": values, "code": cell("code")}
    if cols is None:
        what = "; ".join(errors) or "; ".join(
            ",".join(r)[:120] for r in rows[:3] if any(r)) or "it is empty"
        raise BadInput(f"{path}: no source-page table (a header row naming 'Address' and the "
                       f"metric columns) in ncu's output: {what}")
    if not any(launch.sass for launch in launches):
        raise BadInput(f"{path}: ncu's source page lists no SASS instruction rows"
                       + (f" ({'; '.join(errors)})" if errors else ""))
    if need_line and not any(e["locs"] for launch in launches for e in launch.sass.values()):
        raise BadInput(f"{path}: no SASS row of ncu's source page sits under a CUDA source "
                       f"line (was the source page exported with --print-source cuda,sass, "
                       f"from a build with -lineinfo?)")
    return launches


# ---------------------------------------------------------------------------------------------
# raylab's source profile

def load_raylab(path):
    try:
        with open(path) as f:
            doc = json.load(f)
    except OSError as e:
        raise BadInput(f"{path}: cannot read ({e.strerror})")
    except json.JSONDecodeError as e:
        raise BadInput(f"{path}: not JSON ({e})")
    if not isinstance(doc, dict) or doc.get("schema") != "raylab-source-profile":
        raise BadInput(f"{path}: not a raylab source profile (schema is "
                       f"{doc.get('schema') if isinstance(doc, dict) else None!r}, "
                       f"expected 'raylab-source-profile')")
    if doc.get("schema_version") != 1:
        raise BadInput(f"{path}: schema_version {doc.get('schema_version')!r}, this reads 1")
    kernels = doc.get("kernels")
    if not isinstance(kernels, list):
        raise BadInput(f"{path}: no 'kernels' list")
    for i, k in enumerate(kernels):
        if not isinstance(k, dict) or not isinstance(k.get("name"), str):
            raise BadInput(f"{path}: kernels[{i}] has no 'name'")
        if not isinstance(k.get("lines"), list):
            raise BadInput(f"{path}: kernels[{i}] ({k['name']}) has no 'lines' list")
        for j, line in enumerate(k["lines"]):
            if not isinstance(line, dict) or not isinstance(line.get("file"), str) or \
                    not isinstance(line.get("line"), int):
                raise BadInput(f"{path}: kernels[{i}].lines[{j}] lacks 'file' or 'line'")
    return doc


# ---------------------------------------------------------------------------------------------
# matching files, kernels and instructions

def _parts(path):
    p = path.replace("\\", "/")
    p = os.path.normpath(p).replace("\\", "/") if p else p
    return [c for c in p.split("/") if c not in ("", ".", "..")]


def _suffix_score(a, b):
    """How many trailing path components a and b share, when one is a suffix of the other;
    0 otherwise."""
    pa, pb = _parts(a), _parts(b)
    n = 0
    while n < min(len(pa), len(pb)) and pa[-1 - n] == pb[-1 - n]:
        n += 1
    return n if n and n == min(len(pa), len(pb)) else 0


def match_file(ncu_file, raylab_files, path):
    """The raylab file ncu_file names (longest common path suffix), or ncu_file itself when
    raylab has none; BadInput when two raylab files fit equally."""
    if not ncu_file:
        return ncu_file
    scored = [(f, _suffix_score(ncu_file, f)) for f in sorted(set(raylab_files))]
    best = max((s for _, s in scored), default=0)
    if best == 0:
        return "/".join(_parts(ncu_file)) if not ncu_file.startswith("/") else ncu_file
    fits = sorted(f for f, s in scored if s == best)
    if len(fits) > 1:
        raise BadInput(f"{path}: ncu's file {ncu_file} fits raylab's {' and '.join(fits)} "
                       f"equally (match by path suffix is ambiguous)")
    return fits[0]


def _short(name):
    """raylab's kernel name for a demangled one (as profiling/activity_trace.cpp's
    short_kernel_name cuts it): the parameter list, return type and namespaces cut at template
    depth 0. 'void ns::(anonymous namespace)::f<3u>(const A *, int)' -> 'f<3u>'."""
    s, depth, start, anonymous = name.strip(), 0, 0, "(anonymous namespace)"
    i = 0
    while i < len(s):
        c = s[i]
        if c == "<":
            depth += 1
        elif c == ">" and depth > 0:
            depth -= 1
        elif depth == 0:
            if s.startswith(anonymous, i):
                i += len(anonymous)
                continue
            if c == "(" and i > 0:
                s = s[:i]
                break
            if c == " ":
                start = i + 1
            elif c == ":" and s[i + 1:i + 2] == ":":
                start = i + 2
        i += 1
    return s[start:] if start < len(s) else s


def _base(name):
    """The bare identifier: 'void ns::f<(X)3>(int)' -> 'f'."""
    out, depth = [], 0
    for ch in _short(name):
        depth += {"<": 1, ">": -1}.get(ch, 0)
        if depth == 0 and ch not in "<>":
            out.append(ch)
    return "".join(out).strip()


def match_kernels(raylab_kernels, ncu_names):
    """{raylab kernel name: ncu function name} for every raylab kernel ncu shows, by the
    mangled name, the name, the demangled name cut as raylab cuts it, then the bare identifier
    (when that is unique on both sides)."""
    result, taken = {}, set()
    tests = (lambda k, n: n == k.get("function"),
             lambda k, n: n == k["name"],
             lambda k, n: _short(n) == _short(k["name"]),
             lambda k, n: _base(n) == _base(k["name"]) and
             sum(_base(m) == _base(k["name"]) for m in ncu_names) == 1 and
             sum(_base(j["name"]) == _base(k["name"]) for j in raylab_kernels) == 1)
    for test in tests:
        for k in raylab_kernels:
            if k["name"] in result:
                continue
            fits = [n for n in ncu_names if n not in taken and n is not None and test(k, n)]
            if len(fits) == 1:
                result[k["name"]] = fits[0]
                taken.add(fits[0])
    return result


def attribute(launches, file_of, raylab_lines):
    """Per (file, line), ncu's counters with each instruction counted once, and how the
    instructions listed under several lines were placed: {"several", "structure", "raylab",
    "order"}. file_of maps ncu's file names to raylab's."""
    per_line = defaultdict(lambda: dict.fromkeys(METRIC_KEYS, 0.0))
    stats = dict.fromkeys(("instructions", "several", "structure", "raylab", "order"), 0)
    for launch in launches:
        locs = {}
        for address, entry in launch.sass.items():
            mapped = []
            for f, line in entry["locs"]:
                loc = (file_of(f), line)
                if loc not in mapped:
                    mapped.append(loc)
            locs[address] = mapped
        sets = {frozenset(v) for v in locs.values() if v}
        for address, entry in launch.sass.items():
            where = locs[address]
            if not where:
                continue  # no line information: raylab's "unattributed"
            stats["instructions"] += 1
            chosen = where[0]
            if len(where) > 1:
                stats["several"] += 1
                s = frozenset(where)
                shallower = set().union(*(t for t in sets if t < s))
                candidates = [loc for loc in where if loc not in shallower] or where
                known = [loc for loc in candidates if loc in raylab_lines]
                if len(candidates) == 1:
                    chosen, how = candidates[0], "structure"
                elif len(known) == 1:
                    chosen, how = known[0], "raylab"
                else:
                    chosen, how = candidates[0], "order"
                stats[how] += 1
            for k in METRIC_KEYS:
                per_line[chosen][k] += entry["values"][k]
    return dict(per_line), stats


def line_row_check(launches, file_of):
    """ncu's own CUDA-line rows against the sum of the SASS rows listed under them:
    (lines that agree, lines compared). A row includes its inlined callees."""
    sums = defaultdict(float)
    rows = {}
    for i, launch in enumerate(launches):
        for entry in launch.sass.values():
            for f, line in entry["locs"]:
                sums[(i, file_of(f), line)] += entry["values"][INST]
        for (f, line), r in launch.line_rows.items():
            rows[(i, file_of(f), line)] = r["values"][INST]
    agree = sum(1 for k, v in rows.items() if v == sums.get(k, 0.0))
    return agree, len(rows)


# ---------------------------------------------------------------------------------------------
# the comparison

TOTAL = ("kernel total over all PCs", None)  # the row of the per-line table for the totals


def _loc_text(loc):
    return loc[0] if loc == TOTAL else f"{loc[0]}:{loc[1]}"


def _fmt(x):
    if isinstance(x, float) and x.is_integer():
        x = int(x)
    return f"{x:,}" if isinstance(x, int) else f"{x:.6g}"


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def top_lines(samples, n=TOP_N):
    ranked = sorted((k for k, v in samples.items() if v > 0), key=lambda k: (-samples[k], k))
    return ranked[:n]


def compare_kernel(rk, launches, sass_launches, ncu_name, path, min_samples, raylab_doc):
    """One kernel: {"checks": {name: (ok, summary)}, "details": [markdown lines]}; ok is
    True, False or None (not judged)."""
    raylab_files = sorted({line["file"] for line in rk["lines"]})
    files = {}

    def file_of(f):
        if f not in files:
            files[f] = match_file(f, raylab_files, path)
        return files[f]

    ours = {}
    for line in rk["lines"]:
        loc = (line["file"], line["line"])
        counters = line.get("counters") or {}
        entry = ours.setdefault(loc, {INST: 0.0, DIVERGENT: 0.0, "samples": 0.0, "code": ""})
        for k in COUNTERS:
            entry[k] += float(counters.get(k) or 0)
        entry["samples"] += float(line.get("samples") or 0)
        entry["code"] = entry["code"] or (line.get("code") or "")
    for launch in launches:
        for entry in launch.sass.values():
            for f, _ in entry["locs"]:
                file_of(f)
    theirs, stats = attribute(launches, file_of, set(ours))
    agree, rows_compared = line_row_check(launches, file_of)
    code = {}
    for launch in launches:
        for (f, line), r in launch.line_rows.items():
            code.setdefault((file_of(f), line), r["code"])
    for loc, entry in ours.items():
        if entry["code"]:
            code[loc] = entry["code"]
    code = {loc: text.strip() for loc, text in code.items()}

    checks, details = {}, []
    sass = raylab_doc.get("sass") or {}
    sampling = raylab_doc.get("sampling") or {}
    unsupported = set(sass.get("unsupported") or [])
    keys = sorted(set(ours) | set(theirs), key=lambda k: (str(k[0]), k[1]))
    file_pairs = sorted((f, m) for f, m in files.items() if f)
    details += [f"ncu's function: `{ncu_name}`; {len(launches)} "
                f"launch{'' if len(launches) == 1 else 'es'}; files matched: " + (
        ", ".join(f"`{f}` = `{m}`" if f != m else f"`{f}` (no raylab line)"
                  for f, m in file_pairs) or "none") + ".", "",
                f"Instructions listed under several lines (inlined code): {stats['several']} of "
                f"{stats['instructions']}; placed on the innermost line by the address sets: "
                f"{stats['structure']}, by raylab's lines: {stats['raylab']}, by order "
                f"(ambiguous): {stats['order']}. ncu's own CUDA-line rows equal the sum of the "
                f"instructions listed under them on {agree} of {rows_compared} lines.", ""]
    own_check = raylab_doc.get("check") or {}
    if own_check:
        details += [f"raylab's own check (per-line sums against the kernel-level counters): "
                    f"{own_check.get('status', '?')}"
                    + (f" ({own_check['reason']})" if own_check.get("reason") else "") + ".", ""]

    # SASS counters, line by line.
    total_rows = {}
    if sass_launches is not None:
        for k in COUNTERS:
            total_rows[k] = sum(e["values"][k] for launch in sass_launches
                                for e in launch.sass.values())
    for k in COUNTERS:
        title = COUNTER_TITLES[k]
        if sass.get("status", "ok") != "ok":
            checks[k] = (False, f"FAIL (raylab's SASS counters {sass.get('status')}: "
                                f"{sass.get('reason', '')})")
            continue
        if k in unsupported:
            checks[k] = (False, f"FAIL (raylab lists {k} as unsupported)")
            continue
        diffs = [(loc, ours.get(loc, {}).get(k, 0.0), theirs.get(loc, {}).get(k, 0.0))
                 for loc in keys]
        compared = [d for d in diffs if d[1] or d[2]]
        bad = [d for d in compared if d[1] != d[2]]
        scope = f"{len(compared)} lines"
        rk_total = (rk.get("totals") or {}).get(k)
        if k in total_rows and rk_total is not None:
            if float(rk_total) != total_rows[k]:
                bad.append((TOTAL, float(rk_total), total_rows[k]))
            scope += " and the kernel total"
        checks[k] = (not bad, f"pass ({scope}, {_fmt(float(rk_total))} in all)"
                     if not bad and rk_total is not None else f"pass ({scope})" if not bad else
                     f"FAIL ({len(bad)} differ, of {scope}; first {_loc_text(bad[0][0])})")
        if bad:
            details += [f"Lines whose {title} differ ({len(bad)}"
                        + (f", first {MAX_LISTED} listed" if len(bad) > MAX_LISTED else "")
                        + "):", "", "| line | code | raylab | ncu | raylab - ncu |",
                        "|---|---|---|---|---|"]
            for loc, a, b in bad[:MAX_LISTED]:
                details.append(f"| {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
                               f"{_fmt(a)} | {_fmt(b)} | {_fmt(a - b)} |")
            details.append("")
    busiest = sorted(keys, key=lambda loc: (-theirs.get(loc, {}).get(INST, 0.0), loc))[:10]
    if busiest:
        details += ["Lines with the most instructions executed (ncu):", "",
                    "| line | code | raylab inst | ncu inst | raylab divergent | ncu divergent |",
                    "|---|---|---|---|---|---|"]
        for loc in busiest:
            a, b = ours.get(loc, {}), theirs.get(loc, {})
            details.append(f"| {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
                           f"{_fmt(a.get(INST, 0.0))} | {_fmt(b.get(INST, 0.0))} | "
                           f"{_fmt(a.get(DIVERGENT, 0.0))} | {_fmt(b.get(DIVERGENT, 0.0))} |")
        details.append("")

    # PC sampling: the top five lines and their shares.
    r_samples = {loc: e["samples"] for loc, e in ours.items()}
    n_samples = {loc: e["samples"] for loc, e in theirs.items()}
    r_total, n_total = sum(r_samples.values()), sum(n_samples.values())
    unattributed = (rk.get("unattributed") or {}).get("samples", 0)
    if sampling.get("status", "ok") != "ok":
        fail = (False, f"FAIL (raylab's sampling {sampling.get('status')}: "
                       f"{sampling.get('reason', '')})")
        checks["top"] = checks["shares"] = fail
        return {"checks": checks, "details": details}
    if max(r_total, n_total) < min_samples:
        na = (None, f"n/a ({_fmt(r_total)} raylab and {_fmt(n_total)} ncu samples, fewer than "
                    f"{min_samples})")
        checks["top"] = checks["shares"] = na
        return {"checks": checks, "details": details}
    if not r_total or not n_total:
        fail = (False, f"FAIL ({_fmt(r_total)} raylab and {_fmt(n_total)} ncu samples on lines)")
        checks["top"] = checks["shares"] = fail
        return {"checks": checks, "details": details}
    r_top, n_top = top_lines(r_samples), top_lines(n_samples)

    def at_cut(samples, top, loc):  # tied with the last of a top five: either may be in it
        return len(top) == TOP_N and samples.get(loc, 0.0) == samples[top[-1]] > 0

    only_r = [loc for loc in r_top if loc not in n_top and not at_cut(n_samples, n_top, loc)]
    only_n = [loc for loc in n_top if loc not in r_top and not at_cut(r_samples, r_top, loc)]
    share = lambda samples, total, loc: 100.0 * samples.get(loc, 0.0) / total
    union = n_top + [loc for loc in r_top if loc not in n_top]
    worst = max(abs(share(r_samples, r_total, loc) - share(n_samples, n_total, loc))
                for loc in union)
    checks["top"] = ((not only_r and not only_n),
                     "pass" if not only_r and not only_n else
                     "FAIL (" + "; ".join(
                         ([f"raylab only: {', '.join(_loc_text(x) for x in only_r)}"]
                          if only_r else []) +
                         ([f"ncu only: {', '.join(_loc_text(x) for x in only_n)}"]
                          if only_n else [])) + ")")
    checks["shares"] = (worst <= SHARE_TOLERANCE_PTS,
                        f"{'pass' if worst <= SHARE_TOLERANCE_PTS else 'FAIL'} "
                        f"(max {worst:.2f} pt)")
    details += [f"PC samples on lines: raylab {_fmt(r_total)} (plus {_fmt(unattributed)} "
                f"unattributed), ncu {_fmt(n_total)}. Shares are of each tool's samples on "
                f"lines; tolerance {SHARE_TOLERANCE_PTS:g} points.", "",
                "| ncu rank | line | code | ncu samples | ncu share | raylab samples | "
                "raylab share | difference | raylab rank |",
                "|---|---|---|---|---|---|---|---|---|"]
    for loc in union:
        n_rank = n_top.index(loc) + 1 if loc in n_top else "-"
        r_rank = r_top.index(loc) + 1 if loc in r_top else "-"
        d = share(r_samples, r_total, loc) - share(n_samples, n_total, loc)
        details.append(
            f"| {n_rank} | {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
            f"{_fmt(n_samples.get(loc, 0.0))} | {share(n_samples, n_total, loc):.2f}% | "
            f"{_fmt(r_samples.get(loc, 0.0))} | {share(r_samples, r_total, loc):.2f}% | "
            f"{d:+.2f} pt{'' if abs(d) <= SHARE_TOLERANCE_PTS else ' (past)'} | {r_rank} |")
    details.append("")
    return {"checks": checks, "details": details}


CHECKS = (("kernels", "kernels"), (INST, "instructions executed, per line"),
          (DIVERGENT, "divergent branch targets, per line"),
          ("top", f"top {TOP_N} sampled lines"),
          ("shares", f"sample shares (±{SHARE_TOLERANCE_PTS:g} pt)"))


def compare_variant(work, variant, min_samples=MIN_SAMPLES):
    """{"checks": {name: (ok, summary)}, "details": [...], "header": str}; BadInput when a file
    is missing or does not read."""
    error = os.path.join(work, f"{variant}.error")
    if os.path.exists(error):
        with open(error, errors="replace") as f:
            raise BadInput(f"{variant}: the script could not run it: {f.read().strip()}")
    rpath = os.path.join(work, f"{variant}.raylab.json")
    cpath = os.path.join(work, f"{variant}.source.csv")
    spath = os.path.join(work, f"{variant}.sass.csv")
    doc = load_raylab(rpath)
    try:
        with open(cpath, errors="replace") as f:
            text = f.read()
    except OSError as e:
        raise BadInput(f"{cpath}: cannot read ({e.strerror})")
    launches = parse_ncu_source(text, cpath)
    sass_launches = None
    if os.path.exists(spath):
        with open(spath, errors="replace") as f:
            sass_launches = parse_ncu_source(f.read(), spath, need_line=False)
    if doc.get("variant") not in (None, variant):
        raise BadInput(f"{rpath}: profile of variant {doc.get('variant')!r}, not {variant!r}")

    names = []
    for launch in launches:
        if launch.function not in names:
            names.append(launch.function)
    if names == [None] and len(doc["kernels"]) == 1:
        mapping = {doc["kernels"][0]["name"]: None}  # no function rows: one kernel each side
    else:
        mapping = match_kernels(doc["kernels"], names)
    sass_names = []
    for launch in sass_launches or []:
        if launch.function not in sass_names:
            sass_names.append(launch.function)
    sass_mapping = match_kernels(doc["kernels"], sass_names) if sass_launches else {}
    if sass_names == [None] and len(doc["kernels"]) == 1:
        sass_mapping = {doc["kernels"][0]["name"]: None}

    # The launches read from each page against those ncu profiled (its raw page), per kernel:
    # a block split wrongly would count a launch twice.
    fpath = os.path.join(work, f"{variant}.frame.csv")
    if os.path.exists(fpath):
        with open(fpath, errors="replace") as f:
            profiled = [name for _, name in ncu_raw_launches(f.read(), fpath)]
        by_raw = match_kernels(doc["kernels"], list(dict.fromkeys(profiled)))
        for k in doc["kernels"]:
            if k["name"] not in by_raw:
                continue
            want = profiled.count(by_raw[k["name"]])
            for page, page_map, found in ((cpath, mapping, launches),
                                          (spath, sass_mapping, sass_launches or [])):
                if k["name"] not in page_map or (page == spath and sass_launches is None):
                    continue
                got = sum(1 for launch in found if launch.function == page_map[k["name"]])
                if got != want:
                    raise BadInput(f"{page}: read as {got} launch(es) of {k['name']}, but ncu "
                                   f"profiled {want} ({fpath})")
    missing = [k["name"] for k in doc["kernels"] if k["name"] not in mapping]
    extra = [n for n in names if n not in mapping.values()]
    checks = {"kernels": (not missing and not extra,
                          f"{'pass' if not missing and not extra else 'FAIL'} "
                          f"({len(mapping)} matched"
                          + (f"; raylab only: {', '.join(missing)}" if missing else "")
                          + (f"; ncu only: {', '.join(str(n) for n in extra)}" if extra else "")
                          + ")")}
    details = [f"## {variant}", ""]
    sass, sampling = doc.get("sass") or {}, doc.get("sampling") or {}
    details += [f"raylab: SASS counters {sass.get('status', '?')}"
                + (f" ({sass['reason']})" if sass.get("reason") else "")
                + f", sampling {sampling.get('status', '?')}"
                + (f" ({sampling['reason']})" if sampling.get("reason") else "")
                + (f", period {sampling['period_cycles']} cycles" if sampling.get(
                    "period_cycles") else "")
                + (f", {sampling.get('dropped')} dropped" if sampling.get("dropped") else "")
                + (", hardware buffer full" if sampling.get("hardware_buffer_full") else "")
                + f"; GPU {doc.get('gpu', '?')}, commit {doc.get('git_commit', '?')}.", ""]
    per_kernel = []
    for rk in doc["kernels"]:
        if rk["name"] not in mapping:
            details += [f"### kernel {rk['name']}", "", "Not on ncu's source page.", ""]
            continue
        mine = [launch for launch in launches if launch.function == mapping[rk["name"]]]
        their_sass = None
        if sass_launches is not None and rk["name"] in sass_mapping:
            their_sass = [launch for launch in sass_launches
                          if launch.function == sass_mapping[rk["name"]]]
        result = compare_kernel(rk, mine, their_sass, mapping[rk["name"]], cpath, min_samples,
                                doc)
        per_kernel.append((rk["name"], result))
        details += [f"### kernel {rk['name']}", ""]
        details += [f"- {title}: {result['checks'][key][1]}" for key, title in CHECKS
                    if key in result["checks"]] + [""]
        details += result["details"]
    for key, _ in CHECKS[1:]:
        results = [(name, r["checks"][key]) for name, r in per_kernel if key in r["checks"]]
        if not results:
            checks[key] = (False, "FAIL (no kernel compared)")
        elif len(results) == 1:
            checks[key] = results[0][1]
        else:
            failed = [name for name, (ok, _) in results if ok is False]
            judged = [name for name, (ok, _) in results if ok is not None]
            ok = False if failed else True if judged else None
            checks[key] = (ok, f"FAIL ({', '.join(failed)})" if failed else
                           f"pass ({len(judged)} kernels)" if judged else "n/a")
    return {"checks": checks, "details": details}


def build_report(work, variants, header, min_samples=MIN_SAMPLES):
    """(markdown, failures, errors)."""
    verdict = ["| variant | " + " | ".join(title for _, title in CHECKS) + " |",
               "|---|" + "---|" * len(CHECKS)]
    details, failures, errors = [], [], []
    for v in variants:
        try:
            result = compare_variant(work, v, min_samples)
        except BadInput as e:
            errors.append(str(e))
            verdict.append(f"| {v} | " + " | ".join(["not compared"] * len(CHECKS)) + " |")
            details += [f"## {v}", "", f"Not compared (bad input): {_cell(e)}", ""]
            continue
        cells = []
        for key, title in CHECKS:
            ok, summary = result["checks"][key]
            cells.append(_cell(summary))
            if ok is False:
                failures.append(f"{v}: {title}: {summary}")
        verdict.append(f"| {v} | " + " | ".join(cells) + " |")
        details += result["details"]
    status = ("BAD INPUT" if errors else "FAIL" if failures else "PASS")
    out = ["# Source-level validation: raylab profile --source against Nsight Compute", "",
           f"**Verdict: {status}**" + (
               f" ({len(failures)} check(s) failed)" if failures and not errors else
               f" ({len(errors)} variant(s) could not be compared)" if errors else
               " (every check of every variant)"), "",
           *verdict, ""]
    if errors:
        out += ["Not compared:", "", *[f"- {_cell(e)}" for e in errors], ""]
    if failures:
        out += ["Failed:", "", *[f"- {_cell(f)}" for f in failures], ""]
    if header:
        out += [header, ""]
    out += [f"Checks, per kernel: instructions executed and divergent branch targets equal on "
            f"every source line (ncu's \"Instructions Executed\" and \"Divergent Branches\" "
            f"against raylab's smsp__sass_inst_executed and "
            f"smsp__sass_branch_targets_threads_divergent, and the kernel totals over all PCs "
            f"against ncu's SASS view); the {TOP_N} lines with the most PC samples the same set "
            f"(ncu's \"Warp Stall Sampling (All Samples)\"), each line's share within "
            f"{SHARE_TOLERANCE_PTS:g} points; kernels with fewer than {min_samples} samples are "
            f"not judged on sampling. Files are matched by path suffix; each inlined instruction "
            f"counts once, on its innermost line.", "", *details]
    return "\n".join(out) + "\n", failures, errors


# ---------------------------------------------------------------------------------------------
# helpers for scripts/validate-source.sh

def sampling_interval(path):
    """ncu's --warp-sampling-interval value for raylab's sampling period (2^(5 + value)
    cycles), or 'auto' when raylab has none."""
    doc = load_raylab(path)
    sampling = doc.get("sampling") or {}
    cycles = sampling.get("period_cycles")
    if sampling.get("status") != "ok" or not isinstance(cycles, int) or cycles <= 0:
        return "auto"
    exponent = cycles.bit_length() - 1
    if cycles != 1 << exponent or not 5 <= exponent <= 36:
        raise BadInput(f"{path}: sampling.period_cycles {cycles} is not 2^(5 + n), n in 0..31 "
                       f"(ncu's --warp-sampling-interval)")
    return str(exponent - 5)


def ncu_raw_launches(text, path):
    """[(ID, kernel name)] in order, from ncu --page raw --csv (or --page details --csv)."""
    rows = [r for r in csv.reader(io.StringIO(text)) if r]
    at = next((i for i, r in enumerate(rows)
               if "ID" in [c.strip() for c in r] and "Kernel Name" in [c.strip() for c in r]),
              None)
    if at is None:
        what = next((r[0] for r in rows if r[0].startswith("==ERROR==")), None)
        raise BadInput(f"{path}: no header with 'ID' and 'Kernel Name' in ncu's CSV"
                       + (f" ({what})" if what else ""))
    header = [c.strip() for c in rows[at]]
    i_id, i_name = header.index("ID"), header.index("Kernel Name")
    launches, seen = [], set()
    for r in rows[at + 1:]:
        if len(r) <= max(i_id, i_name) or not r[i_id].strip().isdigit():
            continue  # the units row, progress lines
        if r[i_id] not in seen:
            seen.add(r[i_id])
            launches.append((r[i_id].strip(), r[i_name].strip()))
    if not launches:
        raise BadInput(f"{path}: ncu's CSV lists no kernel launch")
    return launches


def launch_skip(path):
    """(skip, count): `raylab profile --metrics none` renders a warm-up frame, then the frame;
    both launch the same kernels, so the frame is the second half."""
    with open(path, errors="replace") as f:
        launches = ncu_raw_launches(f.read(), path)
    n = len(launches)
    names = [name for _, name in launches]
    if n % 2 or names[:n // 2] != names[n // 2:]:
        raise BadInput(f"{path}: ncu saw {n} launches ({', '.join(names[:12])}"
                       f"{', ...' if n > 12 else ''}), not a warm-up and a frame of the same "
                       f"launches; set LAUNCH_SKIP and LAUNCH_COUNT")
    return n // 2, n // 2


def check_launches(all_path, frame_path, skip, count):
    """The launches ncu profiled (FRAME_CSV) are launches skip .. skip + count of all of them."""
    with open(all_path, errors="replace") as f:
        every = [name for _, name in ncu_raw_launches(f.read(), all_path)]
    with open(frame_path, errors="replace") as f:
        frame = [name for _, name in ncu_raw_launches(f.read(), frame_path)]
    if frame != every[skip:skip + count]:
        raise BadInput(f"{frame_path}: ncu profiled {frame} (--launch-skip {skip} --launch-count "
                       f"{count}), but those launches are {every[skip:skip + count]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", help="directory with the runs' files")
    ap.add_argument("--report", help="Markdown file to write (default: stdout)")
    ap.add_argument("--header", default="", help="a paragraph naming the GPU, scene and tools")
    ap.add_argument("--min-samples", type=int, default=MIN_SAMPLES)
    ap.add_argument("--sampling-interval", metavar="RAYLAB_JSON")
    ap.add_argument("--launch-skip", metavar="RAW_CSV")
    ap.add_argument("--count-launches", metavar="RAW_CSV")
    ap.add_argument("--check-launches", nargs=4, metavar=("RAW_CSV", "FRAME_CSV", "SKIP", "COUNT"))
    ap.add_argument("variants", nargs="*")
    args = ap.parse_args(argv)
    try:
        if args.sampling_interval:
            print(sampling_interval(args.sampling_interval))
            return 0
        if args.launch_skip:
            print(*launch_skip(args.launch_skip))
            return 0
        if args.count_launches:
            with open(args.count_launches, errors="replace") as f:
                print(len(ncu_raw_launches(f.read(), args.count_launches)))
            return 0
        if args.check_launches:
            check_launches(args.check_launches[0], args.check_launches[1],
                           int(args.check_launches[2]), int(args.check_launches[3]))
            return 0
    except (BadInput, OSError) as e:
        print(f"validate-source: {e}", file=sys.stderr)
        return 2
    if not args.work or not args.variants:
        ap.error("--work and at least one variant are required")
    text, failures, errors = build_report(args.work, args.variants, args.header,
                                          args.min_samples)
    if args.report:
        with open(args.report, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    for e in errors:
        print(f"validate-source: bad input: {e}", file=sys.stderr)
    for f in failures:
        print(f"validate-source: FAIL {f}", file=sys.stderr)
    where = f"wrote {args.report}; " if args.report else ""
    print(f"validate-source: {where}" + (
        f"{len(errors)} variant(s) not compared" if errors else
        f"{len(failures)} check(s) failed" if failures else "every check passes"),
        file=sys.stderr)
    return 2 if errors else 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
