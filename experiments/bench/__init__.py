"""raylab bench: one experiment on several commits, each built once in a cache of git worktrees,
run interleaved and compared; and a bisect for the first commit that regressed (docs/bench.md).

An experiment runner, not a report: it builds and runs raylab, then reads the results with the
reports' modules. `python3 experiments/bench ARGS` (what `raylab bench` runs) enters through
__main__.py; cli.py parses the arguments. The modules, each importing only those below it:

    cli.py           the arguments; a bench or a bisect
    compare_refs.py  a bench: every ref against the first, DIR/compare.md, the exit status
    bisection.py     --bisect: the binary search over GOOD..BAD, its state in DIR/bisect.json
    steps.py         one bench's steps, shared by both: builds, plans, interleaved runs,
                     DIR/<ref>.json
    runs.py          one `raylab run --only ID` per point, ref and round; the rounds pooled
    builds.py        refs, the build cache of git worktrees, configure and build
"""

import os
import sys

# The reports' modules (compare, raylab_results, tables, units) are top-level modules of
# reports/, which is a folder of scripts, not a package: the bench reads its results with them.
_REPORTS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), "reports")
if _REPORTS not in sys.path:
    sys.path.insert(0, _REPORTS)
