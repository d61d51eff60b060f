"""`python3 experiments/bench ARGS`, what `raylab bench` runs (or `python3 -m bench` from
experiments/): the bench's command line (cli.py)."""

import os
import sys

if not __package__:
    # Run as a folder, Python put the folder itself first on the path: put its parent there
    # instead, so that its modules are imported once, as the package `bench`, and none of them
    # (runs, steps, ...) can shadow another module of that name.
    _HERE = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0]) == _HERE:
        sys.path.pop(0)
    sys.path.insert(0, os.path.dirname(_HERE))

from bench.cli import main  # noqa: E402

sys.exit(main(sys.argv[1:]))
