#!/usr/bin/env bash
# Installs what raylab needs from Debian/Ubuntu packages, then the one PyPI package Debian
# lacks (NVIDIA's flip-evaluator, for FLIP in the reports) into the project's virtual
# environment .venv/ (git-ignored, made with --system-site-packages so Debian's numpy and
# matplotlib stay the ones used). Skips what is already there; works as root or through sudo.
# Idempotent: a second run installs nothing. Without network (the device machine) the wheel
# comes from .device-debs/wheels/ (scripts/fetch-device-debs.sh) when there; failing that, the
# venv step warns and the reports still work (they say that FLIP is missing).
set -euo pipefail
cd "$(dirname "$0")/.."

# Pinned: the records' flip_mean values are this version's (docs/results-schema.md).
FLIP_EVALUATOR_VERSION=1.7

# ccache: raylab bench builds every commit it measures in a worktree of its own, and the tests
# build several (tests/python/test_bench.py); ccache makes all but the first cheap.
# clang and libclang-rt-dev (libFuzzer, the sanitizers' runtimes): the fuzz preset only.
packages=(cmake ninja-build g++ git pkg-config libcli11-dev nlohmann-json3-dev libgtest-dev
  libtinyobjloader-dev libstb-dev libpng-dev libembree-dev python3 python3-matplotlib
  python3-numpy python3-pil python3-pytest python3-venv chromium ccache clang libclang-rt-dev
  slurm-wlm slurm-client munge)  # a real one-node Slurm for the Slurm tests (scripts/slurm-local.sh)

install_venv() {
  local py=.venv/bin/python3
  if [ -x "$py" ] && "$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('flip-evaluator') != '$FLIP_EVALUATOR_VERSION')" 2>/dev/null; then
    echo "install-deps: .venv has flip-evaluator $FLIP_EVALUATOR_VERSION"
    return 0
  fi
  echo "install-deps: installing flip-evaluator $FLIP_EVALUATOR_VERSION into .venv"
  if ! { [ -x "$py" ] || /usr/bin/python3 -m venv --system-site-packages .venv; } ||
     ! { { [ -d .device-debs/wheels ] &&
           "$py" -m pip install -q --disable-pip-version-check --no-index \
             --find-links .device-debs/wheels "flip-evaluator==$FLIP_EVALUATOR_VERSION"; } ||
         "$py" -m pip install -q --disable-pip-version-check \
           "flip-evaluator==$FLIP_EVALUATOR_VERSION"; }; then
    echo "install-deps: warning: could not install flip-evaluator in .venv; reports will say FLIP is missing" >&2
  fi
}

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages present"
  install_venv
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  sudo=()
elif command -v sudo >/dev/null 2>&1; then
  sudo=(sudo)
else
  echo "install-deps: missing ${missing[*]} and not root (no sudo to install them)" >&2
  exit 1
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
# Without network (the device machine) apt fails fast instead of retrying; the venv still gets
# its wheel from .device-debs/wheels/ before the failure is reported.
apt_options=(-o Acquire::Retries=0 -o Acquire::http::Timeout=20)
if ! { "${sudo[@]}" apt-get update -qq "${apt_options[@]}" &&
       "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${apt_options[@]}" \
         "${missing[@]}" >/dev/null; }; then
  echo "install-deps: could not install ${missing[*]}" >&2
  install_venv
  exit 1
fi
echo "install-deps: done"
install_venv
