"""raylab bench: one experiment on several commits, compared; and a bisect for regressions.

  raylab bench SPEC --ref A --ref B [--ref C ...] -o DIR [--only PATTERN]... [--rounds 2]
               [--preset default] [--target raylab] [--cache-dir DIR] [--repo DIR] [--jobs N]
               [--budget FILE] [--alpha 0.05] [--time wall|kernel] [--resume | --force]
  raylab bench (SPEC --ref A --ref B ... | --bisect GOOD BAD SPEC --only POINT) --build-only
               [--build-levels 2]: the builds alone, in the cache (prebuild.py)
  raylab bench --bisect GOOD BAD SPEC --only POINT [--threshold 5] [--metric NAME
               [--higher-is-better | --lower-is-better]] [--speedup] [-o DIR] [same options]

`raylab bench` (cli/bench.cpp) runs this package as `python3 experiments/bench ARGS`, naming
itself with `--raylab`. Each ref is a commit-ish of the repository (`--repo`, default: the one
holding the current folder), or WORKTREE for its working tree with uncommitted changes. A bench
compares every ref against the first (compare_refs.py); a bisect finds the first commit whose
point regressed (bisection.py). Their exit statuses are in those modules.
"""

from __future__ import annotations

import argparse
import sys

import compare
import raylab_results

from . import bisection, compare_refs, prebuild
from .builds import BenchError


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
    p.add_argument("--speedup", action="store_true",
                   help="--bisect: the first commit that made the point faster (or more "
                   "efficient) by more than --threshold")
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
    p.add_argument("--build-only", action="store_true",
                   help="build what the bench or bisect would measure, in the cache; measure "
                   "nothing")
    p.add_argument("--build-levels", type=int, default=2,
                   help="--build-only --bisect: the search's first N steps after BAD, both "
                   "verdicts of each (default 2)")
    p.add_argument("--raylab", help="the calling raylab binary (plans the spec up front)")
    return p


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    try:
        if not 0 < args.alpha < 1:
            raise BenchError("--alpha must be between 0 and 1")
        if args.resume and args.force:
            raise BenchError("--resume and --force exclude each other")
        if args.build_only:
            return prebuild.build_only_command(args)
        if args.bisect:
            return bisection.bisect_command(args)
        if args.speedup:
            raise BenchError("--speedup is for --bisect GOOD BAD")
        if args.metric or args.direction:
            raise BenchError("--metric and its direction are for --bisect (a bench compares "
                             "every metric against the budget)")
        if not args.output:
            raise BenchError("give the output folder with -o DIR")
        return compare_refs.bench_command(args)
    except (BenchError, compare.InputError, raylab_results.ResultsError) as e:
        print(f"raylab bench: error: {e}", file=sys.stderr)
        return 2
