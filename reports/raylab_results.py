"""Reads a raylab results file (docs/results-schema.md, version 1) into plain Python objects.

Both forms are accepted: the final JSON document (`RESULTS.json`) and the JSON-lines file the
runner appends while it works (`RESULTS.json.jsonl`: line 1 the header, each later line one
record). Validation is strict about what the reports read and names the field that is wrong
(`records[3].timing.wall_ms_stats.median: missing`), so a bad file fails with a reason instead of
a wrong table. Fields the reports do not read are kept but not checked.
"""

from __future__ import annotations

import json
import math
import os
import re
import statistics
import sys
from dataclasses import dataclass, field
from typing import Any

SCHEMA = "raylab-results"
SCHEMA_VERSION = 1
STATS_FIELDS = ("median", "mean", "min", "max", "stddev")


class ResultsError(ValueError):
    """A results file that cannot be read or does not follow the schema."""


@dataclass
class TimeStats:
    samples: list[float]
    median: float
    mean: float
    min: float
    max: float
    stddev: float

    @property
    def rel_noise(self) -> float:
        return self.stddev / self.mean if self.mean else 0.0

    def get(self, stat: str) -> float:
        return getattr(self, stat)


@dataclass
class Record:
    index: int
    raw: dict[str, Any]
    id: str
    status: str
    error: str | None
    params: dict[str, Any]
    variant: str
    wall: TimeStats | None
    kernel: TimeStats | None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def point_key(self, exclude: tuple[str, ...] = ("variant",)) -> tuple:
        """The point's parameters without `exclude`, as a hashable, ordered key."""
        return tuple(sorted((k, _hashable(v)) for k, v in self.params.items() if k not in exclude))

    def time(self, which: str = "wall") -> TimeStats | None:
        """Wall time, or kernel time where the record has it (`which="kernel"`)."""
        if which == "kernel" and self.kernel is not None:
            return self.kernel
        return self.wall

    @property
    def device(self) -> str:
        return str(self.raw.get("device") or "")

    @property
    def gpu(self) -> str:
        return str(self.raw.get("gpu") or "")

    @property
    def rays(self) -> float | None:
        return _number_or_none(self.raw.get("rays"))

    @property
    def rays_per_second(self) -> float | None:
        return _number_or_none(self.raw.get("rays_per_second"))

    def metrics(self) -> dict[str, dict[str, Any]]:
        """Frame-level metric values: name -> {"value", "unit", "source"}.

        GPU metrics come from `metrics.values`; CPU counters (`metrics.cpu`) are merged in with
        their units. Entries whose value is missing or not a number are left out.
        """
        m = self.raw.get("metrics")
        if not isinstance(m, dict):
            return {}
        out: dict[str, dict[str, Any]] = {}
        for group in (m.get("values"), m.get("cpu")):
            if not isinstance(group, dict):
                continue
            for name, entry in group.items():
                if isinstance(entry, dict):
                    value = _number_or_none(entry.get("value"))
                    unit = str(entry.get("unit") or "")
                    source = entry.get("source") or []
                else:
                    value, unit, source = _number_or_none(entry), _cpu_unit(name), []
                if value is None:
                    continue
                if isinstance(source, str):
                    source = [source]
                out[name] = {"value": value, "unit": unit, "source": list(source)}
        return out

    def image_error(self, kind: str = "error_vs_converged") -> dict[str, float] | None:
        e = self.raw.get(kind)
        return e if isinstance(e, dict) else None


@dataclass
class Results:
    path: str
    header: dict[str, Any]
    records: list[Record] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    flip_info: dict[str, Any] | None = None  # the FLIP sidecar's "flip" object, when merged

    @property
    def experiment_name(self) -> str:
        exp = self.header.get("experiment") or {}
        return str(exp.get("name") or "")

    @property
    def environment(self) -> dict[str, Any]:
        env = self.header.get("environment")
        return env if isinstance(env, dict) else {}

    @property
    def base_dir(self) -> str:
        return os.path.dirname(os.path.abspath(self.path))

    def gpu_names(self) -> list[str]:
        gpus = self.environment.get("gpus") or {}
        names = [str(d.get("name")) for d in gpus.get("devices") or [] if isinstance(d, dict)]
        return [n for n in names if n and n != "None"]

    def variants(self) -> list[str]:
        """Variants in the order they first appear (the spec's order)."""
        seen: dict[str, None] = {}
        for r in self.records:
            seen.setdefault(r.variant, None)
        return list(seen)

    def resolve(self, relpath: str) -> str:
        return relpath if os.path.isabs(relpath) else os.path.join(self.base_dir, relpath)


def _hashable(v: Any) -> Any:
    if isinstance(v, (list, dict)):
        return json.dumps(v, sort_keys=True)
    return v


def _number_or_none(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return v if math.isfinite(v) else None


def _cpu_unit(name: str) -> str:
    if name.endswith("_ms"):
        return "ms"
    if name.endswith("_bytes"):
        return "B"
    return ""


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _stats(where: str, timing: dict[str, Any], key: str, required: bool) -> TimeStats | None:
    samples = timing.get(key)
    stats = timing.get(key + "_stats")
    if samples == [] and stats is None:
        samples = None  # how the runner says "not measured" (kernel time of a CPU variant)
    if samples is None and stats is None:
        if required:
            raise ResultsError(f"{where}.{key}: missing")
        return None
    if samples is None:
        samples = []
    if not isinstance(samples, list) or not all(_is_number(s) for s in samples):
        raise ResultsError(f"{where}.{key}: must be a list of numbers (milliseconds)")
    if any(s < 0 for s in samples):
        raise ResultsError(f"{where}.{key}: negative time")
    if stats is None:
        if not samples:
            raise ResultsError(f"{where}.{key}: empty and no {key}_stats")
        stats = {
            "median": statistics.median(samples),
            "mean": statistics.fmean(samples),
            "min": min(samples),
            "max": max(samples),
            "stddev": statistics.stdev(samples) if len(samples) > 1 else 0.0,
        }
    if not isinstance(stats, dict):
        raise ResultsError(f"{where}.{key}_stats: must be an object")
    for f in STATS_FIELDS:
        if f not in stats:
            raise ResultsError(f"{where}.{key}_stats.{f}: missing")
        if not _is_number(stats[f]):
            raise ResultsError(f"{where}.{key}_stats.{f}: must be a finite number")
    if stats["min"] > stats["max"]:
        raise ResultsError(f"{where}.{key}_stats: min > max")
    return TimeStats(samples=[float(s) for s in samples],
                     **{f: float(stats[f]) for f in STATS_FIELDS})


def _record(i: int, raw: Any) -> Record:
    where = f"records[{i}]"
    if not isinstance(raw, dict):
        raise ResultsError(f"{where}: must be an object")
    rid = raw.get("id")
    if not isinstance(rid, str) or not rid:
        raise ResultsError(f"{where}.id: missing or not a string")
    status = raw.get("status")
    if status not in ("ok", "failed"):
        raise ResultsError(f"{where}.status: must be \"ok\" or \"failed\", got {status!r}")
    params = raw.get("params")
    if not isinstance(params, dict):
        raise ResultsError(f"{where}.params: missing or not an object")
    variant = params.get("variant")
    if not isinstance(variant, str) or not variant:
        raise ResultsError(f"{where}.params.variant: missing or not a string")
    error = raw.get("error")
    if status == "failed" and not (isinstance(error, str) and error):
        raise ResultsError(f"{where}.error: a failed record must say why")
    timing = raw.get("timing")
    wall = kernel = None
    if status == "ok":
        if not isinstance(timing, dict):
            raise ResultsError(f"{where}.timing: missing or not an object")
        wall = _stats(f"{where}.timing", timing, "wall_ms", required=True)
        kernel = _stats(f"{where}.timing", timing, "kernel_ms", required=False)
    elif isinstance(timing, dict):
        try:
            wall = _stats(f"{where}.timing", timing, "wall_ms", required=False)
            kernel = _stats(f"{where}.timing", timing, "kernel_ms", required=False)
        except ResultsError:
            wall = kernel = None  # a failed record keeps what it had; don't trust partial timing
    for key in ("rays", "rays_per_second", "scene_ms", "prepare_ms"):
        if raw.get(key) is not None and not _is_number(raw[key]):
            raise ResultsError(f"{where}.{key}: must be a number")
    for key in ("error_vs_same_seed", "error_vs_converged"):
        e = raw.get(key)
        if e is None:
            continue
        if not isinstance(e, dict):
            raise ResultsError(f"{where}.{key}: must be an object or null")
        for k in ("rmse", "relative_mse", "flip_mean"):
            if k in e and e[k] is not None and not _is_number(e[k]):
                raise ResultsError(f"{where}.{key}.{k}: must be a finite number")
    m = raw.get("metrics")
    if m is not None and not isinstance(m, dict):
        raise ResultsError(f"{where}.metrics: must be an object")
    if isinstance(m, dict) and m.get("values") is not None and not isinstance(m["values"], dict):
        raise ResultsError(f"{where}.metrics.values: must be an object")
    for key in ("image", "source_profile"):
        if raw.get(key) is not None and not isinstance(raw[key], str):
            raise ResultsError(f"{where}.{key}: must be a path string")
    return Record(index=i, raw=raw, id=rid, status=status, error=error, params=params,
                  variant=variant, wall=wall, kernel=kernel)


def _check_header(header: Any, where: str) -> dict[str, Any]:
    if not isinstance(header, dict):
        raise ResultsError(f"{where or 'document'}: must be a JSON object")
    if header.get("schema") != SCHEMA:
        raise ResultsError(f"{where}schema: expected \"{SCHEMA}\", got {header.get('schema')!r}")
    if header.get("schema_version") != SCHEMA_VERSION:
        raise ResultsError(f"{where}schema_version: this reader knows version {SCHEMA_VERSION}, "
                           f"got {header.get('schema_version')!r}")
    exp = header.get("experiment")
    if not isinstance(exp, dict) or not isinstance(exp.get("name"), str):
        raise ResultsError(f"{where}experiment.name: missing or not a string")
    env = header.get("environment")
    if env is not None and not isinstance(env, dict):
        raise ResultsError(f"{where}environment: must be an object")
    return header


def _finish(path: str, header: dict[str, Any], raw_records: list[Any],
            warnings: list[str]) -> Results:
    records = [_record(i, r) for i, r in enumerate(raw_records)]
    ids: dict[str, int] = {}
    for r in records:
        if r.id in ids:
            raise ResultsError(f"records[{r.index}].id: duplicate of records[{ids[r.id]}] "
                               f"({r.id})")
        ids[r.id] = r.index
    res = Results(path=path, header=header, records=records, warnings=warnings)
    merge_flip(res)
    return res


FLIP_SIDECAR_SCHEMA = "raylab-flip"
ERROR_FIELDS = ("error_vs_same_seed", "error_vs_converged")


def flip_sidecar_path(path: str) -> str:
    for ext in (".json.jsonl", ".jsonl", ".json"):
        if path.endswith(ext):
            return path[: -len(ext)] + ".flip.json"
    return path + ".flip.json"


def merge_flip(res: Results) -> int:
    """Merges RESULTS.flip.json (flip_errors.py; docs/results-schema.md) into the records:
    each error object its sidecar entry has gets `flip_mean`. An entry counts only for the
    record whose `image` it names, and only while that file (when present) has the size and
    modification time it had when FLIP was computed. Returns the number of values merged; a missing or unreadable sidecar
    merges none (FLIP is an addition: the rest of the file reads as before)."""
    side = flip_sidecar_path(res.path)
    if not os.path.isfile(side):
        return 0
    try:
        with open(side, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        res.warnings.append(f"{side}: ignored ({getattr(e, 'msg', None) or e})")
        return 0
    entries = doc.get("records") if isinstance(doc, dict) and \
        doc.get("schema") == FLIP_SIDECAR_SCHEMA else None
    if not isinstance(entries, dict):
        res.warnings.append(f"{side}: ignored (not a {FLIP_SIDECAR_SCHEMA} document)")
        return 0
    res.flip_info = doc.get("flip") if isinstance(doc.get("flip"), dict) else {}
    merged = 0
    for rec in res.records:
        entry = entries.get(rec.id)
        if not isinstance(entry, dict) or entry.get("image") != rec.raw.get("image"):
            continue
        image = res.resolve(rec.raw["image"]) if rec.raw.get("image") else None
        stamp = entry.get("image_stamp")
        if image and os.path.isfile(image) and isinstance(stamp, list) and len(stamp) == 2:
            st = os.stat(image)
            if [st.st_size, st.st_mtime_ns] != stamp:
                continue  # the image was rewritten since (a --force run): not its FLIP
        for fld in ERROR_FIELDS:
            e, err = entry.get(fld), rec.raw.get(fld)
            if isinstance(e, dict) and isinstance(err, dict) and _is_number(e.get("flip_mean")):
                err["flip_mean"] = float(e["flip_mean"])
                merged += 1
    return merged


def load(path: str) -> Results:
    """Loads and validates `path` (JSON document, or JSON lines when it ends in .jsonl)."""
    warnings: list[str] = []
    if not os.path.exists(path) and os.path.exists(path + ".jsonl"):
        # The run did not finish (no final document yet): read what it appended.
        warnings.append(f"{path} does not exist; read the unfinished run's {path}.jsonl")
        path += ".jsonl"
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise ResultsError(f"{path}: cannot read ({e.strerror})") from None
    try:
        if path.endswith(".jsonl"):
            res = _load_jsonl(path, text)
            res.warnings[:0] = warnings
            return res
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise ResultsError(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: "
                               f"{e.msg})") from None
        _check_header(doc, "")
        records = doc.get("records")
        if not isinstance(records, list):
            raise ResultsError("records: missing or not a list")
        hdr = {k: v for k, v in doc.items() if k != "records"}
        return _finish(path, hdr, records, [])
    except ResultsError as e:
        msg = str(e)
        raise ResultsError(msg if msg.startswith(path) else f"{path}: {msg}") from None


def _load_jsonl(path: str, text: str) -> Results:
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ResultsError("empty file (line 1 must be the header)")
    warnings: list[str] = []
    objs: list[Any] = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            objs.append(json.loads(line))
        except json.JSONDecodeError as e:
            if n == len(lines) and n > 1:
                # The runner was stopped while writing the last point: everything before it
                # is whole, so read that and say what was dropped.
                warnings.append(f"line {n}: incomplete last record dropped ({e.msg})")
                break
            raise ResultsError(f"line {n}: not valid JSON ({e.msg})") from None
    header = _check_header(objs[0], "line 1: ")
    try:
        return _finish(path, header, objs[1:], warnings)
    except ResultsError as e:
        # records[i] is line i + 2 of the file (blank lines aside): say both.
        raise ResultsError(re.sub(r"records\[(\d+)\]",
                                  lambda m: f"line {int(m.group(1)) + 2} (records[{m.group(1)}])",
                                  str(e), count=1)) from None


if __name__ == "__main__":  # a quick check: python3 raylab_results.py FILE
    try:
        res = load(sys.argv[1])
    except ResultsError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    print(f"{res.experiment_name}: {len(res.records)} records, variants {res.variants()}")
