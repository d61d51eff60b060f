#!/usr/bin/env bash
# The device machine has no network: this downloads (here) the Debian packages that the GPU
# build needs beyond the CUDA toolkit, into .device-debs/ (git-ignored), which the device tool
# carries. scripts/gpu-check.sh unpacks them on the device into /opt/raylab-deps (never into /).
# It also downloads flip-evaluator's wheels (the reports' FLIP) for the CPython versions a
# device image may have into .device-debs/wheels/, which scripts/install-deps.sh installs from.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p .device-debs
cd .device-debs
apt-get download libcli11-dev nlohmann-json3-dev libtinyobjloader-dev libtinyobjloader2rc10 \
  libstb-dev libstb0 libgtest-dev libpng-dev libpng16-16 zlib1g-dev ninja-build \
  ccache libhiredis0.14 >/dev/null  # ccache: raylab bench's builds of each commit (docs/bench.md)
ls -1
flip_version=$(sed -n 's/^FLIP_EVALUATOR_VERSION=//p' ../scripts/install-deps.sh)
for py in 3.10 3.11 3.12 3.13; do
  /usr/bin/python3 -m pip download -q --disable-pip-version-check --no-deps --only-binary :all: \
    --python-version "$py" --platform manylinux2014_x86_64 -d wheels \
    "flip-evaluator==$flip_version" || echo "fetch-device-debs: no flip-evaluator wheel for $py" >&2
done
ls -1 wheels
