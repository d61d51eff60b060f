"""raylab bench: one bench's steps, shared by a bench of refs and each step of a bisect.

The refs' builds (builds.py) with their progress lines, each ref's plan of the spec, the
interleaved runs (runs.py), and DIR/<ref>.json for every ref that ran. What a bench makes of
them (compare.md, its exit status) is compare_refs.py's; what a bisect makes of them,
bisection.py's.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import signal
import subprocess
import time

from . import runs
from .builds import BenchError, Build, BuildCache, Ref
from .runs import Progress, RefPlan, RefRunError

DEFAULT_BUILD_S = 300.0  # the ETA of a cold build before this cache has timed one


class Stop:
    """SIGINT/SIGTERM: the run in flight stops after its render; nothing more starts."""

    def __init__(self):
        self.requested = False

    def install(self) -> None:
        def handler(signum, frame):
            self.requested = True
            raise KeyboardInterrupt()
        signal.signal(signal.SIGTERM, handler)

    def __call__(self) -> bool:
        return self.requested


def spec_sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def caller_binary(explicit: str | None) -> str | None:
    for candidate in (explicit, os.environ.get("RAYLAB_BIN"), shutil.which("raylab")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


def caller_plan(binary: str | None, spec: str, only: list[str]) -> list[runs.PlannedPoint]:
    """The points as the calling raylab plans them: bad specs fail here, before any build,
    and their estimates give the first ETA. Without a binary: empty (the refs' plans decide)."""
    if not binary:
        return []
    cmd = [binary, "run", spec, "--dry-run"] + [a for p in only for a in ("--only", p)]
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise BenchError((p.stderr.strip() or p.stdout.strip()).replace("raylab: error: ", ""))
    return [runs.PlannedPoint(m.group(3), runs.parse_duration(m.group(2)))
            for m in map(runs.DRY_RUN_LINE.match, p.stdout.splitlines()) if m]


# ---------------------------------------------------------------------------------------------
# Builds with progress

def build_refs(cache: BuildCache, refs: list[Ref], progress: Progress,
               build_estimate: float) -> dict[str, Build]:
    """Builds each distinct key once; returns label -> Build."""
    by_key: dict[str, Build] = {}
    out: dict[str, Build] = {}
    for ref in refs:
        key = ref.key(cache.preset)
        if key not in by_key:
            label = f"build {ref.label} = {ref.short}"
            cached = cache.cached(ref)
            est = 0.0 if cached else build_estimate
            progress.started(label, ref.subject)
            t0 = time.monotonic()

            def on_line(line: str, label=label) -> None:
                m = NINJA_STEP.match(line)
                if m:
                    progress.started(label, f"[{m.group(1)}/{m.group(2)}]")

            build = cached or cache.build(ref, on_line)
            if build.ok:
                summary = ("cached" if build.cached else
                           f"built in {runs.format_duration(build.duration_s)}" +
                           (" (ccache)" if build.ccache else ""))
            else:
                summary = f"FAILED at {build.stage}: {build.reason} (log: {build.log})"
            progress.finished(label, summary, est, time.monotonic() - t0)
            if not build.ok and build.log_tail:
                progress.note("last lines of the build log:\n" + indent(build.log_tail, 4))
            by_key[key] = build
        out[ref.label] = by_key[key]
    return out


NINJA_STEP = re.compile(r"^\[(\d+)/(\d+)\]")  # ninja's [step/total]


def indent(text: str, n: int) -> str:
    return "\n".join(" " * n + line for line in text.splitlines())


# ---------------------------------------------------------------------------------------------
# One bench: builds, plans, interleaved runs, pooled results (also a bisect's step)

class BenchRun:
    def __init__(self, refs: list[Ref], builds: dict[str, Build],
                 plans: dict[str, RefPlan], failures: dict[str, str],
                 measured: runs.Measured | None, point_ids: list[str]):
        self.refs, self.builds, self.plans = refs, builds, plans
        self.failures = failures        # label -> why it was not measured
        self.measured = measured
        self.point_ids = point_ids


def plan_refs(refs: list[Ref], builds: dict[str, Build], spec: str, only: list[str],
              caller_points: list[runs.PlannedPoint],
              failures: dict[str, str]) -> tuple[dict[str, RefPlan], list[str], dict]:
    plans: dict[str, RefPlan] = {}
    for ref in refs:
        build = builds[ref.label]
        if not build.ok:
            failures[ref.label] = f"could not be built ({build.stage}): {build.reason}"
            continue
        try:
            plans[ref.label] = RefPlan(build, runs.dry_run(build, spec, only), ref.label)
        except RefRunError as e:
            failures[ref.label] = f"cannot run the spec: {e}"
    ids: list[str] = [p.id for p in caller_points]
    estimates = {p.id: (p.estimate_s or 1.0) for p in caller_points}
    in_some_plan = {i for plan in plans.values() for i in plan.ids}
    ids = [i for i in ids if i in in_some_plan] if plans else ids
    for plan in plans.values():
        for p in plan.points:
            if p.id not in estimates:
                ids.append(p.id)
            estimates.setdefault(p.id, p.estimate_s or 1.0)
    return plans, ids, estimates


def run_bench_steps(cache: BuildCache, refs: list[Ref], spec: str, only: list[str],
                    rounds: int, out_dir: str, caller_points: list[runs.PlannedPoint],
                    stop: Stop, progress: Progress | None = None) -> BenchRun:
    """Builds, plans and measures; `progress` (a bisect's, spanning its steps) has counted
    this bench's builds and runs as the caller's plan predicts, and is corrected here once the
    refs' own plans are known."""
    keys = {r.key(cache.preset) for r in refs}
    cold = [k for k in keys if not any(cache.cached(r) for r in refs if r.key(cache.preset) == k)]
    build_estimate = cache.typical_build_s() or DEFAULT_BUILD_S
    predicted_runs = len(caller_points) * len(refs) * rounds
    predicted_s = sum((p.estimate_s or 1.0) for p in caller_points) * len(refs) * rounds
    if progress is None:
        progress = Progress(len(keys) + predicted_runs, len(cold) * build_estimate + predicted_s)
    builds = build_refs(cache, refs, progress, build_estimate)
    failures: dict[str, str] = {}
    plans, ids, estimates = plan_refs(refs, builds, spec, only, caller_points, failures)
    # The refs' own plans: the exact count of runs and their estimate.
    run_count = sum(1 for plan in plans.values() for i in plan.ids if i in ids) * rounds
    run_s = sum(estimates.get(i, 1.0) for plan in plans.values()
                for i in plan.ids if i in ids) * rounds
    progress.total += run_count - predicted_runs
    progress.remaining_estimate = max(0.0, progress.remaining_estimate + run_s - predicted_s)
    measured = runs.measure(plans, ids, estimates, spec, rounds, out_dir, progress, stop) \
        if plans else None
    if measured:
        failures.update({k: f"cannot run the spec: {v}" for k, v in measured.failures.items()})
    return BenchRun(refs, builds, plans, failures, measured, ids)


def write_results(run: BenchRun, out_dir: str, rounds: int) -> dict[str, str]:
    """DIR/<label>.json for every ref that ran; returns label -> path."""
    paths = {}
    if not run.measured:
        return paths
    names = [(h.get("experiment") or {}).get("name") for hs in run.measured.headers.values()
             for h in hs]
    name = next((n for n in names if isinstance(n, str) and n), "")
    for ref in run.refs:
        if ref.label in run.failures or ref.label not in run.plans:
            continue
        recs = [run.measured.records[ref.label][i] for i in run.point_ids
                if i in run.measured.records[ref.label]]
        path = os.path.join(out_dir, ref.label + ".json")
        runs.write_ref_results(path, {**ref.header(), "label": ref.label},
                               run.builds[ref.label], run.measured.headers[ref.label],
                               recs, rounds, out_dir, name)
        paths[ref.label] = path
    return paths
