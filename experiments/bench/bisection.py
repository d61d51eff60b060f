"""raylab bench --bisect GOOD BAD SPEC --only POINT: the first commit whose point regressed.

The search runs over `git rev-list --first-parent GOOD..BAD` (the commits after GOOD up to BAD,
along BAD's first parents), the binary search `git bisect` does, without git's bisect state:
nothing in the repository changes, a merge commit is judged as one step (the change it brought
in), and the state lives in DIR/bisect.json, so running the same command again after an
interruption goes on from the last finished step.

Each step is a bench of GOOD against the commit (steps.py, runs.py: same builds, same
interleaving), so every commit is judged against a GOOD measured beside it, not against a
number from an hour before. A commit is *bad* when its point is

- slower than GOOD's by more than `--threshold` percent (default 5) and the noise test
  (`raylab compare`'s: Mann-Whitney U, or disjoint noise intervals with few runs) says the
  change is real; or, with `--metric NAME`,
- less efficient by more than the threshold: for a metric in percent (efficiencies,
  occupancy, hit rates: higher is better) a drop of more than `--threshold` points; for any
  other (counts, bytes: lower is better) a rise of more than `--threshold` percent;
  `--higher-is-better` / `--lower-is-better` overrides the direction. Metrics are counters,
  not noisy samples: no noise test, as in `raylab compare`.

With `--speedup` the search is for the first commit that made the point *faster* (or, with
`--metric`, more efficient) than GOOD by more than the threshold, beyond the noise: the commit
that ended a slowdown or brought a gain nobody can name (git bisect's `old`/`new` terms). GOOD
is then the commit before the change and BAD one after it; "bad" in the state and the table
means "has the change".

A commit that cannot be built, or whose point fails or is missing, is skipped (git bisect's
`skip`): the search tries the nearest other commit. BAD itself is measured first; if it is not
bad there is nothing to find.

Exit status: 0 the first bad commit was found (or, with skipped commits in the way, the few it
is among: all are printed), 1 BAD is not slower (--speedup: faster) than GOOD by more than the
threshold, 2 bad
input (a dirty working tree, unknown refs, GOOD not an ancestor of BAD, POINT matching other
than one point, GOOD or BAD not buildable, DIR holding another bisect), 130 interrupted.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import compare
import raylab_results
import tables
import units

from . import builds, steps
from .builds import BenchError, BuildCache, Ref
from .runs import Interrupted, Progress

STATE_SCHEMA = "raylab-bisect"


def judge(args, good_rec: raylab_results.Record, rec: raylab_results.Record) -> dict:
    """The verdict on one commit's record against GOOD's: bad, good or skip, and why."""
    point = tables.describe_point(rec.params) or rec.id
    speedup = args.speedup
    if not rec.ok:
        return {"verdict": "skip", "why": f"the point failed: {rec.error}"}
    if args.metric:
        mg, mc = good_rec.metrics(), rec.metrics()
        if args.metric not in mg:
            raise BenchError(f"GOOD's record has no {args.metric}: the spec must collect it "
                             f"(\"metrics\"; GOOD has {', '.join(sorted(mg)) or 'none'})")
        if args.metric not in mc:
            return {"verdict": "skip", "why": f"no {args.metric} recorded"}
        vg, vc = mg[args.metric]["value"], mc[args.metric]["value"]
        unit = mg[args.metric]["unit"]
        higher_better = (args.direction or ("higher" if unit == "%" else "lower")) == "higher"
        if unit == "%":
            delta = vc - vg
            worse = -delta if higher_better else delta
            change = f"{delta:+.2f} points"
        else:
            delta = (vc / vg - 1) * 100 if vg else (math.inf if vc > 0 else 0.0)
            worse = -delta if higher_better else delta
            change = units.relative(delta / 100) if math.isfinite(delta) else "new"
        bad = (-worse if speedup else worse) > args.threshold
        return {"verdict": "bad" if bad else "good",
                "why": f"{args.metric} {units.metric(vg, unit)} -> {units.metric(vc, unit)} "
                       f"({change}; {'higher' if higher_better else 'lower'} is better, "
                       f"threshold {units.sig(args.threshold)}"
                       f"{' points' if unit == '%' else '%'})",
                "good_value": vg, "value": vc, "change": delta}
    tr = compare.compare_time(point, good_rec, rec, {**compare.DEFAULT_BUDGET,
                                                     "time_pct": args.threshold},
                              args.alpha, args.time)
    if speedup:
        bad = tr.significant and tr.change_pct is not None and tr.change_pct < -args.threshold
    else:
        bad = tr.regression
    if bad:
        why = (f"{'faster' if speedup else 'slower'} by more than "
               f"{units.sig(args.threshold)}%, beyond the noise")
    elif tr.significant and tr.change_pct is not None and (tr.change_pct < 0) == speedup:
        why = (f"{'faster' if speedup else 'slower'}, but by less than "
               f"{units.sig(args.threshold)}%")
    elif tr.significant:
        why = "slower" if speedup else "faster"
    else:
        why = "same within the noise"
    return {"verdict": "bad" if bad else "good",
            "why": f"{units.time(tr.base)} -> {units.time(tr.cur)} "
                   f"({units.relative(tr.change_pct / 100)}), {tr.test} {tr.detail}: {why}",
                   "good_ms": tr.base, "ms": tr.cur, "change_pct": tr.change_pct}


def midpoint(lo: int, hi: int) -> int:
    """The search's next pick between a good index lo (-1: GOOD) and a bad one hi, when no
    commit between them is skipped."""
    return (lo + hi) // 2


def first_picks(n: int, levels: int) -> list[int]:
    """The candidate indices the search can measure in its first `levels` steps after BAD, for
    every outcome of each and no commit skipped (2^levels - 1 at most): what --build-only builds
    ahead of a bisect."""
    picks: list[int] = []
    frontier = [(-1, n - 1)]
    for _ in range(levels):
        nxt = []
        for lo, hi in frontier:
            if hi - lo > 1:
                mid = midpoint(lo, hi)
                picks.append(mid)
                nxt += [(mid, hi), (lo, mid)]   # mid good, mid bad
        frontier = nxt
    return picks


def commit_ref(repo: str, commit: str) -> Ref:
    """A candidate commit as a bench ref: what each step builds and --build-only builds ahead
    (the same cache key)."""
    return Ref(commit[:12], commit[:12], commit, builds.subject_of(repo, commit))


def load_state(path: str) -> dict | None:
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        return doc if isinstance(doc, dict) and doc.get("schema") == STATE_SCHEMA else None
    except (OSError, ValueError):
        return None


class Bisect:
    def __init__(self, args, repo: str, spec: str, out_dir: str, good: Ref, bad: Ref,
                 candidates: list[str], cache: BuildCache, caller_points, stop):
        self.args, self.repo, self.spec, self.out_dir = args, repo, spec, out_dir
        self.good, self.bad = good, bad
        self.candidates = candidates            # oldest first; BAD last
        self.cache = cache
        self.caller_points = caller_points
        self.stop = stop
        self.state_path = os.path.join(out_dir, "bisect.json")
        self.state = {"schema": STATE_SCHEMA, "good": good.commit, "bad": bad.commit,
                      "spec": spec, "spec_sha256": steps.spec_sha256(spec),
                      "only": args.only, "threshold": args.threshold, "metric": args.metric,
                      "direction": args.direction, "time": args.time, "alpha": args.alpha,
                      "rounds": args.rounds, "preset": args.preset, "candidates": candidates,
                      "speedup": bool(args.speedup), "steps": []}

    # State -------------------------------------------------------------------------------

    KEYS = ("good", "bad", "spec_sha256", "only", "threshold", "metric", "direction", "time",
            "alpha", "rounds", "preset", "candidates", "speedup")

    def restore(self) -> None:
        old = load_state(self.state_path)
        if old is None:
            if os.path.isdir(self.out_dir) and os.listdir(self.out_dir) and not self.args.force:
                raise BenchError(f"{self.out_dir} is not empty and holds no bisect "
                                 "(--force to use it anyway)")
            return
        def recorded(k):  # a state written before --speedup existed searched for slowdowns
            return old.get(k, False) if k == "speedup" else old.get(k)
        if any(recorded(k) != self.state[k] for k in self.KEYS):
            if not self.args.force:
                differ = [k for k in self.KEYS if recorded(k) != self.state[k]]
                raise BenchError(f"{self.out_dir} holds another bisect ({', '.join(differ)} "
                                 "differ): --force to start over, or another -o")
            return
        self.state["steps"] = old.get("steps") or []
        if self.state["steps"]:
            print(f"raylab bench --bisect: resuming, {len(self.state['steps'])} steps already "
                  f"measured in {self.state_path}", file=sys.stderr)

    def save(self, **extra) -> None:
        os.makedirs(self.out_dir, exist_ok=True)
        builds.write_json(self.state_path, {**self.state, **extra})

    def verdicts(self) -> dict[str, dict]:
        return {s["commit"]: s for s in self.state["steps"]}

    # One step ----------------------------------------------------------------------------

    def measure(self, commit: str, progress: Progress) -> dict:
        known = self.verdicts().get(commit)
        if known:
            return known
        index = self.candidates.index(commit)
        ref = commit_ref(self.repo, commit)
        good = Ref(self.good.name, "good", self.good.commit, self.good.subject)
        step_dir = os.path.join(self.out_dir, "steps", f"{commit[:12]}")
        os.makedirs(step_dir, exist_ok=True)
        t0 = time.monotonic()
        run = steps.run_bench_steps(self.cache, [good, ref], self.spec, self.args.only,
                                    self.args.rounds, step_dir, self.caller_points, self.stop,
                                    progress)
        paths = steps.write_results(run, step_dir, self.args.rounds)
        step = {"commit": commit, "index": index, "subject": ref.subject,
                "dir": os.path.relpath(step_dir, self.out_dir),
                "seconds": round(time.monotonic() - t0, 1)}
        if "good" in run.failures:
            raise BenchError(f"GOOD ({self.good.short}) {run.failures['good']}" +
                             self._log_tail(run, "good"))
        if ref.label in run.failures:
            if commit == self.bad.commit:
                raise BenchError(f"BAD ({self.bad.short}) {run.failures[ref.label]}" +
                                 self._log_tail(run, ref.label))
            step.update(verdict="skip", why=run.failures[ref.label])
        else:
            g = raylab_results.load(paths["good"])
            c = raylab_results.load(paths[ref.label])
            if len(g.records) != 1:
                raise BenchError(f"--only {' '.join(self.args.only)} must pick one point; "
                                 f"GOOD plans {len(g.records)}")
            match = [r for r in c.records if r.id == g.records[0].id]
            if not match:
                step.update(verdict="skip", why="the point is not in this commit's plan")
            else:
                if not g.records[0].ok:
                    raise BenchError(f"the point fails on GOOD: {g.records[0].error}")
                step.update(judge(self.args, g.records[0], match[0]))
                step["point"] = g.records[0].id
        self.state["steps"].append(step)
        self.save()
        progress.note(f"step {len(self.state['steps'])}: {commit[:12]} "
                      f"({step['subject'][:60]}): {step['verdict'].upper()}: {step['why']}")
        return step

    def _log_tail(self, run, label: str) -> str:
        b = run.builds.get(label)
        if b is not None and not b.ok and b.log_tail:
            return "\n" + steps.indent(b.log_tail, 4)
        return ""

    # The search --------------------------------------------------------------------------

    def run(self) -> int:
        n = len(self.candidates)
        steps_left = 1 + max(0, math.ceil(math.log2(n))) if n > 1 else 1
        steps_left = max(1, steps_left - len(self.state["steps"]))  # resumed: those are done
        per_step_runs = 2 * self.args.rounds * max(1, len(self.caller_points))
        point_s = sum((p.estimate_s or 1.0) for p in self.caller_points) or 1.0
        build_s = self.cache.typical_build_s() or steps.DEFAULT_BUILD_S
        progress = Progress(steps_left * (2 + per_step_runs),
                            steps_left * (build_s + 2 * self.args.rounds * point_s) + build_s)
        try:
            first = self.measure(self.bad.commit, progress)
            if first["verdict"] != "bad":
                self.save(status="done", result=f"BAD is not {self.what()}")
                self.print_steps()
                print(f"BAD ({self.bad.short}) is not {self.what()} than GOOD "
                      f"({self.good.short}): {first['why']}. Nothing to bisect.")
                return 1
            lo, hi = -1, n - 1    # candidates[lo] good (-1: GOOD), candidates[hi] bad
            while True:
                verdicts = self.verdicts()
                for i in range(lo + 1, hi):
                    v = verdicts.get(self.candidates[i], {}).get("verdict")
                    if v == "good":
                        lo = i
                    elif v == "bad":
                        hi = i
                        break
                open_ = [i for i in range(lo + 1, hi)
                         if verdicts.get(self.candidates[i], {}).get("verdict") != "skip"]
                if not open_:
                    break
                mid = midpoint(lo, hi)
                pick = min(open_, key=lambda i: (abs(i - mid), i))
                self.measure(self.candidates[pick], progress)
        except (KeyboardInterrupt, Interrupted):
            self.save(status="interrupted")
            print("interrupted; run the same command again to resume the bisect",
                  file=sys.stderr)
            return 130
        first_bad = self.candidates[hi]
        among = self.candidates[lo + 1: hi + 1]
        self.print_steps()
        subject = builds.subject_of(self.repo, first_bad)
        if len(among) == 1:
            print(f"first {self.what()} commit: {first_bad} {subject}")
            self.save(status="done", result=first_bad, first_bad=first_bad)
        else:
            print(f"first {self.what()} commit: one of {len(among)} (the ones before "
                  f"{first_bad[:12]} could not be judged):")
            for c in among:
                print(f"  {c} {builds.subject_of(self.repo, c)}")
            self.save(status="done", result=among, first_bad=among)
        return 0

    def what(self) -> str:
        speedup = self.args.speedup
        if self.args.metric:
            return f"{'more' if speedup else 'less'} efficient ({self.args.metric})"
        return "faster" if speedup else "slower"

    def print_steps(self) -> None:
        lines = [f"# raylab bench --bisect {self.good.short}..{self.bad.short}", "",
                 f"Point `{' '.join(self.args.only)}`, {self.args.time} time"
                 f"{', metric ' + self.args.metric if self.args.metric else ''}"
                 f"{', looking for a speed-up' if self.args.speedup else ''}"
                 f", threshold "
                 f"{units.sig(self.args.threshold)}, {self.args.rounds} rounds per step, "
                 f"{len(self.candidates)} commits after GOOD (first parents).", "",
                 "| step | commit | # | subject | verdict | measurement |",
                 "|---:|:---|---:|:---|:---|:---|"]
        for k, s in enumerate(self.state["steps"], 1):
            lines.append(f"| {k} | `{s['commit'][:12]}` | {s['index'] + 1} | "
                         f"{s['subject'][:70].replace('|', '/')} | {s['verdict']} | "
                         f"{s['why'].replace('|', '/')} |")
        text = "\n".join(lines) + "\n"
        with open(os.path.join(self.out_dir, "bisect.md"), "w", encoding="utf-8") as f:
            f.write(text)
        print(text)


def resolve(args) -> tuple[str, Ref, Ref, list[str], str]:
    """The bisect's repository, GOOD, BAD, candidates (oldest first, BAD last) and spec path;
    raises BenchError on bad input, before anything is built."""
    repo = builds.find_repo(args.repo or os.getcwd())
    if args.ref:
        raise BenchError("--bisect takes GOOD and BAD, not --ref")
    if len(args.only) != 1:
        raise BenchError("--bisect needs the point: --only POINT (one pattern, one point)")
    if args.rounds < 1:
        raise BenchError("--rounds must be at least 1")
    changes = builds.tracked_changes(repo)
    if changes:
        raise BenchError(f"{repo} has uncommitted changes ({len(changes)} files, e.g. "
                         f"{changes[0].strip()}): --bisect measures commits only; commit or "
                         "stash them first (a bench of WORKTREE measures them)")
    good_name, bad_name = args.bisect
    if builds.WORKTREE in (good_name, bad_name):
        raise BenchError("--bisect takes commits, not WORKTREE")
    good = Ref(good_name, "good", builds.commit_of(repo, good_name), "")
    bad = Ref(bad_name, "bad", builds.commit_of(repo, bad_name), "")
    good.subject = builds.subject_of(repo, good.commit)
    bad.subject = builds.subject_of(repo, bad.commit)
    if good.commit == bad.commit:
        raise BenchError("GOOD and BAD are the same commit")
    if subprocess.run(["git", "-C", repo, "merge-base", "--is-ancestor", good.commit,
                       bad.commit], check=False).returncode != 0:
        raise BenchError(f"GOOD ({good.short}) is not an ancestor of BAD ({bad.short})")
    candidates = str(builds.git(repo, "rev-list", "--first-parent", "--reverse",
                                f"{good.commit}..{bad.commit}")).split()
    if not candidates:
        raise BenchError(f"no commits between GOOD ({good.short}) and BAD ({bad.short})")
    spec = os.path.abspath(args.spec)
    if not os.path.isfile(spec):
        raise BenchError(f"{args.spec}: no such spec file")
    return repo, good, bad, candidates, spec


def bisect_command(args) -> int:
    stop = steps.Stop()
    stop.install()
    repo, good, bad, candidates, spec = resolve(args)
    binary = steps.caller_binary(args.raylab)
    caller_points = steps.caller_plan(binary, spec, args.only)
    if binary and len(caller_points) != 1:
        raise BenchError(f"--only {args.only[0]} picks {len(caller_points)} points of "
                         f"{args.spec}; it must pick one" +
                         "".join(f"\n  {p.id}" for p in caller_points[:10]))
    out_dir = os.path.abspath(args.output or f"bisect-{good.commit[:8]}-{bad.commit[:8]}")
    cache = BuildCache(args.cache_dir or builds.default_cache_dir(), repo, args.preset,
                       args.target, args.jobs)
    b = Bisect(args, repo, spec, out_dir, good, bad, candidates, cache, caller_points, stop)
    b.restore()
    b.save(status="running")
    print(f"raylab bench --bisect: {good.short}..{bad.short}, {len(candidates)} commits "
          f"(about {max(1, math.ceil(math.log2(len(candidates) + 1)))} steps), point "
          f"{caller_points[0].id if caller_points else args.only[0]}; state in "
          f"{b.state_path}; builds in {cache.root}" + (" with ccache" if cache.ccache else ""),
          file=sys.stderr)
    return b.run()
