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
  commands.txt          (optional) the commands that wrote them, appended to the report
Per kernel:
  - per PC: raylab's pc_inst_executed and pc_thread_inst_executed (each line's per-PC arrays,
    at pc_offsets) against ncu's SASS view ("Instructions Executed", "Thread Instructions
    Executed") at the same offset from the function's first address, exactly (SASS counters
    are deterministic for the same inputs), and the kernel total over all PCs; ncu's
    instructions on no raylab line must be raylab's unattributed ones (padding after the
    function's end: none executed);
  - per line, both tools' counts grouped by the same mapping of PCs to lines, raylab's (each PC
    on its innermost line, as cuptiGetSassToSourceCorrelation gives it): instructions executed
    and divergent branch targets (ncu's "Divergent Branches" per instruction) exactly; the five
    lines with the most PC samples (ncu's "Warp Stall Sampling (All Samples)" per instruction)
    the same set, each of those lines' share of the kernel's samples within 5 points;
  - ncu's source page at ncu's own level. ncu lists an instruction under the line of every row
    of the cubin's line table stated at the instruction's address: the innermost line and, for
    inlined code, the call sites ptxas restates there (not the whole inline chain), and each
    CUDA line's row sums the instructions listed under it, callees included. raylab's line of
    each PC must be among the lines ncu lists it under, and each of ncu's line rows must equal
    raylab's per-PC instructions summed over the PCs ncu lists there.
Files are matched by path suffix (raylab records paths relative to the checkout, ncu prints
them as the compiler saw them). reports/baselines/source-validation-h100-7e3839d.md has the
evidence for ncu's rule and why comparing ncu's line rows with raylab's lines failed.

Offline, on a directory of recorded files (scripts/validate-source.sh's source-validation/, or a
copy): source_validation.py --from DIR [--report FILE] [--header TEXT] [VARIANT...]; without
variants, every VARIANT.raylab.json (or VARIANT.error) in DIR.

Exit status: 0 every check passes, 1 a check fails, 2 bad input (the report names the file and
what is wrong; a profile without per-PC arrays, written before they were recorded, is bad
input: it cannot be compared instruction by instruction).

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
THREADS = "smsp__sass_thread_inst_executed"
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
    THREADS: ("Thread Instructions Executed", "thread_inst_executed",
              "smsp__sass_thread_inst_executed", "smsp__sass_thread_inst_executed.sum"),
}
METRIC_KEYS = (INST, DIVERGENT, "samples")  # required on both pages
OPTIONAL_KEYS = (THREADS,)  # compared per PC where the page has the column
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
        # address -> {"values": {key: float}, "locs": [(file, line)], "text": the SASS}
        self.sass = {}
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
            values.update({k: _number(cell(k), path, row_no, cols["header"][cols[k]])
                           for k in OPTIONAL_KEYS if cols[k] is not None})
        if _is_address(address):
            key = address.lower()
            loc = (file, cur_line) if cols["line"] is not None and cur_line is not None else None
            entry = cur.sass.get(key)
            if entry is None:
                at = cols["address"] + 1  # the SASS text follows the address
                text = row[at].strip() if at < len(row) else ""
                entry = cur.sass[key] = {"values": values, "locs": [], "text": text}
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


# ---------------------------------------------------------------------------------------------
# instructions by PC offset

def raylab_pcs(rk, path):
    """raylab's instructions of one kernel by PC offset in its function: {offset: {"loc":
    (file, line), INST: warp instructions, THREADS: thread instructions or None}}, from each
    line's pc_offsets, pc_inst_executed and pc_thread_inst_executed (the line each PC counts
    on is the one cuptiGetSassToSourceCorrelation gave it). BadInput when the profile has no
    per-PC counts or they do not fit."""
    pcs, have = {}, False
    for line in rk["lines"]:
        offsets = line.get("pc_offsets")
        if offsets is None:
            continue
        have = True
        where = f"{path}: kernel {rk['name']}, line {line['file']}:{line['line']}"
        inst, threads = line.get("pc_inst_executed"), line.get("pc_thread_inst_executed")
        if not isinstance(offsets, list) or not isinstance(inst, list) or \
                len(inst) != len(offsets) or (threads is not None and (
                    not isinstance(threads, list) or len(threads) != len(offsets))):
            raise BadInput(f"{where}: pc_offsets, pc_inst_executed and pc_thread_inst_executed "
                           f"are not lists of the same length")
        for i, offset in enumerate(offsets):
            if not isinstance(offset, int) or offset < 0:
                raise BadInput(f"{where}: pc_offsets[{i}] is {offset!r}, not an offset")
            if offset in pcs:
                raise BadInput(f"{where}: PC offset {offset:#x} is also on "
                               f"{_loc_text(pcs[offset]['loc'])}")
            pcs[offset] = {"loc": (line["file"], line["line"]), INST: float(inst[i] or 0),
                           THREADS: float(threads[i] or 0) if threads is not None else None}
    if not have:
        raise BadInput(f"{path}: kernel {rk['name']} has no per-PC counts (pc_offsets, "
                       f"pc_inst_executed): a profile written before they were recorded cannot "
                       f"be compared instruction by instruction; profile again")
    return pcs


def launch_base(launch):
    """The address of a launch's first instruction: ncu's addresses are absolute, raylab's PCs
    offsets in the function; the SASS view lists every instruction from the function's
    start."""
    return min(int(a, 16) for a in launch.sass)


def ncu_pcs(launches, bases=None):
    """ncu's instructions by offset from each launch's base, summed over the launches: {offset:
    {"values": {key: float}, "text": SASS}}."""
    out = {}
    for i, launch in enumerate(launches):
        base = bases[i] if bases else launch_base(launch)
        for address, entry in launch.sass.items():
            offset = int(address, 16) - base
            acc = out.setdefault(offset, {"values": {}, "text": entry.get("text", "")})
            for k, v in entry["values"].items():
                acc["values"][k] = acc["values"].get(k, 0.0) + v
    return out


def line_row_check(launches, file_of):
    """ncu's own CUDA-line rows against the sum of the SASS rows listed under them:
    (lines that agree, lines compared). A row includes the instructions of the functions
    inlined at that line wherever the line table restates the line (see source_page_check)."""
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


def source_page_check(launches, bases, ours, file_of):
    """ncu's source page at ncu's own level. ncu lists a SASS instruction under every line the
    cubin's line table states at the instruction's address (the innermost line, and the call
    sites of the inlined functions where the table restates them there), and each CUDA line's
    row sums the instructions listed under it. raylab's line of each PC must be one of the lines
    ncu lists it under, and each of ncu's line rows must equal raylab's per-PC instructions
    summed over the PCs ncu lists under that line. Returns {"missing": [(offset, loc)],
    "rows": [(loc, raylab, ncu)] that differ, "compared": rows compared, "pcs": PCs listed,
    "several": PCs listed under more than one line, "inclusive": {loc: (raylab, ncu)}}."""
    listed = defaultdict(set)  # offset -> the (raylab file, line) ncu lists it under
    under = defaultdict(set)  # (raylab file, line) -> offsets ncu lists under it
    rows = defaultdict(float)  # (raylab file, line) -> ncu's row, summed over the launches
    for i, launch in enumerate(launches):
        base = bases[i]
        for address, entry in launch.sass.items():
            offset = int(address, 16) - base
            for f, line in entry["locs"]:
                loc = (file_of(f), line)
                listed[offset].add(loc)
                under[loc].add(offset)
        for (f, line), r in launch.line_rows.items():
            rows[(file_of(f), line)] += r["values"][INST]
    missing = sorted((o, p["loc"]) for o, p in ours.items() if p["loc"] not in listed.get(o, ()))
    inclusive = {loc: (sum(ours[o][INST] for o in under.get(loc, ()) if o in ours), value)
                 for loc, value in rows.items()}
    bad = sorted(((loc, a, b) for loc, (a, b) in inclusive.items() if a != b),
                 key=lambda d: (str(d[0][0]), d[0][1]))
    return {"missing": missing, "rows": bad, "compared": len(rows), "pcs": len(listed),
            "several": sum(1 for s in listed.values() if len(s) > 1), "inclusive": inclusive}


# ---------------------------------------------------------------------------------------------
# the comparison

TOTAL = ("kernel total over all PCs", None)  # the row of the per-line table for the totals


def _loc_text(loc):
    if loc is None:
        return "(no line)"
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


def _differing_table(details, title, rows, code):
    details += [f"{title} ({len(rows)}"
                + (f", first {MAX_LISTED} listed" if len(rows) > MAX_LISTED else "") + "):", "",
                "| line | code | raylab | ncu | raylab - ncu |", "|---|---|---|---|---|"]
    for loc, a, b in rows[:MAX_LISTED]:
        details.append(f"| {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
                       f"{_fmt(a)} | {_fmt(b)} | {_fmt(a - b)} |")
    details.append("")


def compare_pcs(ours, theirs, rk, complete=True):
    """Per PC offset: raylab's warp (and thread) instructions against ncu's SASS view.
    (differing rows [(offset, SASS, raylab's line, what, raylab, ncu)], what was compared,
    the PCs only ncu has)."""
    unattributed = rk.get("unattributed") or {}
    bad, only_ncu_inst, only_ncu = [], 0.0, []
    threads_compared = 0
    for offset in sorted(set(ours) | set(theirs)):
        mine, their = ours.get(offset), theirs.get(offset)
        if their is None:
            bad.append((offset, "", mine["loc"], "instructions", mine[INST], None))
            continue
        n_inst = their["values"].get(INST, 0.0)
        if mine is None:
            only_ncu.append(offset)
            only_ncu_inst += n_inst
            continue
        if mine[INST] != n_inst:
            bad.append((offset, their["text"], mine["loc"], "instructions", mine[INST], n_inst))
        n_threads = their["values"].get(THREADS)
        if mine[THREADS] is not None and n_threads is not None:
            threads_compared += 1
            if mine[THREADS] != n_threads:
                bad.append((offset, their["text"], mine["loc"], "thread instructions",
                            mine[THREADS], n_threads))
    # ncu's instructions on no raylab line are raylab's unattributed PCs (no line information:
    # raylab counts them only in its unattributed total), or padding after the function's end,
    # never executed. The source page lists no instruction without a line: nothing to compare
    # when it stands in for the SASS view.
    r_unattributed = float((unattributed.get("counters") or {}).get(INST) or 0)
    if complete and only_ncu_inst != r_unattributed:
        bad.append((None, f"{len(only_ncu)} PC(s) on no raylab line", None, "instructions",
                    r_unattributed, only_ncu_inst))
    both = len(set(ours) & set(theirs))
    scope = f"{both:,} PCs" + (", warp and thread instructions" if threads_compared else "")
    extra = ""
    if only_ncu:
        extra = f"; {len(only_ncu)} more on no raylab line, " + (
            "none executed" if not only_ncu_inst else
            f"{_fmt(only_ncu_inst)} executed" + (", raylab's unattributed"
                                                   if only_ncu_inst == r_unattributed else ""))
    return bad, scope, extra


def _first(bad):
    offset, text = bad[0][0], bad[0][1]
    return f"PC {offset:#x}" if offset is not None else text


def compare_kernel(rk, launches, sass_launches, ncu_name, path, min_samples, raylab_doc,
                   raylab_path=None):
    """One kernel: {"checks": {name: (ok, summary)}, "details": [markdown lines]}; ok is
    True, False or None (not judged)."""
    raylab_files = sorted({line["file"] for line in rk["lines"]})
    files = {}

    def file_of(f):
        if f not in files:
            files[f] = match_file(f, raylab_files, path)
        return files[f]

    ours = {}  # (file, line) -> raylab's counters
    for line in rk["lines"]:
        loc = (line["file"], line["line"])
        counters = line.get("counters") or {}
        entry = ours.setdefault(loc, {INST: 0.0, DIVERGENT: 0.0, "samples": 0.0, "code": ""})
        for k in COUNTERS:
            entry[k] += float(counters.get(k) or 0)
        entry["samples"] += float(line.get("samples") or 0)
        entry["code"] = entry["code"] or (line.get("code") or "")
    our_pcs = raylab_pcs(rk, raylab_path or path)
    for launch in launches:
        for entry in launch.sass.values():
            for f, _ in entry["locs"]:
                file_of(f)

    # ncu's instructions by PC: the SASS view (every instruction), else the SASS rows of the
    # source page. The source page's addresses are offsets from the same base.
    per_pc_page = sass_launches if sass_launches else launches
    pc_bases = [launch_base(launch) for launch in per_pc_page]
    their_pcs = ncu_pcs(per_pc_page, pc_bases)
    src_bases = (pc_bases if sass_launches and len(sass_launches) == len(launches) else
                 [launch_base(launch) for launch in launches])

    # ncu's counts grouped by raylab's line of each PC: the same PCs on the same lines.
    theirs = defaultdict(lambda: dict.fromkeys(METRIC_KEYS, 0.0))
    ncu_no_line = dict.fromkeys(METRIC_KEYS, 0.0)
    for offset, entry in their_pcs.items():
        target = theirs[our_pcs[offset]["loc"]] if offset in our_pcs else ncu_no_line
        for k in METRIC_KEYS:
            target[k] += entry["values"].get(k, 0.0)
    theirs = dict(theirs)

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
    page = source_page_check(launches, src_bases, our_pcs, file_of)
    agree, rows_compared = line_row_check(launches, file_of)
    details += [f"ncu's function: `{ncu_name}`; {len(launches)} "
                f"launch{'' if len(launches) == 1 else 'es'}; files matched: " + (
        ", ".join(f"`{f}` = `{m}`" if f != m else f"`{f}` (no raylab line)"
                  for f, m in file_pairs) or "none") + ".", "",
                f"Instructions compared by PC offset: raylab's {len(our_pcs):,} PCs against "
                f"ncu's {'SASS view' if sass_launches else 'source page (no SASS view)'} "
                f"({len(their_pcs):,} instructions, offsets from the function's first "
                f"address). Lines: both tools' instructions grouped by raylab's line of each PC "
                f"(its innermost line).", "",
                f"ncu's source page lists {page['several']:,} of {page['pcs']:,} instructions "
                f"under more than one line: every line the line table states at the "
                f"instruction's address, the innermost and, for inlined code, the call sites "
                f"restated there. raylab's line is among them for "
                f"{len(our_pcs) - len(page['missing']):,} of {len(our_pcs):,} PCs. ncu's own "
                f"CUDA-line rows equal the sum of the instructions listed under them on {agree} "
                f"of {rows_compared} lines.", ""]
    own_check = raylab_doc.get("check") or {}
    if own_check:
        details += [f"raylab's own check (per-line sums against the kernel-level counters): "
                    f"{own_check.get('status', '?')}"
                    + (f" ({own_check['reason']})" if own_check.get("reason") else "") + ".", ""]

    # Instructions, PC by PC.
    if sass.get("status", "ok") != "ok":
        fail = (False, f"FAIL (raylab's SASS counters {sass.get('status')}: "
                       f"{sass.get('reason', '')})")
        checks["pc"] = checks[INST] = checks[DIVERGENT] = checks["page"] = fail
    else:
        bad, scope, extra = compare_pcs(our_pcs, their_pcs, rk, complete=bool(sass_launches))
        rk_total = (rk.get("totals") or {}).get(INST)
        if sass_launches and rk_total is not None:
            # Every instruction, with or without a line, against the SASS view's total.
            n_total = sum(e["values"].get(INST, 0.0) for e in their_pcs.values())
            if float(rk_total) != n_total:
                bad.append((None, "kernel total over all PCs", None, "instructions",
                            float(rk_total), n_total))
            scope += f", and the kernel total, {_fmt(float(rk_total))} in all"
        scope += extra
        ok = not bad
        summary = f"pass ({scope})" if ok else \
            f"FAIL ({len(bad)} differ, of {scope}; first {_first(bad)})"
        checks["pc"] = (ok, summary)
        if bad:
            details += [f"PCs whose counts differ ({len(bad)}"
                        + (f", first {MAX_LISTED} listed" if len(bad) > MAX_LISTED else "")
                        + "):", "", "| PC offset | SASS | raylab's line | count | raylab | ncu |",
                        "|---|---|---|---|---|---|"]
            for offset, text, loc, what, a, b in bad[:MAX_LISTED]:
                details.append(f"| {'' if offset is None else f'{offset:#x}'} | "
                               f"{_cell(text[:50])} | {_cell(_loc_text(loc))} | {what} | "
                               f"{'-' if a is None else _fmt(a)} | "
                               f"{'-' if b is None else _fmt(b)} |")
            details.append("")

        # SASS counters, line by line, on raylab's lines.
        for k in COUNTERS:
            if k in unsupported:
                checks[k] = (False, f"FAIL (raylab lists {k} as unsupported)")
                continue
            diffs = [(loc, ours.get(loc, {}).get(k, 0.0), theirs.get(loc, {}).get(k, 0.0))
                     for loc in keys]
            compared = [d for d in diffs if d[1] or d[2]]
            bad_lines = [d for d in compared if d[1] != d[2]]
            scope = f"{len(compared)} lines"
            total = sum(d[1] for d in diffs)
            checks[k] = (not bad_lines, f"pass ({scope}, {_fmt(total)} in all)" if not bad_lines
                         else f"FAIL ({len(bad_lines)} differ, of {scope}; first "
                              f"{_loc_text(bad_lines[0][0])})")
            if bad_lines:
                _differing_table(details, f"Lines whose {COUNTER_TITLES[k]} differ", bad_lines,
                                 code)

        # ncu's source page, at ncu's level.
        problems = []
        if page["missing"]:
            offset, loc = page["missing"][0]
            problems.append(f"{len(page['missing'])} PC(s) not under raylab's line on ncu's "
                            f"page; first PC {offset:#x} on {_loc_text(loc)}")
        if page["rows"]:
            problems.append(f"{len(page['rows'])} of {page['compared']} line rows differ; first "
                            f"{_loc_text(page['rows'][0][0])}")
        checks["page"] = (not problems, "pass ({} line rows; every PC under raylab's line, {:,} "
                          "also under call-site lines)".format(page["compared"], page["several"])
                          if not problems else "FAIL (" + "; ".join(problems) + ")")
        if page["missing"]:
            details += [f"PCs that ncu's source page does not list under raylab's line "
                        f"({len(page['missing'])}"
                        + (f", first {MAX_LISTED} listed" if len(page["missing"]) > MAX_LISTED
                           else "") + "):", "", "| PC offset | raylab's line |", "|---|---|"]
            details += [f"| {o:#x} | {_cell(_loc_text(loc))} |"
                        for o, loc in page["missing"][:MAX_LISTED]] + [""]
        if page["rows"]:
            _differing_table(details, "ncu's CUDA-line rows that differ from raylab's per-PC "
                             "instructions summed over the PCs ncu lists there", page["rows"],
                             code)

    busiest = sorted(keys, key=lambda loc: (-theirs.get(loc, {}).get(INST, 0.0), loc))[:10]
    inclusive = page["inclusive"]
    if busiest:
        details += ["Lines with the most instructions executed (ncu, on raylab's lines); ncu's "
                    "source-page row adds the instructions it also lists there (inlined callees "
                    "the line table restates at the call site):", "",
                    "| line | code | raylab inst | ncu inst | ncu source-page row | "
                    "raylab divergent | ncu divergent |", "|---|---|---|---|---|---|---|"]
        for loc in busiest:
            a, b = ours.get(loc, {}), theirs.get(loc, {})
            row = inclusive.get(loc, (None, None))[1]
            details.append(f"| {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
                           f"{_fmt(a.get(INST, 0.0))} | {_fmt(b.get(INST, 0.0))} | "
                           f"{'-' if row is None else _fmt(row)} | "
                           f"{_fmt(a.get(DIVERGENT, 0.0))} | {_fmt(b.get(DIVERGENT, 0.0))} |")
        details.append("")
    called = sorted(((loc, r, n) for loc, (r, n) in inclusive.items()
                     if n != theirs.get(loc, {}).get(INST, 0.0)),
                    key=lambda d: (-(d[2] - theirs.get(d[0], {}).get(INST, 0.0)),
                                   str(d[0][0]), d[0][1]))[:10]
    if called:
        details += ["The lines whose source-page row counts the most instructions of inlined "
                    "callees besides their own (a line with no instruction of its own has 0 in "
                    "the first two columns); comparing those rows with raylab's lines is what "
                    "failed before:", "",
                    "| line | code | raylab, the line's own PCs | ncu, the same PCs | ncu's "
                    "source-page row | raylab, summed over the PCs ncu lists there |",
                    "|---|---|---|---|---|---|"]
        for loc, r, n in called:
            details.append(f"| {_cell(_loc_text(loc))} | {_cell(code.get(loc, '')[:60])} | "
                           f"{_fmt(ours.get(loc, {}).get(INST, 0.0))} | "
                           f"{_fmt(theirs.get(loc, {}).get(INST, 0.0))} | {_fmt(n)} | "
                           f"{_fmt(r)} |")
        details.append("")

    # PC sampling: the top five lines and their shares, both tools' samples on raylab's lines.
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
                f"unattributed), ncu {_fmt(n_total)} (plus {_fmt(ncu_no_line['samples'])} on "
                f"PCs raylab has on no line), ncu's per-instruction samples grouped by raylab's "
                f"line of each PC. Shares are of each tool's samples on lines; tolerance "
                f"{SHARE_TOLERANCE_PTS:g} points.", "",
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


CHECKS = (("kernels", "kernels"), ("pc", "instructions executed, per PC"),
          (INST, "instructions executed, per line"),
          (DIVERGENT, "divergent branch targets, per line"),
          ("page", "ncu's source page, per line at ncu's level"),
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
                                doc, rpath)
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
    out += [f"Checks, per kernel. Instructions executed PC by PC: raylab's pc_inst_executed "
            f"and pc_thread_inst_executed against ncu's SASS view (\"Instructions Executed\", "
            f"\"Thread Instructions Executed\") at the same offset in the function, exactly, and "
            f"the kernel total over all PCs. Per line, both tools' counts grouped by the same "
            f"mapping of PCs to lines, raylab's (each PC on its innermost line, as "
            f"cuptiGetSassToSourceCorrelation gives it): instructions executed and divergent "
            f"branch targets (ncu's \"Divergent Branches\" per instruction) exactly, the "
            f"{TOP_N} lines with the most PC samples (ncu's \"Warp Stall Sampling (All "
            f"Samples)\" per instruction) the same set, each line's share within "
            f"{SHARE_TOLERANCE_PTS:g} points; kernels with fewer than {min_samples} samples "
            f"are not judged on sampling. ncu's source page at ncu's own level: ncu lists an "
            f"instruction under every line the line table states at its address (the "
            f"innermost, and for inlined code the call sites restated there), so raylab's line "
            f"of each PC must be among them, and each of ncu's CUDA-line rows must equal "
            f"raylab's per-PC instructions summed over the PCs ncu lists under it. Files are "
            f"matched by path suffix.", "", *details]
    commands = os.path.join(work, "commands.txt")
    if os.path.exists(commands):
        with open(commands, errors="replace") as f:
            text = f.read().strip()
        if text:
            out += ["## Commands", "", "As the run recorded them (`commands.txt` beside its "
                    "files):", "", "```", text, "```", ""]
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


DEFAULT_ORDER = ("cuda-fixed", "cuda-iterative", "cuda-bvh")  # the script's VARIANTS


def recorded_variants(work):
    """The variants with files in WORK (a raylab profile or the script's error note), in the
    script's order, then by name."""
    try:
        names = os.listdir(work)
    except OSError:
        return []
    found = {n.rsplit(".", 2)[0] for n in names if n.endswith(".raylab.json")} | \
        {n[:-len(".error")] for n in names if n.endswith(".error")}
    return sorted(found, key=lambda v: (DEFAULT_ORDER.index(v) if v in DEFAULT_ORDER else
                                        len(DEFAULT_ORDER), v))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", "--from", dest="work", metavar="DIR",
                    help="directory with the runs' files (scripts/validate-source.sh's "
                         "source-validation/, or a copy of it: the comparison runs offline)")
    ap.add_argument("--report", help="Markdown file to write (default: stdout)")
    ap.add_argument("--header", default="", help="a paragraph naming the GPU, scene and tools")
    ap.add_argument("--min-samples", type=int, default=MIN_SAMPLES)
    ap.add_argument("--sampling-interval", metavar="RAYLAB_JSON")
    ap.add_argument("--launch-skip", metavar="RAW_CSV")
    ap.add_argument("--count-launches", metavar="RAW_CSV")
    ap.add_argument("--check-launches", nargs=4, metavar=("RAW_CSV", "FRAME_CSV", "SKIP", "COUNT"))
    ap.add_argument("variants", nargs="*",
                    help="variants to compare (default: every VARIANT.raylab.json or "
                         "VARIANT.error in DIR)")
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
    if not args.work:
        ap.error("--work DIR (or --from DIR) is required")
    variants = args.variants or recorded_variants(args.work)
    if not variants:
        print(f"validate-source: {args.work}: no VARIANT.raylab.json or VARIANT.error there",
              file=sys.stderr)
        return 2
    text, failures, errors = build_report(args.work, variants, args.header, args.min_samples)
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
