#!/usr/bin/env bash
# Installs what is missing, builds with the ci preset, and runs every test: ctest, then pytest.
# GPU tests skip with their reason when no device is present.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh ci
(cd build/ci && ctest --output-on-failure -j "$(nproc)" --timeout 600)
if compgen -G "tests/python/test_*.py" >/dev/null; then
  RAYLAB_BIN="$PWD/build/ci/raylab" /usr/bin/python3 -m pytest -q tests/python
fi
