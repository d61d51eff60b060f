#!/usr/bin/env bash
# Installs what is missing, builds with the ci preset, and runs every test: ctest, then pytest,
# then the loaders' fuzzers for a minute (scripts/fuzz.sh: its own small clang build; FUZZ_SECONDS
# changes the minute, 0 skips them). GPU tests skip with their reason when no device is present.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh ci
(cd build/ci && ctest --output-on-failure -j "$(nproc)" --timeout 600)
if compgen -G "tests/python/test_*.py" >/dev/null; then
  RAYLAB_BIN="$PWD/build/ci/raylab" /usr/bin/python3 -m pytest -q tests/python
fi
if [ "${FUZZ_SECONDS:-60}" != 0 ]; then
  scripts/fuzz.sh "${FUZZ_SECONDS:-60}"
fi
