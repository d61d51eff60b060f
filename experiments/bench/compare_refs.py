"""raylab bench SPEC --ref A --ref B ...: every ref against the first, as raylab compare compares.

Each ref is built once in the build cache (builds.py), the spec's points run on every build
interleaved (runs.py, through steps.py), each ref's pooled results go to DIR/<ref>.json and the
comparison of every ref against the first to DIR/compare.md, with `raylab compare`'s noise test
and budget (reports/compare.py). DIR/bench.json holds the bench's state, so that `--resume`
goes on where an interrupted bench stopped.

Exit status: 0 every ref within budget of the first, 1 a regression, 2 bad input (bad spec or
ref, DIR in use) or a ref that could not be built or run (the others still run), 130
interrupted (`--resume` goes on).
"""

from __future__ import annotations

import json
import os
import shutil
import sys

import compare
import raylab_results
import tables
import units

from . import builds, runs, steps
from .builds import BenchError, BuildCache, Ref
from .runs import Interrupted
from .steps import BenchRun, spec_sha256

STATE_SCHEMA = "raylab-bench"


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
            state = "cached" if b.cached else f"built in {runs.format_duration(b.duration_s)}"
        results = f"`{ref.label}.json`" if ref.label in paths else run.failures.get(ref.label, "-")
        commit = ref.short + (" (working tree)" if ref.name == builds.WORKTREE else "")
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
    stop = steps.Stop()
    stop.install()
    repo = builds.find_repo(args.repo or os.getcwd())
    spec = os.path.abspath(args.spec)
    if not os.path.isfile(spec):
        raise BenchError(f"{args.spec}: no such spec file")
    if len(args.ref) < 2:
        raise BenchError("give at least two refs to compare (--ref A --ref B); a commit "
                         "against itself is --ref A --ref A")
    if args.rounds < 1:
        raise BenchError("--rounds must be at least 1")
    budget = compare.load_budget(args.budget)
    refs = builds.resolve_refs(repo, args.ref)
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
    builds.write_json(os.path.join(out_dir, "bench.json"), {**state, "status": "running"})

    binary = steps.caller_binary(args.raylab)
    caller_points = steps.caller_plan(binary, spec, args.only)
    if binary and not caller_points:
        raise BenchError(f"{args.spec}: no points (filters and --only left none)")
    cache = BuildCache(args.cache_dir or builds.default_cache_dir(), repo, args.preset,
                       args.target, args.jobs)
    print(f"raylab bench: {os.path.basename(spec)}, {len(refs)} refs "
          f"({', '.join(f'{r.name} = {r.short}' for r in refs)}), "
          f"{len(caller_points) or '?'} points x {args.rounds} rounds; builds in {cache.root}"
          + (" with ccache" if cache.ccache else ""), file=sys.stderr)
    try:
        run = steps.run_bench_steps(cache, refs, spec, args.only, args.rounds, out_dir,
                                    caller_points, stop)
    except (KeyboardInterrupt, Interrupted):
        builds.write_json(os.path.join(out_dir, "bench.json"),
                          {**state, "status": "interrupted"})
        print("interrupted; continue with the same command and --resume", file=sys.stderr)
        return 130
    paths = steps.write_results(run, out_dir, args.rounds)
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
    builds.write_json(os.path.join(out_dir, "bench.json"),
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
