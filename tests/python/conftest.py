"""Shared paths for the Python tests: reports/, profiling/validation/, experiments/ (for the
package `bench`) and this folder are importable, and so is the project's .venv
(scripts/install-deps.sh: flip-evaluator) when it exists, so the FLIP tests run under Debian's
/usr/bin/python3 too. VENV_PYTHON runs the reports as `raylab report` does."""

import glob
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
REPORTS = os.path.join(ROOT, "reports")
VALIDATION = os.path.join(ROOT, "profiling", "validation")
EXPERIMENTS = os.path.join(ROOT, "experiments")
DATA = os.path.join(HERE, "data")
for p in (REPORTS, VALIDATION, EXPERIMENTS, HERE):
    if p not in sys.path:
        sys.path.insert(0, p)
_venv_site = glob.glob(os.path.join(ROOT, ".venv", "lib", f"python{sys.version_info.major}."
                                    f"{sys.version_info.minor}", "site-packages"))
if _venv_site and _venv_site[0] not in sys.path:
    sys.path.append(_venv_site[0])  # after Debian's packages: only what Debian lacks comes from it
_venv_python = os.path.join(ROOT, ".venv", "bin", "python3")
VENV_PYTHON = _venv_python if os.access(_venv_python, os.X_OK) else "/usr/bin/python3"
