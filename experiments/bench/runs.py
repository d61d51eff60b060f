"""raylab bench: the spec's points run on every ref's build, interleaved, and merged per ref.

Interleaving. Each point is run `rounds` times on every ref, one `raylab run SPEC --only ID`
per (point, ref, round), in the order A, B, ... for one round and ... B, A for the next (the
order flips at every round of every point: a global counter, so with one round the order flips
from point to point). Every run is a whole point under the spec's own stopping rule (warm-up,
then runs until the noise target or a limit), so each ref gets the same rule, the same number
of attempts and the same positions in time: a drift of the machine (clocks, temperature, other
load) that is linear over a pair of rounds adds the same to every ref, and none of it can pass
for a difference between refs. The rounds' timed runs are then pooled into one record per
point and ref (all samples kept, the statistics recomputed), which `raylab compare`'s noise
test reads as it reads any record. Running each repetition as its own process would cost a
warm-up and a `prepare` per frame; running a ref's whole point once, then the other's, would
leave a drift between the two in the comparison: rounds are the middle way.

Layout under the output folder DIR:

    DIR/<label>.json          per ref: the pooled records, the header of its first run with a
                              `bench` object (ref, commit, diff hash, build, rounds)
    DIR/runs/<label>/p<NNN>-r<R>.json (+ .log)    each `raylab run` of one point and round
    DIR/runs/<label>/refs/, images/               shared by that ref's runs (each run's
                              RESULTS.refs/ and RESULTS.images/ link there), so a reference
                              image is rendered once per ref, not once per round
"""

from __future__ import annotations

import json
import math
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

from .builds import Build, write_json

DRY_RUN_LINE = re.compile(r"^\s*(\d+)\s+(?:done\s+)?(\S+)\s+(\S+=\S+)\s*$")
DURATION = re.compile(r"^(?:(\d+)h)?(?:(\d+)m)?(?:([\d.]+)s)?$")


class RefRunError(Exception):
    """One ref's binary cannot run this spec (it refuses the spec, or crashed)."""


class Interrupted(Exception):
    """SIGINT or SIGTERM: stop, keep what is measured (a later --resume goes on)."""


def parse_duration(text: str) -> float | None:
    m = DURATION.match(text.strip())
    if not m or not any(m.groups()):
        return None
    h, mi, s = m.groups()
    return int(h or 0) * 3600 + int(mi or 0) * 60 + float(s or 0)


def format_duration(seconds: float | None) -> str:
    """As raylab run prints durations: 1.2s, 12s, 3m05s, 1h02m."""
    if seconds is None or not seconds >= 0 or math.isinf(seconds):
        return "?"
    if seconds < 10:
        return f"{seconds:.1f}s"
    s = int(seconds + 0.5)
    if s >= 3600:
        return f"{s // 3600}h{(s // 60) % 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


def _tail(text: str, lines: int = 20) -> str:
    return "\n".join(text.rstrip("\n").splitlines()[-lines:])


def ref_env(build: Build) -> dict:
    env = dict(os.environ)
    # Each build finds scenes and scripts in its own checkout, not in the caller's.
    env["RAYLAB_SOURCE_DIR"] = build.source_dir
    return env


@dataclass
class PlannedPoint:
    id: str
    estimate_s: float | None


def dry_run(build: Build, spec: str, only: list[str]) -> list[PlannedPoint]:
    """The points this build's `raylab run --dry-run` plans, with its rough estimates."""
    cmd = [build.binary, "run", spec, "--dry-run"]
    for pattern in only:
        cmd += ["--only", pattern]
    p = subprocess.run(cmd, capture_output=True, text=True, env=ref_env(build), check=False)
    if p.returncode != 0:
        raise RefRunError(f"raylab run --dry-run exited {p.returncode}: " +
                          (_tail(p.stderr, 5) or _tail(p.stdout, 5)))
    points = []
    for line in p.stdout.splitlines():
        m = DRY_RUN_LINE.match(line)
        if m:
            points.append(PlannedPoint(m.group(3), parse_duration(m.group(2))))
    return points


def params_from_id(point_id: str) -> dict:
    params: dict = {}
    for part in point_id.split(";"):
        k, _, v = part.partition("=")
        params[k] = int(v) if re.fullmatch(r"-?\d+", v) else v
    return params


def failed_record(point_id: str, error: str) -> dict:
    return {"id": point_id, "status": "failed", "error": error,
            "params": params_from_id(point_id), "timing": None}


# ---------------------------------------------------------------------------------------------
# Pooling the rounds

def _stats(samples: list[float]) -> dict:
    n = len(samples)
    s = sorted(samples)
    median = s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
    mean = sum(s) / n
    stddev = statistics.stdev(s) if n > 1 else 0.0
    return {"median": median, "mean": mean, "min": s[0], "max": s[-1], "stddev": stddev,
            "rel_noise": stddev / mean if mean > 0 else 0.0}


def pool_rounds(rounds: list[dict], info: list[dict]) -> dict:
    """One record from a point's rounds: all timed runs pooled, statistics recomputed; a
    failed round makes the record failed (with that round's error). `info` per round: its
    file and position, kept in the record's `bench.rounds`."""
    for r, i in zip(rounds, info):
        t = r.get("timing") if isinstance(r.get("timing"), dict) else {}
        i.update(status=r.get("status"), runs=t.get("runs"),
                 median_ms=(t.get("wall_ms_stats") or {}).get("median"),
                 stop_reason=t.get("stop_reason"))
    failed = [r for r in rounds if r.get("status") != "ok"]
    if failed:
        out = dict(failed[0])
        out["bench"] = {"rounds": info}
        return out
    out = json.loads(json.dumps(rounds[0]))
    timing = out["timing"]
    for key in ("wall_ms", "kernel_ms"):
        samples = [s for r in rounds for s in (r["timing"].get(key) or [])]
        if samples and all(r["timing"].get(key) for r in rounds):
            timing[key] = samples
            timing[key + "_stats"] = _stats(samples)
    timing["runs"] = sum(int(r["timing"].get("runs") or 0) for r in rounds)
    timing["warmup_runs"] = sum(int(r["timing"].get("warmup_runs") or 0) for r in rounds)
    timing["stop_reason"] = "; ".join(f"round {k + 1}: {r['timing'].get('stop_reason')}"
                                      for k, r in enumerate(rounds))
    wall = timing["wall_ms_stats"]["median"]
    kernel = (timing.get("kernel_ms_stats") or {}).get("median")
    if isinstance(out.get("rays"), (int, float)) and (kernel or wall):
        out["rays_per_second"] = out["rays"] / ((kernel or wall) / 1000)
    out["bench"] = {"rounds": info}
    return out


# ---------------------------------------------------------------------------------------------
# Progress, as raylab run prints it

class Progress:
    """Steps done, the ETA, a bar on a terminal and one line per finished step (stderr).

    The ETA is the rough estimate of what is left, scaled by how far off the estimate was for
    the steps done so far (as raylab run scales its cost model)."""

    def __init__(self, total: int, estimates_s: float, stream=None):
        self.total = total
        self.done = 0
        self.remaining_estimate = estimates_s
        self.done_estimate = 0.0
        self.done_actual = 0.0
        self.start = time.monotonic()
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()

    def eta(self) -> float | None:
        scale = self.done_actual / self.done_estimate if self.done_estimate > 0 else 1.0
        return max(0.0, self.remaining_estimate * scale)

    def started(self, label: str, detail: str = "") -> None:
        if not self.tty:
            return
        width = 24
        filled = int(self.done / self.total * width) if self.total else width
        bar = "#" * filled + "." * (width - filled)
        text = label + (f" {detail}" if detail else "")
        text = text if len(text) <= 70 else text[:67] + "..."
        self.stream.write(f"\r\033[K[{bar}] {self.done}/{self.total}  ETA "
                          f"{format_duration(self.eta())}  {text}")
        self.stream.flush()

    def finished(self, label: str, summary: str, estimate_s: float, actual_s: float) -> None:
        self.done += 1
        self.remaining_estimate = max(0.0, self.remaining_estimate - estimate_s)
        self.done_estimate += estimate_s
        self.done_actual += actual_s
        line = (f"[{self.done}/{self.total}] {label}  {summary}  (elapsed "
                f"{format_duration(time.monotonic() - self.start)}, ETA "
                f"{format_duration(self.eta())})")
        self.stream.write(("\r\033[K" if self.tty else "") + line + "\n")
        self.stream.flush()

    def skip(self, estimate_s: float) -> None:
        """A step already done (resume): out of the count and the estimate."""
        self.done += 1
        self.remaining_estimate = max(0.0, self.remaining_estimate - estimate_s)

    def note(self, text: str) -> None:
        self.stream.write(("\r\033[K" if self.tty else "") + "  " + text + "\n")
        self.stream.flush()


def record_summary(r: dict) -> str:
    """The one-line outcome of a point, as raylab run prints it."""
    if r.get("status") != "ok":
        return f"FAILED: {r.get('error') or '?'}"
    t = r["timing"]
    s = t["wall_ms_stats"]
    text = f"ok  {s['median']:.3f} ms median of {t['runs']} (noise {s['rel_noise'] * 100:.1f}%)"
    k = t.get("kernel_ms_stats")
    if k:
        text += f", kernel {k['median']:.3f} ms"
    return text


# ---------------------------------------------------------------------------------------------
# Running the points

@dataclass
class RefPlan:
    build: Build
    points: list[PlannedPoint]
    label: str = ""

    @property
    def ids(self) -> list[str]:
        return [p.id for p in self.points]


@dataclass
class Measured:
    """Per ref label: point id -> pooled record, and the headers of the runs."""
    records: dict[str, dict[str, dict]] = field(default_factory=dict)
    headers: dict[str, list[dict]] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)   # label -> why it could not run


def _ensure_link(link: str, target: str) -> None:
    os.makedirs(os.path.join(os.path.dirname(link), target), exist_ok=True)
    if os.path.islink(link) or os.path.exists(link):
        return
    os.symlink(target, link)


def _read_results(path: str) -> dict | None:
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        return doc if isinstance(doc, dict) and isinstance(doc.get("records"), list) else None
    except (OSError, ValueError):
        return None


def run_point(build: Build, spec: str, point_id: str, out: str,
              stop: Callable[[], bool]) -> tuple[dict, dict | None]:
    """One `raylab run SPEC -o OUT --only ID` on this build: (its record, its header)."""
    base = out[: -len(".json")]
    _ensure_link(base + ".refs", "refs")
    _ensure_link(base + ".images", "images")
    for leftover in (out, out + ".jsonl"):
        if os.path.exists(leftover):
            os.remove(leftover)
    cmd = [build.binary, "run", spec, "-o", out, "--only", point_id]
    with open(base + ".log", "w", encoding="utf-8") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=ref_env(build))
        while True:
            try:
                rc = p.wait()
                break
            except KeyboardInterrupt:
                continue  # the run got the signal too: it stops after its render
    if rc == 130 or stop():
        for leftover in (out, out + ".jsonl"):
            if os.path.exists(leftover):
                os.remove(leftover)
        raise Interrupted()
    doc = _read_results(out)
    if doc is None or rc not in (0,):
        with open(base + ".log", encoding="utf-8", errors="replace") as f:
            log_text = f.read()
        if rc == 2:
            raise RefRunError(f"raylab run exited 2 (the build refuses the spec or the "
                              f"arguments): {_tail(log_text, 3)}")
        return failed_record(point_id, f"raylab run exited {rc}: {_tail(log_text, 1)}"), None
    records = [r for r in doc["records"] if isinstance(r, dict) and r.get("id") == point_id]
    if not records:
        return failed_record(point_id, "raylab run recorded no such point"), doc
    header = {k: v for k, v in doc.items() if k != "records"}
    return records[0], header


def done_run(out: str, point_id: str) -> tuple[dict, dict] | None:
    doc = _read_results(out)
    if doc is None:
        return None
    records = [r for r in doc["records"] if isinstance(r, dict) and r.get("id") == point_id]
    if not records:
        return None
    return records[0], {k: v for k, v in doc.items() if k != "records"}


def order_for(step: int, labels: list[str]) -> list[str]:
    return list(labels) if step % 2 == 0 else list(reversed(labels))


def measure(plans: dict[str, RefPlan], point_ids: list[str], estimates: dict[str, float],
            spec: str, rounds: int, out_dir: str, progress: Progress,
            stop: Callable[[], bool]) -> Measured:
    """Runs every point on every ref, interleaved (module docstring), pooling the rounds."""
    labels = list(plans)
    measured = Measured(records={label: {} for label in labels},
                        headers={label: [] for label in labels})
    raw: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    step = 0
    for n, pid in enumerate(point_ids, 1):
        for r in range(1, rounds + 1):
            order = order_for(step, labels)
            step += 1
            for position, label in enumerate(order):
                plan = plans[label]
                est = estimates.get(pid, 1.0)
                if pid not in plan.ids:
                    continue  # not in this build's plan: not counted in the progress either
                if label in measured.failures:
                    progress.skip(est)
                    continue
                folder = os.path.join(out_dir, "runs", label)
                os.makedirs(folder, exist_ok=True)
                out = os.path.join(folder, f"p{n:03d}-r{r}.json")
                info = {"round": r, "position": position + 1, "of": len(order),
                        "file": os.path.relpath(out, out_dir)}
                previous = done_run(out, pid)
                step_label = f"{label} point {n}/{len(point_ids)} round {r}/{rounds}"
                if previous:
                    raw.setdefault((label, pid), []).append((previous[0], info))
                    measured.headers[label].append(previous[1])
                    progress.skip(est)
                    continue
                progress.started(step_label, pid)
                t0 = time.monotonic()
                try:
                    record, header = run_point(plan.build, spec, pid, out, stop)
                except RefRunError as e:
                    measured.failures[label] = str(e)
                    progress.note(f"{label}: {e}")
                    progress.finished(step_label, "FAILED: the build cannot run the spec", est,
                                      time.monotonic() - t0)
                    continue
                raw.setdefault((label, pid), []).append((record, info))
                if header:
                    measured.headers[label].append(header)
                progress.finished(f"{step_label} {pid}", record_summary(record), est,
                                  time.monotonic() - t0)
    for (label, pid), runs in raw.items():
        measured.records[label][pid] = pool_rounds([x[0] for x in runs], [x[1] for x in runs])
    return measured


def write_ref_results(path: str, ref_header: dict, build: Build, headers: list[dict],
                      records: list[dict], rounds: int, out_dir: str,
                      experiment_name: str = "") -> None:
    """DIR/<label>.json: a results document (docs/results-schema.md) of the pooled records.
    Without a header (every run of this ref died before writing one) the document has only the
    experiment's name (`experiment_name`, from another ref's runs) and its failed records."""
    if headers:
        doc = json.loads(json.dumps(headers[0]))
        ends = [((h.get("environment") or {}).get("clocks") or {}).get("end") for h in headers]
        clocks = (doc.get("environment") or {}).get("clocks")
        if isinstance(clocks, dict) and ends and ends[-1] is not None:
            clocks["end"] = ends[-1]
        doc.get("environment", {}).pop("resumed", None)
    else:
        doc = {"schema": "raylab-results", "schema_version": 1,
               "experiment": {"name": experiment_name or "unknown"}, "environment": {}}
    out_records = []
    for r in records:
        r = json.loads(json.dumps(r))
        image = r.get("image")
        if isinstance(image, str) and not os.path.isabs(image):
            # Relative to the run's file in runs/<label>/; the pooled file sits in DIR.
            r["image"] = os.path.relpath(os.path.join(out_dir, "runs", ref_header["label"], image),
                                         out_dir)
        out_records.append(r)
    doc["bench"] = {**{k: v for k, v in ref_header.items() if k != "label"},
                    "label": ref_header["label"], "build": build.summary(), "rounds": rounds,
                    "runs": len(headers)}
    doc["complete"] = all(r.get("status") in ("ok", "failed") for r in out_records)
    doc["records"] = out_records
    write_json(path, doc)
