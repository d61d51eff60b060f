"""Side-by-side table of raw counters for the L2 probes (scripts/probes/probe-l2-*.sh,
probe-l1-carveout.sh, probe-in-ncu.sh, probe-restack.sh, probe-l2-capacity.sh).

Usage: counter_table.py OUT METRIC_LIST "VARIANT..." CONDITION...
Reads OUT/VARIANT.CONDITION.raylab.json (raylab profile --json) and OUT/VARIANT.CONDITION.ncu.csv
(ncu --csv --print-units base), takes the last launch of each, and prints one Markdown table per
variant: a row per metric of METRIC_LIST plus two derived hit rates and the launch's
shared-memory carve-out (raylab's timed run; ncu's launch__shared_mem_config_size, when the
probe asked ncu for it), a column per tool and condition. A file that is missing or failed gives
"n/a" cells (the raylab .txt log says why); a row with no value in any column is left out.
"""

import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "profiling", "validation"))
from metric_validation import ncu_launches  # noqa: E402

DERIVED = {
    "L1 local load hit %": ("l1tex__t_sectors_pipe_lsu_mem_local_op_ld_lookup_hit.sum",
                            "l1tex__t_sectors_pipe_lsu_mem_local_op_ld.sum"),
    "L2 TEX read hit %": ("lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum",
                          "lts__t_sectors_srcunit_tex_op_read.sum"),
}
CARVEOUT = "shared-memory carve-out (bytes)"


def with_derived(values):
    for name, (hits, total) in DERIVED.items():
        if values.get(total):
            values[name] = 100 * values[hits] / values[total] if hits in values else None
    return values


def raylab_values(path):
    try:
        doc = json.load(open(path))
        kernel = doc["metrics"]["kernels"][-1]["values"]
    except (OSError, KeyError, IndexError, ValueError):
        return {}
    values = with_derived({n: kernel[n]["value"] for n in kernel})
    timed = doc.get("kernels_timed") or [{}]  # empty when the probe skipped the trace
    if "shared_memory_config_bytes" in timed[-1]:
        values[CARVEOUT] = timed[-1]["shared_memory_config_bytes"]
    return values


def ncu_values(path):
    try:
        launches = ncu_launches(open(path, errors="replace").read())
    except OSError:
        return {}
    if not launches:
        return {}
    values = with_derived(dict(launches[-1]["hw"]))
    if "launch__shared_mem_config_size" in values:
        values[CARVEOUT] = values["launch__shared_mem_config_size"]
    return values


def main():
    out, metric_list, variants, *conditions = sys.argv[1:]
    names = [line.strip() for line in open(metric_list)
             if line.strip() and not line.startswith("#")]
    for v in variants.split():
        columns = []
        for c in conditions:  # a condition may have been run with one tool only
            if os.path.exists(f"{out}/{v}.{c}.raylab.txt"):
                columns.append((f"raylab {c}", raylab_values(f"{out}/{v}.{c}.raylab.json")))
            if os.path.exists(f"{out}/{v}.{c}.ncu.csv"):
                columns.append((f"ncu {c}", ncu_values(f"{out}/{v}.{c}.ncu.csv")))
        print(f"## {v}\n\n| metric | " + " | ".join(t for t, _ in columns) + " |")
        print("|---" * (len(columns) + 1) + "|")
        for m in names + list(DERIVED) + [CARVEOUT]:
            cells = [values.get(m) for _, values in columns]
            if all(c is None for c in cells):
                continue  # a derived row whose counters this probe did not ask for
            print(f"| {m} | " + " | ".join("n/a" if c is None else f"{c:.6g}" for c in cells)
                  + " |")
        print()


if __name__ == "__main__":
    main()
