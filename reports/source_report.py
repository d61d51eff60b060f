#!/usr/bin/env -S /usr/bin/python3
"""Source-line reports of `raylab profile --source`: annotated source pages and the paper's
per-line charts, from a source-profile document (and, optionally, a source-diff document).

  source_report.py PROFILE.json [--diff DIFF.json] -o DIR [--top N] [--source-root DIR]
                   [--no-charts]

Writes into DIR, per kernel (SLUG: the kernel's name made file-safe):
  SLUG.source.html                 every line with instructions, grouped by file: samples (the
                                   row's colour), instruction share, threads per instruction,
                                   divergent branch targets, sectors per request, a stall bar
  SLUG.divergence.png|.svg         branch divergence per source line (the paper's figure 6)
  SLUG.hotspots.png|.svg           hot spots per source line, by stall reason (figure 7)
and index.html (the kernels), charts.json (what each chart shows), and with --diff diff.html
(the diff's lines ranked by score, both sides' figures). Pages are single files: CSS inlined,
no script, no external asset.

Lines without instructions are shown, dimmed, only between two lines with instructions of the
same file, read from the profiled file (under --source-root, the profile's source_root, or this
checkout, the first whose file has the profile's code on the profile's lines); runs of more than
MAX_CONTEXT_RUN such lines are cut to their ends.

Exit status: 0 written, 2 bad input (unreadable file, not the schema, a malformed field: the
one-line error names the file and the field), 1 other.
"""

from __future__ import annotations

import argparse
import html
import json
import os
import re
import sys
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import units  # noqa: E402
from source_colors import HOT, SCORE, stall_color, tint  # noqa: E402
from source_profile import (DIVERGENT, INST, Diff, Finding, Kernel, Line, Profile,  # noqa: E402
                            SourceProfileError, load_diff, load_profile)

CHECKOUT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_TOP = 20
MAX_CONTEXT_RUN = 12  # longer runs of lines without instructions show CONTEXT_EDGE at each end
CONTEXT_EDGE = 3
STALL_BAR_PX = 140  # the most sampled line's stall bar; the others in proportion
SLUG_CHARS = 60
M = units.MISSING

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.5em auto;
       max-width: 1500px; color: #222; line-height: 1.35; padding: 0 1em; }
h1 { font-size: 1.3em; word-break: break-word; } h2 { font-size: 1.1em; margin-top: 1.5em; }
table.header { border-collapse: collapse; font-size: .9em; margin: .5em 0 1em; }
table.header th { text-align: left; padding: .1em 1em .1em 0; color: #555; font-weight: normal;
                  vertical-align: top; }
table.header td { padding: .1em 0; }
table.source, table.diff { border-collapse: collapse; font-size: .8em; width: 100%; }
table.source th, table.diff th { background: #f4f4f4; border-bottom: 2px solid #444;
                                 padding: .25em .5em; font-weight: 600; text-align: right; }
table.source thead th { position: sticky; top: 0; z-index: 1; }
table.source td, table.diff td { padding: 0 .5em; border-bottom: 1px solid #eee;
                                 white-space: nowrap; }
table th.text, table td.text { text-align: left; }
table td.num { text-align: right; font-variant-numeric: tabular-nums; }
table td.ln { text-align: right; color: #666; font-family: ui-monospace, monospace; }
table td.code { font-family: ui-monospace, "DejaVu Sans Mono", monospace; white-space: pre;
                tab-size: 4; width: 100%; }
tr.file-head th { background: #e8e8e8; text-align: left; position: static; font-weight: 600;
                  border-bottom: 1px solid #999; padding-top: .6em; }
tr.file-head .note { font-weight: normal; color: #555; margin-left: 1em; }
tr.context td { color: #9a9a9a; } tr.gap td, td.missing { color: #9a9a9a; font-style: italic; }
span.stallbar { display: inline-flex; height: .9em; vertical-align: middle;
                outline: 1px solid #bbb; background: #fff; }
span.stallbar span { display: inline-block; height: 100%; }
ul.legend { list-style: none; padding: 0; margin: .3em 0; display: flex; flex-wrap: wrap;
            gap: .2em 1.2em; font-size: .85em; }
span.swatch { display: inline-block; width: 1.6em; height: .9em; vertical-align: middle;
              outline: 1px solid #bbb; margin-right: .3em; }
.warn { color: #a40; } .ok { color: #262; } p.notes, ul.notes { font-size: .85em; color: #444; }
table.findings { border-collapse: collapse; font-size: .85em; margin: .3em 0 1em; }
table.findings th { background: #f4f4f4; border-bottom: 2px solid #444; padding: .2em .5em;
                    text-align: left; }
table.findings td { padding: .2em .5em; border-bottom: 1px solid #ddd; vertical-align: top; }
table.findings td.gain { text-align: right; font-variant-numeric: tabular-nums;
                         white-space: nowrap; font-weight: 600; }
table.findings td.where code { white-space: nowrap; }
"""


# ---------------------------------------------------------------------------------------------
# Names

def kernel_slug(name: str) -> str:
    """A kernel's name made file-safe; long names (templates) keep a hash of the whole name."""
    text = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_.") or "kernel"
    if len(text) > SLUG_CHARS:
        text = f"{text[:SLUG_CHARS - 9].rstrip('_')}-{zlib.crc32(name.encode()):08x}"
    return text


def kernel_slugs(kernels: list[Kernel]) -> list[str]:
    """One slug per kernel, unique in the document (two kernels may have one short name)."""
    out: list[str] = []
    for k in kernels:
        s = kernel_slug(k.name)
        if s in out:
            s = f"{s}-{k.index}"
        out.append(s)
    return out


# ---------------------------------------------------------------------------------------------
# Source files, for the lines between those with instructions

class SourceFiles:
    """The profiled files' text, from the first root whose copy matches the profile.

    A file is used only when every line the profile has the code of reads the same in it: a
    checkout at another commit would otherwise show the wrong lines as context.
    """

    def __init__(self, roots: list[str]):
        self.roots = list(dict.fromkeys(r for r in roots if r))
        self._cache: dict[str, tuple[list[str] | None, str]] = {}

    def lines(self, file: str, known: dict[int, str]) -> tuple[list[str] | None, str]:
        """(the file's lines, or None; a note saying where they came from or why not)."""
        if file in self._cache:
            return self._cache[file]
        candidates = [file] if os.path.isabs(file) else [os.path.join(r, file)
                                                          for r in self.roots]
        found, result = False, (None, "no copy of the file found: lines without instructions "
                                      "are not shown")
        for path in candidates:
            try:
                with open(path, encoding="utf-8", errors="replace") as f:
                    text = f.read().split("\n")
            except OSError:
                continue
            found = True
            if all(n <= len(text) and text[n - 1].rstrip() == code.rstrip()
                   for n, code in known.items()):
                result = (text, f"context from {path}")
                break
        if found and result[0] is None:
            result = (None, "the file found differs from the profiled one: lines without "
                            "instructions are not shown")
        self._cache[file] = result
        return result


# ---------------------------------------------------------------------------------------------
# Formatting

def _pct(fraction: float | None) -> str:
    return M if fraction is None else units.percent(fraction * 100)


def _num(v: float | None) -> str:
    return M if v is None else units.sig(v)


def _count(v: float | None) -> str:
    return M if v is None else units.count(v)


def _attr(v: Any) -> str:
    """A number as a data- attribute: exact (repr), empty for null."""
    return "" if v is None else html.escape(repr(v) if isinstance(v, float) else str(v))


def _page(title: str, body: list[str]) -> str:
    e = html.escape
    return "\n".join(["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
                      '<meta name="viewport" content="width=device-width, initial-scale=1">',
                      f"<title>{e(title)}</title>", f"<style>{CSS}</style></head><body>"]
                     + body + ["</body></html>", ""])


def _header_table(rows: list[tuple[str, str]]) -> str:
    """Rows of (label, HTML already escaped)."""
    e = html.escape
    return '<table class="header">' + "".join(
        f"<tr><th>{e(k)}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"


def _status(part: dict[str, Any]) -> str:
    e = html.escape
    status = str(part.get("status", "not recorded"))
    cls = "ok" if status == "ok" else "warn"
    reason = part.get("reason")
    return f'<span class="{cls}">{e(status)}</span>' + (f": {e(str(reason))}" if reason else "")


def _settings(profile: Profile) -> str:
    s = profile.part("settings")
    parts = []
    if "width" in s and "height" in s:
        parts.append(f"{s['width']}\u00d7{s['height']}")
    for key, label in (("spp", "spp"), ("depth", "max depth"), ("seed", "seed")):
        if key in s:
            parts.append(f"{label} {s[key]}")
    parts += [f"{k} {v}" for k, v in s.items() if k not in ("width", "height", "spp", "depth",
                                                             "seed")]
    return ", ".join(parts)


def _profile_rows(profile: Profile) -> list[tuple[str, str]]:
    e = html.escape
    sass, sampling = profile.part("sass"), profile.part("sampling")
    rows = [("Variant", e(profile.text("variant") or M)
             + (f" (<code>{e(profile.text('kernel_choice'))}</code>)"
                if profile.text("kernel_choice") else "")),
            ("Scene", e(profile.text("scene") or M) + (f" ({e(_settings(profile))})"
                                                        if profile.part("settings") else "")),
            ("GPU", e(profile.text("gpu") or M)),
            ("Commit", e(profile.text("git_commit") or M))]
    sass_text = _status(sass)
    if "records" in sass:
        sass_text += f"; {_count(sass.get('records'))} records, " \
                     f"{_count(sass.get('dropped_records'))} dropped"
    if sass.get("unsupported"):
        sass_text += "; not offered by the device: " + e(", ".join(map(str, sass["unsupported"])))
    rows.append(("SASS counters", sass_text))
    period = sampling.get("period_cycles")
    log2 = sampling.get("period_log2")
    samp = _status(sampling)
    if period is not None:
        samp += f"; one sample every {_count(period)} cycles" + (
            f" (2<sup>{e(str(log2))}</sup>)" if log2 is not None else "")
    if sampling.get("collection_mode"):
        samp += f", {e(str(sampling['collection_mode']))}"
    rows.append(("PC sampling", samp))
    if "samples" in sampling or "dropped" in sampling:
        text = f"{_count(sampling.get('samples'))} samples in the frame, " \
               f"{_count(sampling.get('dropped'))} dropped"
        if sampling.get("hardware_buffer_full"):
            text += ', <span class="warn">hardware buffer full</span>'
        if sampling.get("non_user_kernel_samples"):
            text += f", {_count(sampling['non_user_kernel_samples'])} in non-user kernels"
        cls = "warn" if sampling.get("dropped") or sampling.get("hardware_buffer_full") else ""
        rows.append(("Samples", f'<span class="{cls}">{text}</span>' if cls else text))
    costs = profile.part("costs")
    if costs:
        rows.append(("Cost", f"frame {units.time(costs.get('frame_ms'))}; SASS pass "
                             f"{units.time(costs.get('sass_pass_ms'))} "
                             f"({_num(costs.get('sass_pass_x_frame'))}\u00d7); sampling pass "
                             f"{units.time(costs.get('sampling_pass_ms'))} "
                             f"({_num(costs.get('sampling_pass_x_frame'))}\u00d7)"))
    return rows


def _check_text(profile: Profile, kernel: Kernel | None) -> str:
    """The check's status, and for `kernel` how many of its counters agreed (the others
    named)."""
    e = html.escape
    check = profile.part("check")
    text = _status(check) if check else "not recorded"
    if kernel is None:
        return text
    rows = [r for r in check.get("rows") or [] if r.get("kernel") == kernel.name]
    if rows:
        bad = [r for r in rows if not r.get("ok")]
        text += f"; {len(rows) - len(bad)} of {len(rows)} counters of this kernel: per-line " \
                f"sum equal to the kernel-level count"
        text += "".join(f'<br><span class="warn">{e(str(r.get("counter")))}: per-line sum '
                        f'{_count(r.get("per_line_sum"))}, kernel-level '
                        f'{_count(r.get("kernel_level"))}</span>' for r in bad)
    return text


# ---------------------------------------------------------------------------------------------
# The annotated source page of one kernel

COLUMNS = [("Line", "num"), ("Source", "text"), ("Samples", "num"), ("Sample share", "num"),
           ("Inst. share", "num"), ("Threads / warp inst.", "num"),
           ("Divergent targets", "num"), ("Divergent share", "num"),
           ("Sectors / request (ideal)", "num"), ("Stall reasons", "text")]
COLUMN_HELP = {
    "Samples": "PC samples of the line, every stall reason together",
    "Sample share": "the line's share of the kernel's PC samples (the row's colour)",
    "Inst. share": "the line's share of the kernel's executed warp instructions",
    "Threads / warp inst.": "threads per executed warp instruction, 1 to 32 (32: a full warp)",
    "Divergent targets": "branch targets where the warp's threads diverged",
    "Divergent share": "divergent / all branch targets of the line",
    "Sectors / request (ideal)": "global memory sectors per request, and as few as the "
                                 "addresses could need",
    "Stall reasons": "PC samples by stall reason; length in proportion to the line's samples",
}


def _thead() -> str:
    e = html.escape
    return "<thead><tr>" + "".join(
        f'<th class="{cls}" title="{e(COLUMN_HELP.get(h, h))}">{e(h)}</th>'
        for h, cls in COLUMNS) + "</tr></thead>"


def _stall_bar(line: Line, reasons: list[str], max_samples: float) -> str:
    e = html.escape
    if not line.samples or max_samples <= 0:
        return ""
    width = max(1, round(STALL_BAR_PX * line.samples / max_samples))
    segments = []
    ordered = [r for r in reasons if line.stalls.get(r, 0) > 0]
    ordered += sorted(r for r in line.stalls if line.stalls[r] > 0 and r not in ordered)
    for r in ordered:
        n = line.stalls[r]
        segments.append(f'<span data-reason="{e(r)}" data-samples="{_attr(n)}" '
                        f'style="width:{100 * n / line.samples:.4g}%;background:{stall_color(r)}" '
                        f'title="{e(r)}: {_count(n)} samples ({_pct(n / line.samples)} of '
                        f'the line\'s)"></span>')
    return f'<span class="stallbar" style="width:{width}px">{"".join(segments)}</span>'


def _line_row(line: Line, max_share: float, reasons: list[str], max_samples: float) -> str:
    e = html.escape
    d = line.derived
    share = line.sample_share
    colour = tint(share / max_share if share is not None and max_share > 0 else 0.0, HOT)
    spr, ideal = d.get("sectors_per_request"), d.get("ideal_sectors_per_request")
    sectors = M if spr is None else f"{_num(spr)} ({_num(ideal)})"
    cells = [f'<td class="ln">{line.line}</td>',
             f'<td class="code">{e(line.code)}</td>' if line.code is not None else
             '<td class="code missing">(code not recorded)</td>',
             f'<td class="num samples">{_count(line.samples)}</td>',
             f'<td class="num sample-share">{_pct(share)}</td>',
             f'<td class="num inst-share">{_pct(d.get("inst_share"))}</td>',
             f'<td class="num threads">{_num(d.get("threads_per_inst"))}</td>',
             f'<td class="num divergent">{_count(d.get("divergent_branch_targets"))}</td>',
             f'<td class="num divergent-share">{_pct(d.get("divergent_share"))}</td>',
             f'<td class="num sectors">{sectors}</td>',
             f'<td class="text stalls">{_stall_bar(line, reasons, max_samples)}</td>']
    data = (f'data-file="{e(line.file)}" data-line="{line.line}" '
            f'data-samples="{_attr(line.samples)}" data-sample-share="{_attr(share)}" '
            f'data-inst-share="{_attr(d.get("inst_share"))}" '
            f'data-threads-per-inst="{_attr(d.get("threads_per_inst"))}" '
            f'data-divergent="{_attr(d.get("divergent_branch_targets"))}" '
            f'data-divergent-share="{_attr(d.get("divergent_share"))}" '
            f'data-sectors-per-request="{_attr(spr)}" '
            f'data-ideal-sectors-per-request="{_attr(ideal)}"')
    return (f'<tr class="line" id="{line_anchor(line.file, line.line)}" {data} '
            f'style="background:{colour}">{"".join(cells)}</tr>')


def line_anchor(file: str, line: int) -> str:
    """The id of a line's row on its kernel's page: the findings link to it."""
    return f"L{zlib.crc32(file.encode()):08x}-{line}"


def gain_text(f: Finding) -> str:
    """"12.3%", "<= 4.1%" for a bound, "-" without an estimate."""
    if f.gain is None:
        return M
    return ("\u2264 " if f.bound else "") + _pct(f.gain)


def _findings_section(profile: Profile, kernel: Kernel) -> str:
    """The advisor's top findings for `kernel`, at the head of its page (docs/advisor.md)."""
    e = html.escape
    findings = profile.findings(kernel)
    out = ['<section class="findings"><h2>Findings</h2>']
    if profile.advice_error:
        out.append(f'<p class="warn">The advisor failed on this profile: '
                   f'{e(profile.advice_error)}</p></section>')
        return "\n".join(out)
    if findings is None:
        out.append('<p class="notes">This profile carries no findings (written before the '
                   'advisor): <code>raylab advise PROFILE.json</code> gives them.</p></section>')
        return "\n".join(out)
    if not findings:
        out.append("<p>None: no cause of the catalogue fires on this kernel.</p></section>")
        return "\n".join(out)
    out.append('<table class="findings"><thead><tr><th>#</th><th>Cause</th>'
               '<th title="Estimated kernel-time gain if fixed; \u2264 marks an upper bound">'
               "Est. gain</th><th>Lines</th><th>Evidence and model</th><th>What to change</th>"
               "</tr></thead><tbody>")
    for f in findings:
        links = []
        for ln in f.lines[:4]:
            where = f"{os.path.basename(ln['file'])}:{ln['line']}"
            links.append(f'<a href="#{line_anchor(ln["file"], int(ln["line"]))}" '
                         f'title="{e(ln.get("code") or "")}"><code>{e(where)}</code></a>')
        if len(f.lines) > 4:
            links.append(f"and {len(f.lines) - 4} more")
        evidence = ", ".join(f"{k} {units.sig(v, 3) if isinstance(v, float) else v}"
                             for k, v in f.evidence.items() if not isinstance(v, (dict, list)))
        out.append(f'<tr class="finding" data-cause="{e(f.cause)}" data-rank="{f.rank}" '
                   f'data-gain="{_attr(f.gain)}"><td>{f.rank}</td><td>{e(f.title)}</td>'
                   f'<td class="gain">{gain_text(f)}</td>'
                   f'<td class="where">{"<br>".join(links) or "(the kernel)"}</td>'
                   f"<td>{e(evidence)}<br><small>{e(f.model)}</small></td>"
                   f"<td>{e(f.advice)}</td></tr>")
    out.append("</tbody></table>")
    out.append('<p class="notes">Gain: the share of the kernel\'s PC samples the fix would '
               "remove, each sample claimed by one finding only (docs/advisor.md).</p>")
    out.append("</section>")
    return "\n".join(out)


def _context_rows(numbers: list[int], code_of: Callable[[int], str | None], file: str,
                  reason: str) -> list[str]:
    """Rows for the lines `numbers` (none has instructions) between two that have: each line
    dimmed, a long run cut to its ends, lines whose code is unknown folded into one row."""
    e = html.escape
    ncol = len(COLUMNS)
    items = [(n, code_of(n)) for n in numbers]
    if len(items) > MAX_CONTEXT_RUN:
        items = items[:CONTEXT_EDGE] + [(n, None) for n, _ in items[CONTEXT_EDGE:-CONTEXT_EDGE]] \
            + items[-CONTEXT_EDGE:]
    rows, hidden = [], 0

    def flush():
        nonlocal hidden
        if hidden:
            why = reason if any(code_of(n) is None for n in numbers) else \
                "without instructions"
            rows.append(f'<tr class="gap"><td class="ln">\u22ee</td><td colspan="{ncol - 1}">'
                        f'{hidden} line{"s" if hidden > 1 else ""} {e(why)}</td></tr>')
            hidden = 0
    for n, code in items:
        if code is None:
            hidden += 1
            continue
        flush()
        rows.append(f'<tr class="context" data-file="{e(file)}" data-line="{n}">'
                    f'<td class="ln">{n}</td><td class="code">{e(code)}</td>'
                    f'<td colspan="{ncol - 2}"></td></tr>')
    flush()
    return rows


def _file_rows(file: str, lines: list[Line], kernel: Kernel, sources: SourceFiles,
               max_share: float, reasons: list[str], max_samples: float,
               notes: list[str]) -> list[str]:
    e = html.escape
    attributed = [ln for ln in lines if ln.has_instructions]
    if not attributed:
        return []  # no line of the file has instructions: nothing to show context between
    listed = {ln.line: ln.code for ln in lines if not ln.has_instructions}
    text, note = sources.lines(file, {ln.line: ln.code for ln in lines if ln.code is not None})

    def code_of(n: int) -> str | None:
        if n in listed and listed[n] is not None:
            return listed[n]
        return text[n - 1] if text is not None and n <= len(text) else None
    reason = "not shown (" + note.split(":")[0] + ")" if text is None else "without instructions"
    inst_total = kernel.totals.get(INST)
    inst = sum(ln.counters.get(INST, 0) for ln in attributed)
    samples = sum(ln.samples for ln in attributed)
    summary = f"{len(attributed)} line{'s' if len(attributed) > 1 else ''} with instructions"
    if inst_total:
        summary += f", {_pct(inst / inst_total)} of the instructions"
    if kernel.samples:
        summary += f", {_pct(samples / kernel.samples)} of the samples"
    rows = [f'<tr class="file-head"><th colspan="{len(COLUMNS)}">{e(file)}'
            f'<span class="note">{e(summary)}</span></th></tr>']
    prev, gaps = None, False
    for ln in attributed:
        if prev is not None and ln.line > prev + 1:
            rows += _context_rows(list(range(prev + 1, ln.line)), code_of, file, reason)
            gaps = True
        rows.append(_line_row(ln, max_share, reasons, max_samples))
        prev = ln.line
    if gaps:  # where the dimmed lines came from, or why there are none
        notes.append(f"{file}: {note}")
    return [f'<tbody data-file="{e(file)}">'] + rows + ["</tbody>"]


def _share_legend(max_share: float) -> str:
    if max_share <= 0:
        return '<p class="notes">No line has a PC sample: rows are not coloured.</p>'
    steps = [0, 0.25, 0.5, 0.75, 1.0]
    items = "".join(f'<li data-share="{_attr(t * max_share)}"><span class="swatch" '
                    f'style="background:{tint(t, HOT)}"></span>{_pct(t * max_share)}</li>'
                    for t in steps)
    return ('<p class="notes">Row colour: the line\'s share of the kernel\'s PC samples, white '
            f'at none, full at the hottest line ({_pct(max_share)}), linear between.</p>'
            f'<ul class="legend share-legend">{items}</ul>')


def _stall_legend(kernel: Kernel, reasons: list[str]) -> str:
    e = html.escape
    if not reasons:
        return ""
    total = sum(kernel.stalls.get(r, 0) for r in reasons) or 1
    items = "".join(
        f'<li data-reason="{e(r)}"><span class="swatch" style="background:{stall_color(r)}">'
        f'</span>{e(r)}: {_count(kernel.stalls.get(r))} '
        f'({_pct(kernel.stalls.get(r, 0) / total)})</li>' for r in reasons)
    return ('<p class="notes">Stall reasons, as ncu\'s source view names them (a sample of a '
            'warp that issued counts under <code>selected</code>); the kernel\'s samples of '
            f'each:</p><ul class="legend stall-legend">{items}</ul>')


def kernel_page(profile: Profile, kernel: Kernel, sources: SourceFiles) -> str:
    e = html.escape
    reasons = kernel.stall_reasons()
    shares = [ln.sample_share for ln in kernel.lines
              if ln.has_instructions and ln.sample_share is not None]
    max_share = max(shares, default=0.0)
    max_samples = max((ln.samples for ln in kernel.lines if ln.has_instructions), default=0)
    un = kernel.unattributed
    un_text = f"{_count(un.get('pcs'))} PCs, {_count(un.get('samples'))} samples"
    if kernel.samples:
        un_text += f" ({_pct(un.get('samples', 0) / kernel.samples)})"
    un_inst = (un.get("counters") or {}).get(INST)
    if un_inst is not None and kernel.totals.get(INST):
        un_text += f", {_count(un_inst)} warp instructions ({_pct(un_inst / kernel.totals[INST])})"
    attributed = [ln for ln in kernel.lines if ln.has_instructions]
    rows = [("Kernel", f"<code>{e(kernel.name)}</code>")]
    if kernel.function:
        rows.append(("Function", f"<code>{e(kernel.function)}</code>"))
    rows += _profile_rows(profile)
    rows += [("This kernel", f"{_count(kernel.samples)} samples, "
                             f"{_count(kernel.totals.get(INST))} warp instructions executed, "
                             f"{_count(kernel.instructions)} distinct instructions, "
                             f"{len(attributed)} source lines"
                             + ("" if kernel.has_line_info is not False else
                                ', <span class="warn">no line information</span>')),
             ("Unattributed", un_text + " (no line information: shown on no line)"),
             ("Check", _check_text(profile, kernel))]
    notes: list[str] = []
    body = []
    by_file: dict[str, list[Line]] = {}
    for ln in kernel.lines:
        by_file.setdefault(ln.file, []).append(ln)
    for file, lines in by_file.items():
        body += _file_rows(file, lines, kernel, sources, max_share, reasons, max_samples, notes)
    title = f"{kernel.name} \u2014 source profile"
    out = [f"<h1>{e(title)}</h1>", _header_table(rows), _findings_section(profile, kernel),
           _share_legend(max_share), _stall_legend(kernel, reasons)]
    if body:
        out += ['<table class="source">', _thead()] + body + ["</table>"]
    else:
        out.append('<p class="warn">No source line has instructions in this kernel.</p>')
    if notes:
        out.append('<ul class="notes">' + "".join(f"<li>{e(n)}</li>" for n in notes) + "</ul>")
    return _page(title, out)


# ---------------------------------------------------------------------------------------------
# The diff page

def _side(d: dict[str, float | None] | None, key: str, fmt: Callable = _count) -> str:
    return M if d is None else fmt(d.get(key))


def _points(v: float | None) -> str:
    if v is None:
        return M
    return f"{'+' if v > 0 else ''}{units.sig(v)} pts"


def diff_page(diff: Diff) -> str:
    e = html.escape
    a, b = diff.a, diff.b
    rows = []
    for s, side in (("a", a), ("b", b)):
        rows.append((s, f"<code>{e(str(side.get('kernel') or M))}</code> of "
                        f"{e(str(side.get('variant') or M))} ({e(str(side.get('profile') or M))})"))
    for key, label in ((INST, "warp instructions executed"), (DIVERGENT, "divergent targets"),
                       ("samples", "PC samples")):
        rows.append((f"Kernel {label}", f"a {_count(diff.totals['a'].get(key))}, "
                                        f"b {_count(diff.totals['b'].get(key))}"))
    max_score = max((ln.score for ln in diff.lines), default=0.0)
    head = ('<thead><tr><th rowspan="2">Rank</th><th class="text" rowspan="2">Line</th>'
            '<th class="text" rowspan="2">Source</th><th rowspan="2" title="sum of the absolute '
            'differences of instructions, divergent targets and samples, each over the larger '
            'kernel total">Score</th><th colspan="2">Warp instructions</th>'
            '<th colspan="2">Divergent targets</th><th colspan="2">Samples</th>'
            '<th colspan="2">Threads / warp inst.</th><th rowspan="2">\u0394 inst. share '
            '(a \u2212 b)</th><th rowspan="2">\u0394 sample share (a \u2212 b)</th></tr><tr>'
            + "<th>a</th><th>b</th>" * 4 + "</tr></thead>")
    body = []
    for rank, ln in enumerate(diff.lines, start=1):
        only = "only-a" if ln.b is None else "only-b" if ln.a is None else "both"
        colour = tint(ln.score / max_score if max_score > 0 else 0.0, SCORE)
        # Stripped: the lines come from many files and depths, so indentation says nothing.
        code = e(ln.code.strip()) if ln.code is not None else "(code not recorded)"
        marker = {"only-a": " (only in a)", "only-b": " (only in b)"}.get(only, "")
        body.append(
            f'<tr class="diff-line {only}" data-file="{e(ln.file)}" data-line="{ln.line}" '
            f'data-score="{_attr(ln.score)}"><td class="num">{rank}</td>'
            f'<td class="text">{e(ln.file)}:{ln.line}{marker}</td><td class="code">{code}</td>'
            f'<td class="num score" style="background:{colour}">{units.sig(ln.score)}</td>'
            f'<td class="num">{_side(ln.a, "inst_executed")}</td>'
            f'<td class="num">{_side(ln.b, "inst_executed")}</td>'
            f'<td class="num">{_side(ln.a, "divergent_branch_targets")}</td>'
            f'<td class="num">{_side(ln.b, "divergent_branch_targets")}</td>'
            f'<td class="num">{_side(ln.a, "samples")}</td>'
            f'<td class="num">{_side(ln.b, "samples")}</td>'
            f'<td class="num">{_side(ln.a, "threads_per_inst", _num)}</td>'
            f'<td class="num">{_side(ln.b, "threads_per_inst", _num)}</td>'
            f'<td class="num">{_points(ln.delta.get("inst_share_points"))}</td>'
            f'<td class="num">{_points(ln.delta.get("sample_share_points"))}</td></tr>')
    title = f"Source diff: {a.get('variant') or 'a'} against {b.get('variant') or 'b'}"
    out = [f"<h1>{e(title)}</h1>", _header_table(rows),
           '<p class="notes">Lines matched by file and line, ranked by score (the score cell\'s '
           'colour, full at the top line); a line in one kernel only has \u2013 on the other '
           'side.</p>']
    if body:
        out += ['<table class="diff">', head, "<tbody>"] + body + ["</tbody></table>"]
    else:
        out.append("<p>The diff has no lines.</p>")
    return _page(title, out)


# ---------------------------------------------------------------------------------------------
# Writing a profile's pages and charts

@dataclass
class KernelOutput:
    kernel: Kernel
    slug: str
    page: str
    charts: list[dict[str, Any]] = field(default_factory=list)  # source_charts' manifests


@dataclass
class ProfileOutput:
    profile: Profile
    outdir: str
    index: str
    kernels: list[KernelOutput]
    diff_page: str | None = None
    files: list[str] = field(default_factory=list)


def _write(path: str, text: str, files: list[str]) -> str:
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    files.append(path)
    return path


def index_page(profile: Profile, kernels: list[KernelOutput], diff_page: str | None,
               outdir: str) -> str:
    e = html.escape

    def link(path: str, text: str) -> str:
        return f'<a href="{e(os.path.relpath(path, outdir))}">{e(text)}</a>'
    total = sum(k.kernel.samples for k in kernels)
    rows = []
    for k in kernels:
        chart_links = " ".join(f"{c['kind'].split('-', 1)[1]} ({link(c['files'][0], 'PNG')}, "
                               f"{link(c['files'][1], 'SVG')})" for c in k.charts)
        rows.append(f"<tr><td class=\"text\">{link(k.page, k.kernel.name)}</td>"
                    f'<td class="num">{_count(k.kernel.samples)}</td>'
                    f'<td class="num">{_pct(k.kernel.samples / total) if total else M}</td>'
                    f'<td class="num">{_count(k.kernel.totals.get(INST))}</td>'
                    f'<td class="num">{len(k.kernel.lines)}</td>'
                    f'<td class="text">{chart_links}</td></tr>')
    title = f"Source profile: {profile.text('variant') or os.path.basename(profile.path)}"
    out = [f"<h1>{e(title)}</h1>",
           _header_table(_profile_rows(profile) + [("Check", _check_text(profile, None))]),
           '<table class="source"><thead><tr><th class="text">Kernel</th><th>Samples</th>'
           '<th>Share</th><th>Warp instructions</th><th>Lines</th><th class="text">Charts</th>'
           "</tr></thead><tbody>"] + rows + ["</tbody></table>"]
    if diff_page:
        out.append(f"<p>{link(diff_page, 'Source diff')}: lines ranked by score.</p>")
    return _page(title, out)


def write_profile(profile: Profile, outdir: str, top: int = DEFAULT_TOP, draw: bool = True,
                  source_roots: list[str] | None = None, diff: Diff | None = None
                  ) -> ProfileOutput:
    """Every page and chart of `profile` (and `diff`) under `outdir`."""
    os.makedirs(outdir, exist_ok=True)
    roots = list(source_roots or []) + [profile.text("source_root"), CHECKOUT]
    sources = SourceFiles(roots)
    files: list[str] = []
    outputs = []
    if draw:
        import source_charts  # matplotlib is slow to import; only when drawing
    for kernel, slug in zip(profile.kernels, kernel_slugs(profile.kernels)):
        page = _write(os.path.join(outdir, f"{slug}.source.html"),
                      kernel_page(profile, kernel, sources), files)
        k = KernelOutput(kernel=kernel, slug=slug, page=page)
        if draw:
            k.charts = [source_charts.divergence_chart(profile, kernel, outdir,
                                                       f"{slug}.divergence", top),
                        source_charts.hotspots_chart(profile, kernel, outdir,
                                                     f"{slug}.hotspots", top)]
            files += [f for c in k.charts for f in c["files"]]
        outputs.append(k)
    if draw:
        _write(os.path.join(outdir, "charts.json"),
               json.dumps([c for k in outputs for c in k.charts], indent=1), files)
    diff_path = _write(os.path.join(outdir, "diff.html"), diff_page(diff), files) if diff else None
    index = _write(os.path.join(outdir, "index.html"),
                   index_page(profile, outputs, diff_path, outdir), files)
    return ProfileOutput(profile=profile, outdir=outdir, index=index, kernels=outputs,
                         diff_page=diff_path, files=files)


# ---------------------------------------------------------------------------------------------
# From a results file: every record's source_profile (raylab report)

@dataclass
class SourceEntry:
    record: Any  # raylab_results.Record
    path: str | None  # the record's source_profile, as written (relative to the results file)
    stem: str | None  # its folder under the report's source/
    output: ProfileOutput | None = None
    error: str | None = None  # why there is no output: the file is missing or malformed
    note: str | None = None  # the record's source_profile_error: why the runner has none, or
    #                          what is wrong with the one it wrote


def profile_stem(relpath: str) -> str:
    base = os.path.basename(relpath)
    return base[:-5] if base.endswith(".json") else base


def has_source(rec) -> bool:
    return bool(rec.raw.get("source_profile") or rec.raw.get("source_profile_error"))


def write_for_results(results, outdir: str, top: int = DEFAULT_TOP,
                      draw: bool = True) -> list[SourceEntry]:
    """Pages and charts of each record's source profile, in `outdir`/<profile's stem>/. A
    record whose file is missing or malformed gets an entry with `error` instead: the rest of
    the report is still written."""
    entries: list[SourceEntry] = []
    used: set[str] = set()
    for rec in results.records:
        if not has_source(rec):
            continue
        rel = rec.raw.get("source_profile") or None
        note = rec.raw.get("source_profile_error")
        entry = SourceEntry(record=rec, path=rel, stem=None,
                            note=str(note) if note else None)
        entries.append(entry)
        if rel is None:
            continue
        stem = profile_stem(rel)
        if stem in used:  # two records naming files of one name in different folders
            stem = f"{stem}-{rec.index}"
        used.add(stem)
        entry.stem = stem
        path = results.resolve(rel)
        try:
            entry.output = write_profile(load_profile(path), os.path.join(outdir, stem), top,
                                         draw)
        except SourceProfileError as err:
            entry.error = str(err).replace(path, rel, 1)
    return entries


def finding_anomalies(results, min_gain: float = 0.05) -> list[tuple[str, str]]:
    """("finding", text) per source profile of the results: each kernel's top finding, and any
    other whose estimated gain reaches `min_gain`, so the report's anomalies name the causes
    the advisor found (docs/advisor.md). Profiles that cannot be read are the source section's
    business, not reported twice."""
    out: list[tuple[str, str]] = []
    for rec in results.records:
        rel = rec.raw.get("source_profile")
        if not rel:
            continue
        try:
            profile = load_profile(results.resolve(rel))
        except SourceProfileError:
            continue
        for kernel in profile.kernels:
            for f in profile.findings(kernel) or []:
                if f.rank > 1 and (f.gain or 0) < min_gain:
                    continue
                where = ", ".join(f"{ln['file']}:{ln['line']}" for ln in f.lines[:2]) or \
                    "the kernel"
                more = f" and {len(f.lines) - 2} more lines" if len(f.lines) > 2 else ""
                out.append(("finding", f"{rec.variant} {kernel.name} #{f.rank}: {f.title}, "
                                       f"est. gain {gain_text(f)} ({where}{more}): {f.advice}"))
    return out


# ---------------------------------------------------------------------------------------------
# Command line

def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="source_report.py", description=__doc__.split("\n")[0])
    p.add_argument("profile", help="source-profile JSON (raylab profile --source --json FILE)")
    p.add_argument("--diff", help="source-diff JSON (raylab profile --source-diff A B)")
    p.add_argument("-o", "--output-dir", required=True, help="where to write")
    p.add_argument("--top", type=int, default=DEFAULT_TOP,
                   help=f"lines per chart (default {DEFAULT_TOP})")
    p.add_argument("--source-root", action="append", default=[],
                   help="where to read the profiled files for context lines (repeatable; "
                        "tried before the profile's source_root and this checkout)")
    p.add_argument("--no-charts", action="store_true", help="pages only")
    return p


def run(argv: list[str]) -> int:
    args = make_parser().parse_args(argv)
    try:
        if args.top < 1:
            raise ValueError(f"--top must be at least 1, got {args.top}")
        profile = load_profile(args.profile)
        diff = load_diff(args.diff) if args.diff else None
    except (SourceProfileError, ValueError) as err:
        print(f"source_report: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    out = write_profile(profile, args.output_dir, args.top, not args.no_charts,
                        args.source_root, diff)
    print(f"source_report: {len(out.kernels)} kernel{'s' if len(out.kernels) != 1 else ''}"
          f"{' and a diff' if diff else ''} -> {args.output_dir}/")
    for path in out.files:
        print(f"  {os.path.relpath(path, args.output_dir)}")
    return 0


def main() -> int:
    try:
        return run(sys.argv[1:])
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
