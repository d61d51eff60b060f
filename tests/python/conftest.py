"""Shared paths for the report tests: reports/ and this folder are importable."""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
REPORTS = os.path.join(ROOT, "reports")
DATA = os.path.join(HERE, "data")
for p in (REPORTS, HERE):
    if p not in sys.path:
        sys.path.insert(0, p)
