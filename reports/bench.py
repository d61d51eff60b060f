#!/usr/bin/env -S /usr/bin/python3
"""raylab bench: one experiment on several commits, compared; and a bisect for regressions.

  bench.py SPEC --ref A --ref B [--ref C ...] -o DIR [--only PATTERN]... [--rounds 2]
           [--preset default] [--target raylab] [--cache-dir DIR] [--repo DIR] [--jobs N]
           [--budget FILE] [--alpha 0.05] [--time wall|kernel] [--resume | --force]
  bench.py --bisect GOOD BAD SPEC --only POINT [--threshold 5] [--metric NAME
           [--higher-is-better | --lower-is-better]] [-o DIR] [same options]

Each ref is a commit-ish of the repository (`--repo`, default: the one holding the current
folder), or WORKTREE for its working tree with uncommitted changes. Each is built once in the
build cache (bench_builds.py), the spec's points run on every build interleaved
(bench_runs.py), each ref's pooled results go to DIR/<ref>.json and the comparison of every ref
against the first to DIR/compare.md, with `raylab compare`'s noise test and budget.

Exit status of a bench: 0 every ref within budget of the first, 1 a regression, 2 bad input
(bad spec or ref, DIR in use) or a ref that could not be built or run (the others still run),
130 interrupted (`--resume` goes on). The bisect's: bench_bisect.py.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_builds  # noqa: E402
import bench_runs  # noqa: E402
import compare  # noqa: E402
import raylab_results  # noqa: E402
import tables  # noqa: E402
import units  # noqa: E402
from bench_builds import BenchError, Build, BuildCache, Ref  # noqa: E402
from bench_runs import Interrupted, Progress, RefPlan, RefRunError  # noqa: E402

STATE_SCHEMA = "raylab-bench"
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


def caller_plan(binary: str | None, spec: str, only: list[str]) -> list[bench_runs.PlannedPoint]:
    """The points as the calling raylab plans them: bad specs fail here, before any build,
    and their estimates give the first ETA. Without a binary: empty (the refs' plans decide)."""
    if not binary:
        return []
    cmd = [binary, "run", spec, "--dry-run"] + [a for p in only for a in ("--only", p)]
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise BenchError((p.stderr.strip() or p.stdout.strip()).replace("raylab: error: ", ""))
    return [bench_runs.PlannedPoint(m.group(3), bench_runs.parse_duration(m.group(2)))
            for m in map(bench_runs.DRY_RUN_LINE.match, p.stdout.splitlines()) if m]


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
                           f"built in {bench_runs.format_duration(build.duration_s)}" +
                           (" (ccache)" if build.ccache else ""))
            else:
                summary = f"FAILED at {build.stage}: {build.reason} (log: {build.log})"
            progress.finished(label, summary, est, time.monotonic() - t0)
            if not build.ok and build.log_tail:
                progress.note("last lines of the build log:\n" + _indent(build.log_tail, 4))
            by_key[key] = build
        out[ref.label] = by_key[key]
    return out


NINJA_STEP = re.compile(r"^\[(\d+)/(\d+)\]")  # ninja's [step/total]


def _indent(text: str, n: int) -> str:
    return "\n".join(" " * n + line for line in text.splitlines())


# ---------------------------------------------------------------------------------------------
# One bench: builds, plans, interleaved runs, pooled results (also a bisect's step)

class BenchRun:
    def __init__(self, refs: list[Ref], builds: dict[str, Build],
                 plans: dict[str, RefPlan], failures: dict[str, str],
                 measured: bench_runs.Measured | None, point_ids: list[str]):
        self.refs, self.builds, self.plans = refs, builds, plans
        self.failures = failures        # label -> why it was not measured
        self.measured = measured
        self.point_ids = point_ids


def plan_refs(refs: list[Ref], builds: dict[str, Build], spec: str, only: list[str],
              caller_points: list[bench_runs.PlannedPoint],
              failures: dict[str, str]) -> tuple[dict[str, RefPlan], list[str], dict]:
    plans: dict[str, RefPlan] = {}
    for ref in refs:
        build = builds[ref.label]
        if not build.ok:
            failures[ref.label] = f"could not be built ({build.stage}): {build.reason}"
            continue
        try:
            plans[ref.label] = RefPlan(build, bench_runs.dry_run(build, spec, only), ref.label)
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
                    rounds: int, out_dir: str, caller_points: list[bench_runs.PlannedPoint],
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
    runs = sum(1 for plan in plans.values() for i in plan.ids if i in ids) * rounds
    run_s = sum(estimates.get(i, 1.0) for plan in plans.values()
                for i in plan.ids if i in ids) * rounds
    progress.total += runs - predicted_runs
    progress.remaining_estimate = max(0.0, progress.remaining_estimate + run_s - predicted_s)
    measured = bench_runs.measure(plans, ids, estimates, spec, rounds, out_dir, progress, stop) \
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
        bench_runs.write_ref_results(path, {**ref.header(), "label": ref.label},
                                     run.builds[ref.label], run.measured.headers[ref.label],
                                     recs, rounds, out_dir, name)
        paths[ref.label] = path
    return paths


# ---------------------------------------------------------------------------------------------
# Comparison and the Markdown page

def compare_all(paths: dict[str, str], refs: list[Ref], budget: dict, alpha: float,
                which: str) -> tuple[str | None, dict]:
    """Every ref against the first that ran: label -> (Results, Comparison, {id: TimeResult})."""
    labels = [r.label for r in refs if r.label in paths]
    if not labels:
        return None, {}
    base_label = labels[0]
    base = raylab_results.load(paths[base_label])
    out = {}
    for label in labels[1:]:
        cur = raylab_results.load(paths[label])
        comp = compare.compare(base, cur, budget, alpha, which)
        cur_ids = {r.id for r in cur.records}
        matched = [b.id for b in base.records if b.id in cur_ids]
        out[label] = (cur, comp, dict(zip(matched, comp.times)))
    return base_label, {"base": base, "pairs": out}


def markdown_page(spec: str, refs: list[Ref], run: BenchRun, paths: dict[str, str],
                  base_label: str | None, comps: dict, budget: dict, alpha: float, which: str,
                  rounds: int, preset: str) -> str:
    name = os.path.basename(spec)
    out = [f"# raylab bench: {name}", ""]
    out.append(f"Spec `{spec}` (sha256 {spec_sha256(spec)[:16]}), preset `{preset}`, {rounds} "
               f"round{'s' * (rounds != 1)} per point and ref, interleaved (the order flips "
               f"every round); {which} time, noise test at alpha = {alpha:g}; budget: " +
               ", ".join(f"{k} {units.sig(v)}" for k, v in budget.items()) + ".")
    out += ["", "| ref | commit | subject | build | results |", "|:---|:---|:---|:---|:---|"]
    for ref in refs:
        b = run.builds.get(ref.label)
        if b is None:
            state = "-"
        elif not b.ok:
            state = f"FAILED ({b.stage})"
        else:
            state = "cached" if b.cached else f"built in {bench_runs.format_duration(b.duration_s)}"
        results = f"`{ref.label}.json`" if ref.label in paths else run.failures.get(ref.label, "-")
        commit = ref.short + (" (working tree)" if ref.name == bench_builds.WORKTREE else "")
        out.append(f"| {ref.name} | `{commit}` | {ref.subject.replace('|', '/')} | {state} | "
                   f"{results.replace('|', '/')} |")
    out.append("")
    failed = [r for r in refs if r.label in run.failures]
    if failed:
        out += ["## Refs not measured", ""]
        for ref in failed:
            out.append(f"- **{ref.name}** (`{ref.short}`): {run.failures[ref.label]}")
            b = run.builds.get(ref.label)
            if b is not None and not b.ok:
                out += ["", f"  Build log `{b.log}`, last lines:", "", "  ```"]
                out += ["  " + line for line in (b.log_tail or "(empty)").splitlines()]
                out += ["  ```"]
        out.append("")
    if base_label and comps.get("pairs"):
        base = comps["base"]
        others = [r for r in refs if r.label in comps["pairs"]]
        n = sum(c[1].regressions for c in comps["pairs"].values())
        out.append(f"**Result: {'FAIL' if n else 'PASS'}**: {n} regression{'s' * (n != 1)} "
                   f"against {base_label}.")
        out += ["", f"## Time per point ({which}, median of the pooled runs)", ""]
        head = f"| Point | Variant | {base_label} |" + "".join(f" {r.label} |" for r in others)
        out += [head, "|:---|:---|---:|" + "---:|" * len(others)]
        keys = tables.varying_keys(base.records)
        for rec in base.records:
            point = tables.describe_point({k: rec.params[k] for k in keys if k in rec.params}) \
                or "(the one point)"
            t = rec.time(which) if rec.ok else None
            row = f"| {point} | {rec.variant} | {units.time(t.median) if t else 'failed'} |"
            for r in others:
                tr = comps["pairs"][r.label][2].get(rec.id)
                if tr is None:
                    row += " - |"
                    continue
                change = "" if tr.change_pct is None else \
                    f" ({units.relative(tr.change_pct / 100)})"
                value = units.time(tr.cur) if tr.cur is not None else "failed"
                row += f" {value}{change}, {tr.verdict} |"
            out.append(row)
        out.append("")
        for r in others:
            cur, comp, _ = comps["pairs"][r.label]
            text = compare.markdown(base, cur, comp, budget, alpha)
            body = (text.split("\n", 1)[1] if "\n" in text else "").lstrip("\n")
            out += [f"## {base_label} \u2192 {r.label}", ""]
            out += [("#" + line) if line.startswith("## ") else line
                    for line in body.splitlines()]
            out.append("")
    return "\n".join(out).rstrip("\n") + "\n"


# ---------------------------------------------------------------------------------------------
# The command

def load_state(out_dir: str) -> dict | None:
    try:
        with open(os.path.join(out_dir, "bench.json"), encoding="utf-8") as f:
            doc = json.load(f)
        return doc if isinstance(doc, dict) and doc.get("schema") == STATE_SCHEMA else None
    except (OSError, ValueError):
        return None


def bench_command(args) -> int:
    stop = Stop()
    stop.install()
    repo = bench_builds.find_repo(args.repo or os.getcwd())
    spec = os.path.abspath(args.spec)
    if not os.path.isfile(spec):
        raise BenchError(f"{args.spec}: no such spec file")
    if len(args.ref) < 2:
        raise BenchError("give at least two refs to compare (--ref A --ref B); a commit "
                         "against itself is --ref A --ref A")
    if args.rounds < 1:
        raise BenchError("--rounds must be at least 1")
    budget = compare.load_budget(args.budget)
    refs = bench_builds.resolve_refs(repo, args.ref)
    out_dir = os.path.abspath(args.output)
    state = {"schema": STATE_SCHEMA, "spec": spec, "spec_sha256": spec_sha256(spec),
             "refs": [{**r.header(), "label": r.label} for r in refs], "only": args.only,
             "rounds": args.rounds, "preset": args.preset, "target": args.target}
    old = load_state(out_dir)
    if old is not None or (os.path.isdir(out_dir) and os.listdir(out_dir)):
        if args.force:
            for name in ("runs", "bench.json", "compare.md"):
                p = os.path.join(out_dir, name)
                shutil.rmtree(p) if os.path.isdir(p) else (os.path.exists(p) and os.remove(p))
            for ref in old["refs"] if old else []:
                p = os.path.join(out_dir, ref.get("label", "") + ".json")
                if ref.get("label") and os.path.exists(p):
                    os.remove(p)
        elif not args.resume:
            raise BenchError(f"{args.output} is not empty: pass --resume to continue that bench "
                             "or --force to start over")
        elif old is not None:
            same = {k: old.get(k) for k in ("spec_sha256", "refs", "only", "rounds", "preset")}
            if same != {k: state[k] for k in same}:
                raise BenchError(f"{args.output} holds a bench of other refs, spec or options "
                                 "(--force to start over)")
    os.makedirs(out_dir, exist_ok=True)
    bench_runs._write_json(os.path.join(out_dir, "bench.json"), {**state, "status": "running"})

    binary = caller_binary(args.raylab)
    caller_points = caller_plan(binary, spec, args.only)
    if binary and not caller_points:
        raise BenchError(f"{args.spec}: no points (filters and --only left none)")
    cache = BuildCache(args.cache_dir or bench_builds.default_cache_dir(), repo, args.preset,
                       args.target, args.jobs)
    print(f"raylab bench: {os.path.basename(spec)}, {len(refs)} refs "
          f"({', '.join(f'{r.name} = {r.short}' for r in refs)}), "
          f"{len(caller_points) or '?'} points x {args.rounds} rounds; builds in {cache.root}"
          + (" with ccache" if cache.ccache else ""), file=sys.stderr)
    try:
        run = run_bench_steps(cache, refs, spec, args.only, args.rounds, out_dir, caller_points,
                              stop)
    except (KeyboardInterrupt, Interrupted):
        bench_runs._write_json(os.path.join(out_dir, "bench.json"),
                               {**state, "status": "interrupted"})
        print("interrupted; continue with the same command and --resume", file=sys.stderr)
        return 130
    paths = write_results(run, out_dir, args.rounds)
    try:
        base_label, comps = compare_all(paths, refs, budget, args.alpha, args.time)
        compare_error = ""
    except (raylab_results.ResultsError, compare.InputError) as e:
        base_label, comps, compare_error = None, {}, f"the comparison failed: {e}"
    text = markdown_page(spec, refs, run, paths, base_label, comps, budget, args.alpha,
                         args.time, args.rounds, args.preset)
    if compare_error:
        text += f"\n**{compare_error}**\n"
    with open(os.path.join(out_dir, "compare.md"), "w", encoding="utf-8") as f:
        f.write(text)
    regressions = []
    for label, (cur, comp, by_id) in comps.get("pairs", {}).items():
        for pid, tr in by_id.items():
            if tr.regression:
                regressions.append(f"{label}: {pid}: {tr.verdict}" + (
                    f", {units.relative(tr.change_pct / 100)} ({tr.detail})"
                    if tr.change_pct is not None else f" ({tr.detail})"))
        for m in comp.metrics:
            if m.regression:
                regressions.append(f"{label}: {m.variant} at {m.point}: {m.metric} "
                                   f"{m.base} -> {m.cur} ({m.change}, budget {m.budget})")
    code = 2 if run.failures or compare_error or len(paths) < 2 else (1 if regressions else 0)
    bench_runs._write_json(os.path.join(out_dir, "bench.json"),
                           {**state, "status": "done", "exit": code,
                            "builds": {k: b.summary() for k, b in run.builds.items()},
                            "failures": run.failures, "compare_error": compare_error,
                            "results": paths,
                            "regressions": regressions})
    print(text)
    for line in regressions:
        print(f"REGRESSION {line}")
    for label, why in run.failures.items():
        print(f"NOT MEASURED {label}: {why}")
    if compare_error:
        print(f"raylab bench: error: {compare_error}", file=sys.stderr)
    outcome = {0: "within budget", 1: "regression"}.get(code, "incomplete")
    print(f"raylab bench: {outcome}; {os.path.join(args.output, 'compare.md')}", file=sys.stderr)
    return code


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="raylab bench", description=__doc__.split("\n\n")[0])
    p.add_argument("spec")
    p.add_argument("--ref", action="append", default=[],
                   help="a commit-ish, or WORKTREE (repeatable; the first is the baseline)")
    p.add_argument("--bisect", nargs=2, metavar=("GOOD", "BAD"))
    p.add_argument("-o", "--output")
    p.add_argument("--only", action="append", default=[])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--threshold", type=float, default=5.0)
    p.add_argument("--metric")
    direction = p.add_mutually_exclusive_group()
    direction.add_argument("--higher-is-better", dest="direction", action="store_const",
                           const="higher")
    direction.add_argument("--lower-is-better", dest="direction", action="store_const",
                           const="lower")
    p.add_argument("--preset", default="default")
    p.add_argument("--target", default="raylab")
    p.add_argument("--cache-dir")
    p.add_argument("--repo")
    p.add_argument("--jobs", type=int)
    p.add_argument("--budget")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--time", choices=("wall", "kernel"), default="wall")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--force", action="store_true")
    p.add_argument("--raylab", help="the calling raylab binary (plans the spec up front)")
    return p


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    try:
        if not 0 < args.alpha < 1:
            raise BenchError("--alpha must be between 0 and 1")
        if args.resume and args.force:
            raise BenchError("--resume and --force exclude each other")
        if args.bisect:
            import bench_bisect
            return bench_bisect.bisect_command(args)
        if args.metric or args.direction:
            raise BenchError("--metric and its direction are for --bisect (a bench compares "
                             "every metric against the budget)")
        if not args.output:
            raise BenchError("give the output folder with -o DIR")
        return bench_command(args)
    except (BenchError, compare.InputError, raylab_results.ResultsError) as e:
        print(f"raylab bench: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
