"""raylab bench --build-only: the builds a bench or a bisect will measure, and nothing measured.

For a bench, every --ref. For a bisect, GOOD, BAD and the commits its search can pick in its
first --build-levels steps after BAD, for either verdict of each (no commit skipped): at most
2 + 2^L - 1 builds, of which the search uses 2 + L. The builds need only CPUs, so they can run
while the GPU does other work (scripts/device-session.sh's bench-prebuild step, under `nice`),
and the measuring command later finds them in the cache (its flock waits for a build still
running). Nothing is written but the cache.

Exit status: 0 every build succeeded, 1 one or more failed (the bench or the bisect will skip or
refuse them as it would have), 2 bad input.
"""

from __future__ import annotations

import os
import sys

from . import bisection, builds, steps
from .builds import BenchError, BuildCache, Ref
from .runs import Progress


def refs_to_build(args) -> tuple[str, list[Ref]]:
    """The repository and the refs the command would build, in the order it would need them."""
    if args.bisect:
        repo, good, bad, candidates, _ = bisection.resolve(args)
        ahead = bisection.first_picks(len(candidates), args.build_levels)  # never BAD's index
        return repo, [good, bad, *(bisection.commit_ref(repo, candidates[i]) for i in ahead)]
    repo = builds.find_repo(args.repo or os.getcwd())
    if not args.ref:
        raise BenchError("--build-only builds the --ref commits (or a --bisect's): give them")
    return repo, builds.resolve_refs(repo, args.ref)


def build_only_command(args) -> int:
    if args.build_levels < 0:
        raise BenchError("--build-levels must be 0 or more")
    repo, refs = refs_to_build(args)
    cache = BuildCache(args.cache_dir or builds.default_cache_dir(), repo, args.preset,
                       args.target, args.jobs)
    print(f"raylab bench --build-only: {len(refs)} builds ({args.preset} preset, target "
          f"{args.target}) in {cache.root}" + (" with ccache" if cache.ccache else ""),
          file=sys.stderr)
    estimate = cache.typical_build_s() or steps.DEFAULT_BUILD_S
    progress = Progress(len(refs), estimate * len(refs))
    built = steps.build_refs(cache, refs, progress, estimate)
    for ref in refs:
        b = built[ref.label]
        state = ("cached" if b.cached else f"built in {b.duration_s:.0f} s") if b.ok else \
            f"FAILED at {b.stage}: {b.reason}"
        print(f"{ref.short} {state}  {ref.subject[:60]}")
    return 0 if all(b.ok for b in built.values()) else 1
