#!/usr/bin/env bash
# The first commit after GOOD whose KERNEL (a __global__ function of FILE.cu, by a part of its
# mangled name) uses LIMIT registers or more, found without a GPU: git bisect run over a
# temporary clone, each step one nvcc -cubin of FILE.cu with the gpu preset's flags (sm_90,
# -O3, -lineinfo) and ptxas -v's register count. A register rise is a common cause of a kernel's
# slowdown (occupancy), and this names the commit in minutes where a device bisect
# (raylab bench --bisect) needs a build and a run on the device per step.
# Usage: scripts/bisect-registers.sh GOOD BAD renderers/cuda/cuda_baseline.cu render_baseline 170
# Prints each step's count and the first commit at or above LIMIT; the clone is removed after.
set -euo pipefail
[ $# -eq 5 ] || { sed -n 2,9p "$0" >&2; exit 2; }
good=$1 bad=$2 file=$3 kernel=$4 limit=$5
cd "$(dirname "$0")/.."
nvcc=${NVCC:-$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)}
[ -x "$nvcc" ] || { echo "bisect-registers: nvcc not found (NVCC)" >&2; exit 2; }
clone=$(mktemp -d)
trap 'rm -rf "$clone"' EXIT
git clone -q --no-hardlinks "$PWD" "$clone/repo"
step="$clone/step.sh"
cat >"$step" <<STEP
#!/usr/bin/env bash
# One step: exit 0 (old) below $limit registers, 1 (new) at or above, 125 (skip) when the file
# does not compile or has no such kernel.
cd "$clone/repo"
[ -f "$file" ] || exit 125
out=\$("$nvcc" -DRAYLAB_HAVE_CUDA=1 -DRAYLAB_HAVE_NVTX=1 -I. -O3 -DNDEBUG -arch=sm_90 -lineinfo \
  --expt-relaxed-constexpr -std=c++17 -Xptxas -v -cubin "$file" -o "$clone/step.cubin" 2>&1) ||
  exit 125
regs=\$(grep -A2 "Function properties for .*$kernel" <<<"\$out" | grep -o "Used [0-9]* registers" |
  grep -o "[0-9]*" | head -1)
[ -n "\$regs" ] || exit 125
echo "bisect-registers: \$(git rev-parse --short=12 HEAD) $kernel \$regs registers"
[ "\$regs" -lt "$limit" ]
STEP
chmod +x "$step"
cd "$clone/repo"
git bisect start --first-parent "$bad" "$good" >/dev/null
git bisect run "$step" | grep -E "^bisect-registers:|is the first bad commit"
git log -1 --format='%h %s' refs/bisect/bad
