#!/usr/bin/env bash
# Is the gap between the collector's and ncu's L2 counters on cuda-fixed a matter of where the
# kernel's memory lies? probe-l2-clients.sh (H100, a6d9560) found the TEX unit's own L2 reads
# +3% and their L2 misses +50% under the collector, with the instruction counts, local-memory
# sectors and duration the same: the kernel runs the same code on different cache behaviour.
# cuda-fixed's recursion stack spans ~40k resident threads x a few KB of local memory, about
# the L2's size, so its hit rate may hang on the physical placement of that stack, which ncu's
# own allocations in the process move. This collects L1 (local loads), L2 (TEX unit, fabric)
# and DRAM counters with both tools under layouts changed from outside the kernel: the device
# stack size (the stride between warps' stacks) and eager module loading (which allocates all
# code up front). If ncu's numbers move between layouts by as much as the tools differ, the
# metric depends on placement and the gap is not the collector's.
# Usage: scripts/probe-l2-layout.sh [RAYLAB_BINARY]   (output under $OUT when set)
# Environment: VARIANTS ("cuda-fixed cuda-iterative").
set -uo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/gpu/raylab}
out=${OUT:-out/probe-l2-layout}
variants=${VARIANTS:-"cuda-fixed cuda-iterative"}
mkdir -p "$out"
metrics=$(grep -v '^#' scripts/probes/l2-layout-metrics.txt | paste -sd, -)
settings=(--scene scenes/paper-benchmark.json --width 1280 --height 720 --spp 5 --depth 5)
# name=environment; "base" twice for each tool's run-to-run spread.
layouts=("base=" "base2=" "stack8k=RAYLAB_DEVICE_STACK_BYTES=8192"
         "stack16k=RAYLAB_DEVICE_STACK_BYTES=16384" "eager=CUDA_MODULE_LOADING=EAGER")
for v in $variants; do
  for layout in "${layouts[@]}"; do
    name=${layout%%=*} envs=${layout#*=}
    echo "probe-l2-layout: $v, $name" >&2
    env $envs RAYLAB_VERBOSE=1 "$bin" profile "${settings[@]}" --variant "$v" --metrics "$metrics" \
      --json "$out/$v.$name.raylab.json" >"$out/$v.$name.raylab.txt" 2>&1
    env $envs ncu --metrics "$metrics" --clock-control none --cache-control none \
      --replay-mode kernel --csv --print-units base "$bin" profile "${settings[@]}" \
      --variant "$v" --metrics none >"$out/$v.$name.ncu.csv" 2>&1
  done
done
/usr/bin/python3 - "$out" "$variants" "${layouts[@]%%=*}" <<'PY' | tee "$out/probe-l2-layout.md"
import json, sys
sys.path.insert(0, "reports")
from metric_validation import ncu_launches
out, variants, *layouts = sys.argv[1:]
names = [l.strip() for l in open("scripts/probes/l2-layout-metrics.txt")
         if l.strip() and not l.startswith("#")]
def derived(c):
    """The two hit rates the question is about, in percent."""
    try:
        c["L1 local load hit %"] = 100 * c["l1tex__t_sectors_pipe_lsu_mem_local_op_ld_lookup_hit.sum"] \
            / c["l1tex__t_sectors_pipe_lsu_mem_local_op_ld.sum"]
        c["L2 TEX read hit %"] = 100 * c["lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum"] \
            / c["lts__t_sectors_srcunit_tex_op_read.sum"]
    except (KeyError, ZeroDivisionError):
        pass
    return c
for v in variants.split():
    cols = {}
    for name in layouts:
        try:
            k = json.load(open(f"{out}/{v}.{name}.raylab.json"))["metrics"]["kernels"][-1]["values"]
            cols[("raylab", name)] = derived({n: k[n]["value"] for n in k})
        except (OSError, KeyError, IndexError, ValueError):
            cols[("raylab", name)] = {}
        try:
            launches = ncu_launches(open(f"{out}/{v}.{name}.ncu.csv", errors="replace").read())
        except OSError:
            launches = []
        cols[("ncu", name)] = derived(dict(launches[-1]["hw"])) if launches else {}
    keys = [(t, n) for n in layouts for t in ("raylab", "ncu")]
    print(f"## {v}\n\n| metric | " + " | ".join(f"{t} {n}" for t, n in keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for m in names + ["L1 local load hit %", "L2 TEX read hit %"]:
        cells = [cols[k].get(m) for k in keys]
        print(f"| {m} | " + " | ".join("n/a" if c is None else f"{c:.6g}" for c in cells) + " |")
    print()
PY
