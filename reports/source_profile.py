"""Reads source-profile and source-diff documents (docs/results-schema.md, "Source profile
schema", version 1) into plain Python objects.

As raylab_results.py does for results files, validation is strict about what the source report
reads and names the field that is wrong (`kernels[1].lines[4].derived.inst_share: must be a
number or null`), so a document the C++ side got wrong fails with a reason, not with a page of
wrong numbers. Fields the report does not read are kept in `raw` but not checked.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

PROFILE_SCHEMA = "raylab-source-profile"
DIFF_SCHEMA = "raylab-source-diff"
SCHEMA_VERSION = 1

INST = "smsp__sass_inst_executed"
DIVERGENT = "smsp__sass_branch_targets_threads_divergent"


class SourceProfileError(ValueError):
    """A source-profile or source-diff document that cannot be read or breaks the schema."""


@dataclass
class Line:
    file: str
    line: int
    code: str | None
    pcs: int
    counters: dict[str, float]
    derived: dict[str, float | None]
    samples: float
    sample_share: float | None
    stalls: dict[str, float]

    @property
    def has_instructions(self) -> bool:
        # The C++ side writes a line only for the PCs it saw, so pcs is at least 1; a line it
        # lists with no PC is shown as context, as a line of the file without code would be.
        return self.pcs > 0

    def value(self, key: str) -> float:
        """A figure to rank by: "samples", "divergent_branch_targets", or a counter name."""
        if key == "samples":
            return self.samples
        if key in self.derived:
            return self.derived[key] or 0
        return self.counters.get(key, 0)


@dataclass
class Kernel:
    index: int
    name: str
    function: str
    has_line_info: bool | None
    instructions: int | None
    totals: dict[str, float]
    stalls: dict[str, float]
    lines: list[Line]
    unattributed: dict[str, Any]

    @property
    def samples(self) -> float:
        return self.totals.get("samples", 0)

    def top_lines(self, key: str, n: int) -> list[Line]:
        """The `n` lines with the largest nonzero `key`, largest first (ties in file order)."""
        ranked = [ln for ln in self.lines if ln.value(key) > 0]
        ranked.sort(key=lambda ln: -ln.value(key))  # stable: ties keep file, line order
        return ranked[:max(n, 0)]

    def stall_reasons(self) -> list[str]:
        """Every stall reason with a sample in the kernel, the most sampled first."""
        on_lines: dict[str, float] = {}
        for ln in self.lines:
            for reason, n in ln.stalls.items():
                on_lines[reason] = on_lines.get(reason, 0) + n
        # The kernel's totals include the unattributed PCs' samples; a reason seen on a line
        # counts even if the kernel's map leaves it out, so the legend covers every bar.
        total = {r: max(self.stalls.get(r, 0), on_lines.get(r, 0))
                 for r in set(self.stalls) | set(on_lines)}
        present = [r for r, n in total.items() if n > 0]
        return sorted(present, key=lambda r: (-total[r], r))


@dataclass
class Finding:
    """One of the advisor's findings (docs/advisor.md) as a profile's `advice` holds it."""
    rank: int
    cause: str
    title: str
    lines: list[dict[str, Any]]  # file, line, code, samples
    gain: float | None           # a share of the kernel's time; None without PC samples
    standalone_gain: float | None
    bound: bool
    model: str
    advice: str
    evidence: dict[str, Any]


@dataclass
class Profile:
    path: str
    raw: dict[str, Any]
    kernels: list[Kernel]
    # The advisor's findings per kernel, by function (or name) as the profile's `advice` has
    # them; empty for a profile written before the advisor. `advice_error` when it failed.
    advice: dict[str, list[Finding]] = field(default_factory=dict)
    advice_error: str | None = None

    def findings(self, kernel: Kernel) -> list[Finding] | None:
        """The kernel's findings, or None when the profile carries no advice for it."""
        for key in (kernel.function, kernel.name):
            if key and key in self.advice:
                return self.advice[key]
        return None

    def text(self, key: str) -> str:
        v = self.raw.get(key)
        return "" if v is None else str(v)

    def part(self, key: str) -> dict[str, Any]:
        v = self.raw.get(key)
        return v if isinstance(v, dict) else {}


@dataclass
class DiffLine:
    file: str
    line: int
    code: str | None
    a: dict[str, float | None] | None
    b: dict[str, float | None] | None
    delta: dict[str, float | None]
    score: float


@dataclass
class Diff:
    path: str
    raw: dict[str, Any]
    a: dict[str, Any]
    b: dict[str, Any]
    totals: dict[str, dict[str, float]]
    lines: list[DiffLine] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# Field checks: each names the JSON path of what it checks

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _object(v: Any, where: str, required: bool = True) -> dict[str, Any]:
    if v is None and not required:
        return {}
    if not isinstance(v, dict):
        raise SourceProfileError(f"{where}: {'missing or ' if v is None else ''}not an object")
    return v


def _number(v: Any, where: str, nullable: bool = False, minimum: float | None = None):
    if v is None and nullable:
        return None
    if not _is_number(v):
        raise SourceProfileError(f"{where}: must be a number{' or null' if nullable else ''}"
                                 f"{', got ' + json.dumps(v) if v is not None else ' (missing)'}")
    if minimum is not None and v < minimum:
        raise SourceProfileError(f"{where}: must be at least {minimum}, got {v}")
    return v


def _numbers(v: Any, where: str, nullable_values: bool = False,
             required: bool = True) -> dict[str, Any]:
    obj = _object(v, where, required)
    for k, x in obj.items():
        _number(x, f"{where}.{k}", nullable=nullable_values)
    return obj


def _string(v: Any, where: str, nullable: bool = False) -> str | None:
    if v is None and nullable:
        return None
    if not isinstance(v, str) or (not nullable and not v):
        raise SourceProfileError(f"{where}: missing or not a string")
    return v


def _schema(doc: Any, schema: str) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise SourceProfileError("document: must be a JSON object")
    if doc.get("schema") != schema:
        raise SourceProfileError(f"schema: expected \"{schema}\", got {doc.get('schema')!r}")
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise SourceProfileError(f"schema_version: this reader knows version {SCHEMA_VERSION}, "
                                 f"got {doc.get('schema_version')!r}")
    return doc


def _line(raw: Any, where: str) -> Line:
    raw = _object(raw, where)
    file = _string(raw.get("file"), f"{where}.file")
    line = raw.get("line")
    if not isinstance(line, int) or isinstance(line, bool) or line < 1:
        raise SourceProfileError(f"{where}.line: must be a positive integer, got "
                                 f"{json.dumps(line)}")
    code = _string(raw.get("code"), f"{where}.code", nullable=True)
    pcs = raw.get("pcs")
    if not isinstance(pcs, int) or isinstance(pcs, bool) or pcs < 0:
        raise SourceProfileError(f"{where}.pcs: must be a count, got {json.dumps(pcs)}")
    counters = _numbers(raw.get("counters"), f"{where}.counters")
    derived = _numbers(raw.get("derived"), f"{where}.derived", nullable_values=True)
    samples = _number(raw.get("samples"), f"{where}.samples", minimum=0)
    share = _number(raw.get("sample_share"), f"{where}.sample_share", nullable=True, minimum=0)
    stalls = _numbers(raw.get("stalls"), f"{where}.stalls", required=False)
    return Line(file=file, line=line, code=code, pcs=pcs, counters=counters, derived=derived,
                samples=samples, sample_share=share, stalls=stalls)


def _kernel(i: int, raw: Any) -> Kernel:
    where = f"kernels[{i}]"
    raw = _object(raw, where)
    name = _string(raw.get("name"), f"{where}.name")
    function = _string(raw.get("function"), f"{where}.function", nullable=True) or ""
    lines_raw = raw.get("lines")
    if not isinstance(lines_raw, list):
        raise SourceProfileError(f"{where}.lines: missing or not a list")
    lines = [_line(ln, f"{where}.lines[{j}]") for j, ln in enumerate(lines_raw)]
    seen: dict[tuple[str, int], int] = {}
    for j, ln in enumerate(lines):
        if (ln.file, ln.line) in seen:
            raise SourceProfileError(f"{where}.lines[{j}]: {ln.file}:{ln.line} again (first at "
                                     f"lines[{seen[(ln.file, ln.line)]}])")
        seen[(ln.file, ln.line)] = j
    # The schema sorts lines by file then line; the pages rely on that order, so make it so.
    lines.sort(key=lambda ln: (ln.file, ln.line))
    totals = _numbers(raw.get("totals"), f"{where}.totals")
    stalls = _numbers(raw.get("stalls"), f"{where}.stalls")
    un = _object(raw.get("unattributed"), f"{where}.unattributed")
    for key in ("pcs", "samples"):
        _number(un.get(key), f"{where}.unattributed.{key}", minimum=0)
    _numbers(un.get("counters"), f"{where}.unattributed.counters")
    _numbers(un.get("stalls"), f"{where}.unattributed.stalls", required=False)
    has_line_info = raw.get("has_line_info")
    if has_line_info is not None and not isinstance(has_line_info, bool):
        raise SourceProfileError(f"{where}.has_line_info: must be true or false")
    instructions = raw.get("instructions")
    if instructions is not None:
        _number(instructions, f"{where}.instructions", minimum=0)
    return Kernel(index=i, name=name, function=function, has_line_info=has_line_info,
                  instructions=instructions, totals=totals, stalls=stalls, lines=lines,
                  unattributed=un)


def _check_parts(doc: dict[str, Any]) -> None:
    for key in ("variant", "scene", "gpu", "git_commit", "source_root"):
        _string(doc.get(key), key, nullable=True)
    _object(doc.get("settings"), "settings", required=False)
    for part in ("sass", "sampling", "check", "costs"):
        obj = _object(doc.get(part), part, required=False)
        if "status" in obj:
            _string(obj["status"], f"{part}.status")
    sampling = _object(doc.get("sampling"), "sampling", required=False)
    for key in ("period_log2", "period_cycles", "samples", "dropped", "non_user_kernel_samples"):
        if key in sampling:
            _number(sampling[key], f"sampling.{key}", nullable=True, minimum=0)
    rows = _object(doc.get("check"), "check", required=False).get("rows")
    if rows is not None:
        if not isinstance(rows, list):
            raise SourceProfileError("check.rows: not a list")
        for j, row in enumerate(rows):
            _object(row, f"check.rows[{j}]")


def _read_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise SourceProfileError(f"{path}: cannot read ({e.strerror})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SourceProfileError(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: "
                                 f"{e.msg})") from None


def _named(path: str, fn):
    """Runs `fn`, prefixing an error's field with the file it is in."""
    try:
        return fn()
    except SourceProfileError as e:
        msg = str(e)
        raise SourceProfileError(msg if msg.startswith(path) else f"{path}: {msg}") from None


def _finding(raw: Any, where: str) -> Finding:
    raw = _object(raw, where)
    rank = raw.get("rank")
    if not isinstance(rank, int) or isinstance(rank, bool) or rank < 1:
        raise SourceProfileError(f"{where}.rank: must be a positive integer, got "
                                 f"{json.dumps(rank)}")
    est = _object(raw.get("estimate"), f"{where}.estimate")
    lines_raw = raw.get("lines")
    if not isinstance(lines_raw, list):
        raise SourceProfileError(f"{where}.lines: missing or not a list")
    lines = []
    for j, ln in enumerate(lines_raw):
        w = f"{where}.lines[{j}]"
        ln = _object(ln, w)
        _string(ln.get("file"), f"{w}.file")
        _number(ln.get("line"), f"{w}.line", minimum=1)
        _string(ln.get("code"), f"{w}.code", nullable=True)
        _number(ln.get("samples"), f"{w}.samples", minimum=0)
        lines.append(ln)
    bound = est.get("bound")
    if not isinstance(bound, bool):
        raise SourceProfileError(f"{where}.estimate.bound: must be true or false")
    return Finding(rank=rank, cause=_string(raw.get("cause"), f"{where}.cause"),
                   title=_string(raw.get("title"), f"{where}.title"), lines=lines,
                   gain=_number(est.get("gain"), f"{where}.estimate.gain", nullable=True),
                   standalone_gain=_number(est.get("standalone_gain"),
                                           f"{where}.estimate.standalone_gain", nullable=True),
                   bound=bound, model=_string(est.get("model"), f"{where}.estimate.model"),
                   advice=_string(raw.get("advice"), f"{where}.advice"),
                   evidence=_object(raw.get("evidence"), f"{where}.evidence", required=False))


def _advice(doc: dict[str, Any]) -> tuple[dict[str, list[Finding]], str | None]:
    raw = doc.get("advice")
    if raw is None:
        return {}, None
    if isinstance(raw, dict) and "error" in raw:
        return {}, _string(raw.get("error"), "advice.error")
    if not isinstance(raw, list):
        raise SourceProfileError("advice: not a list")
    out: dict[str, list[Finding]] = {}
    for i, k in enumerate(raw):
        where = f"advice[{i}]"
        k = _object(k, where)
        key = _string(k.get("function"), f"{where}.function", nullable=True) or \
            _string(k.get("name"), f"{where}.name")
        findings = k.get("findings")
        if not isinstance(findings, list):
            raise SourceProfileError(f"{where}.findings: missing or not a list")
        out[key] = [_finding(f, f"{where}.findings[{j}]") for j, f in enumerate(findings)]
    return out, None


def parse_profile(doc: Any, path: str = "<profile>") -> Profile:
    def parse():
        _schema(doc, PROFILE_SCHEMA)
        _check_parts(doc)
        kernels = doc.get("kernels")
        if not isinstance(kernels, list):
            raise SourceProfileError("kernels: missing or not a list")
        advice, advice_error = _advice(doc)
        return Profile(path=path, raw=doc, kernels=[_kernel(i, k) for i, k in enumerate(kernels)],
                       advice=advice, advice_error=advice_error)
    return _named(path, parse)


def load_profile(path: str) -> Profile:
    """Loads and validates a `raylab-source-profile` document."""
    return parse_profile(_named(path, lambda: _read_json(path)), path)


def _diff_side(v: Any, where: str) -> dict[str, float | None] | None:
    if v is None:
        return None  # the line is in the other kernel only
    return _numbers(v, where, nullable_values=True)


def parse_diff(doc: Any, path: str = "<diff>") -> Diff:
    def parse():
        _schema(doc, DIFF_SCHEMA)
        sides = {}
        for s in ("a", "b"):
            side = _object(doc.get(s), s)
            for key in ("variant", "kernel", "profile"):
                _string(side.get(key), f"{s}.{key}", nullable=True)
            sides[s] = side
        totals = _object(doc.get("totals"), "totals", required=False)
        for s in ("a", "b"):
            _numbers(totals.get(s), f"totals.{s}", required=False)
        raw_lines = doc.get("lines")
        if not isinstance(raw_lines, list):
            raise SourceProfileError("lines: missing or not a list")
        lines = []
        for j, raw in enumerate(raw_lines):
            where = f"lines[{j}]"
            raw = _object(raw, where)
            line = raw.get("line")
            if not isinstance(line, int) or isinstance(line, bool) or line < 1:
                raise SourceProfileError(f"{where}.line: must be a positive integer, got "
                                         f"{json.dumps(line)}")
            a = _diff_side(raw.get("a"), f"{where}.a")
            b = _diff_side(raw.get("b"), f"{where}.b")
            if a is None and b is None:
                raise SourceProfileError(f"{where}: neither a nor b has the line")
            lines.append(DiffLine(
                file=_string(raw.get("file"), f"{where}.file"), line=line,
                code=_string(raw.get("code"), f"{where}.code", nullable=True), a=a, b=b,
                delta=_numbers(raw.get("delta"), f"{where}.delta", nullable_values=True),
                score=_number(raw.get("score"), f"{where}.score", minimum=0)))
        lines.sort(key=lambda ln: -ln.score)  # ranked already; stable, so ties stay as written
        return Diff(path=path, raw=doc, a=sides["a"], b=sides["b"],
                    totals={s: totals.get(s) or {} for s in ("a", "b")}, lines=lines)
    return _named(path, parse)


def load_diff(path: str) -> Diff:
    """Loads and validates a `raylab-source-diff` document."""
    return parse_diff(_named(path, lambda: _read_json(path)), path)
