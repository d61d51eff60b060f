"""Writes the fixtures of tests/python/test_source_validation.py from one hand-made kernel:
render_fixed's SASS, each instruction with its counts and its inlining stack (innermost line
first), as ncu's source page and raylab's source profile would show the same frame.

  cuda-fixed.source.csv   ncu --import R --page source --csv --print-source cuda,sass, in the
                          layout ncu 2025.3 prints: per file a "File Path" row, a "Function
                          Name" row and the header, then each CUDA line followed by the SASS
                          rows listed under it; an inlined instruction is listed under every
                          line of its stack, a CUDA line's own row sums the SASS rows below it,
                          "..." rows stand for elided addresses
  cuda-fixed.sass.csv     ncu ... --print-source sass: a "Kernel Name" row, the header, every
                          instruction (also the one without line information)
  cuda-fixed.raylab.json  raylab profile --source --json (docs/results-schema.md): each
                          instruction on its innermost line (with its offset and counts in the
                          line's pc_offsets, pc_inst_executed, pc_thread_inst_executed), the
                          one without a line under "unattributed"

Files as ncu prints them: absolute, one through ../, one as a basename. PC samples: 10000 on
lines, so shares are samples / 100 percent: intersect.h:42 30%, intersect.h:47 20%, rng.h:17
15%, cuda_fixed.cu:35 12%, cuda_fixed.cu:22 10% (the top five), tracer.h:88 8%.

Usage: /usr/bin/python3 tests/python/data/source_validation/make_fixtures.py
"""

import csv
import io
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
KERNEL = "render_fixed"
MANGLED = "_ZN6raylab12_GLOBAL__N_112render_fixedEPKNS_9SceneViewENS_8PixelJobE"
DEMANGLED = ("raylab::(anonymous namespace)::render_fixed(const raylab::SceneView *, "
             "raylab::PixelJob)")
BASE = 0x7F3A2C6E0A00

KERNEL_FILE = "renderers/cuda/cuda_fixed.cu"
TRACER = "renderers/core/tracer.h"
INTERSECT = "renderers/core/intersect.h"
RNG = "renderers/core/rng.h"
# How ncu names each file.
NCU_FILE = {KERNEL_FILE: "/work/main/renderers/cuda/cuda_fixed.cu",
            TRACER: "/work/main/build/gpu/../../renderers/core/tracer.h",
            INTERSECT: "/work/main/renderers/core/intersect.h",
            RNG: "rng.h"}

A, B, H = (KERNEL_FILE, 22), (KERNEL_FILE, 30), (KERNEL_FILE, 35)
C, F = (TRACER, 88), (TRACER, 95)
D, E = (INTERSECT, 42), (INTERSECT, 47)
G = (RNG, 17)
CODE = {
    (KERNEL_FILE, 18): "__global__ void render_fixed(const SceneView* scene, PixelJob job) {",
    A: "  const uint32_t px = blockIdx.x * blockDim.x + threadIdx.x;",
    B: "  const Vec3f c = trace(ray, *scene, rng, job.depth);",
    H: "  job.out[idx] = c;",
    C: "    const Hit hit = intersect(ray, scene);",
    F: "    const float u = rng.next_float();",
    D: "  const float disc = b * b - c;",
    E: "  if (disc < 0.0f) return false;",
    G: "    state = state * 747796405u + 2891336453u;",
}

# (offset, SASS, warp instructions, thread instructions, divergent branch targets, samples,
#  inlining stack, innermost first)
SASS = [
    (0x000, "S2R R0, SR_CTAID.X", 1000, 32000, 0, 600, [A]),
    (0x010, "IMAD R0, R0, c[0x0][0x0], R3", 1000, 32000, 0, 400, [A]),
    (0x020, "MOV R4, R0", 1000, 32000, 0, 500, [B]),
    (0x030, "BSSY B0, 0x7f3a2c6e0b00", 4000, 120000, 7, 800, [C, B]),
    (0x040, "FFMA R5, R6, R6, -R7", 50000, 1500000, 0, 1800, [D, C, B]),
    (0x050, "FSETP.GEU.AND P0, PT, R5, RZ, PT", 50000, 1500000, 0, 1200, [D, C, B]),
    (0x060, "@!P0 BRA 0x7f3a2c6e0b00", 50000, 1500000, 120, 2000, [E, C, B]),
    (0x070, "IMAD R8, R8, 0x2c9277b5, RZ", 20000, 600000, 0, 900, [G, F, B]),
    (0x080, "IADD3 R8, R8, -0x53a2f74b, RZ", 20000, 600000, 0, 600, [G, F, B]),
    (0x090, "STG.E.128 desc[UR4][R2.64], R8", 1000, 32000, 0, 700, [H]),
    (0x0A0, "STG.E desc[UR4][R2.64+0x10], R12", 1000, 32000, 0, 500, [H]),
    (0x0B0, "EXIT", 1000, 32000, 0, 0, []),
]
ELIDED_AFTER = {0x020, 0x080}  # ncu prints a "..." row after these in the cuda,sass view

HEADER = ["Line No", "Source", "Address", "Source", "Warp Stall Sampling (All Samples)",
          "Warp Stall Sampling (Not-issued Samples)", "# Samples", "Instructions Executed",
          "Thread Instructions Executed", "Predicated-On Thread Instructions Executed",
          "Avg. Threads Executed", "Avg. Predicated-On Threads Executed", "Divergent Branches",
          "Address Space", "Access Operation", "stall_long_sb", "stall_selected"]


def counted(n):
    """Numbers as ncu's CSV may print them: thousands separated."""
    return f"{n:,}"


def metric_cells(rows):
    """The metric cells of a CUDA line (the sum of `rows`) or of one SASS row."""
    inst = sum(r[2] for r in rows)
    threads = sum(r[3] for r in rows)
    samples = sum(r[5] for r in rows)
    divergent = sum(r[4] for r in rows)
    avg = f"{threads / inst:.2f}" if inst else "0"
    space = "Global" if len(rows) == 1 and rows[0][1].startswith("STG") else "-"
    op = "Store" if space == "Global" else "-"
    return [counted(samples), counted(samples // 2), counted(samples), counted(inst),
            counted(threads), counted(threads), avg, avg, counted(divergent), space, op,
            counted(samples // 4), counted(samples // 10)]


def csv_text(rows):
    out = io.StringIO()
    csv.writer(out, quoting=csv.QUOTE_ALL, lineterminator="\n").writerows(rows)
    return out.getvalue()


def source_csv(header=HEADER, function=DEMANGLED):
    rows = [["==PROF== Connected to process 4242 (/work/main/build/gpu/raylab)"],
            ["==PROF== Disconnected from process 4242"]]
    for file in (KERNEL_FILE, INTERSECT, TRACER, RNG):
        rows += [["File Path", NCU_FILE[file]], ["Function Name", function], header]
        lines = sorted({loc[1] for r in SASS for loc in r[6] if loc[0] == file} |
                       {line for (f, line) in CODE if f == file})
        for line in lines:
            under = [r for r in SASS if (file, line) in r[6]]
            rows.append([str(line), CODE[(file, line)], "-", "-", *metric_cells(under)])
            for r in under:
                rows.append(["", "", f"0x{BASE + r[0]:x}", "      " + r[1], *metric_cells([r])])
                if r[0] in ELIDED_AFTER:
                    rows.append(["", "", "...", "...", *["-"] * (len(header) - 4)])
    return csv_text(rows)


def sass_csv():
    header = [h for i, h in enumerate(HEADER) if i >= 2]
    rows = [["==PROF== Connected to process 4242 (/work/main/build/gpu/raylab)"],
            ["Kernel Name", DEMANGLED, ""], header]
    for r in SASS:
        rows.append([f"0x{BASE + r[0]:x}", "      " + r[1], *metric_cells([r])])
    return csv_text(rows)


def raylab_json():
    keys = ["smsp__sass_inst_executed", "smsp__sass_thread_inst_executed",
            "smsp__sass_thread_inst_executed_pred_on",
            "smsp__sass_branch_targets_threads_divergent",
            "smsp__sass_branch_targets_threads_uniform", "smsp__sass_inst_executed_op_global",
            "smsp__sass_sectors_mem_global", "smsp__sass_sectors_mem_global_ideal",
            "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared",
            "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared_ideal"]
    total_inst = sum(r[2] for r in SASS)
    total_samples = sum(r[5] for r in SASS)
    lines = []
    for loc in sorted({r[6][0] for r in SASS if r[6]}):
        own = [r for r in SASS if r[6] and r[6][0] == loc]
        inst = sum(r[2] for r in own)
        threads = sum(r[3] for r in own)
        divergent = sum(r[4] for r in own)
        uniform = sum(r[2] for r in own if "BRA" in r[1] or "BSSY" in r[1]) - divergent
        stores = [r for r in own if r[1].startswith("STG")]
        counters = dict.fromkeys(keys, 0)
        counters.update({keys[0]: inst, keys[1]: threads, keys[2]: threads, keys[3]: divergent,
                         keys[4]: max(uniform, 0), keys[5]: sum(r[2] for r in stores),
                         keys[6]: 4 * sum(r[2] for r in stores),
                         keys[7]: 4 * sum(r[2] for r in stores)})
        samples = sum(r[5] for r in own)
        lines.append({
            "file": loc[0], "line": loc[1], "code": CODE[loc], "pcs": len(own),
            "counters": counters,
            "pc_offsets": [r[0] for r in own], "pc_inst_executed": [r[2] for r in own],
            "pc_thread_inst_executed": [r[3] for r in own],
            "derived": {"inst_share": inst / total_inst, "threads_per_inst": threads / inst,
                        "pred_on_threads_per_inst": threads / inst,
                        "divergent_branch_targets": divergent,
                        "divergent_share": (divergent / (divergent + uniform)
                                            if divergent + uniform else None),
                        "sectors_per_request": 4.0 if stores else None,
                        "ideal_sectors_per_request": 4.0 if stores else None,
                        "shared_wavefronts_per_ideal": None},
            "samples": samples, "sample_share": samples / total_samples,
            "stalls": {k: v for k, v in (("long_scoreboard", samples // 4),
                                         ("selected", samples // 10)) if v}})
    unattributed = [r for r in SASS if not r[6]]
    totals = {k: sum(line["counters"][k] for line in lines) for k in keys}
    totals[keys[0]] += sum(r[2] for r in unattributed)
    totals[keys[1]] += sum(r[3] for r in unattributed)
    totals[keys[2]] += sum(r[3] for r in unattributed)
    totals["samples"] = total_samples
    return {
        "schema": "raylab-source-profile", "schema_version": 1, "variant": "cuda-fixed",
        "scene": "scenes/paper-benchmark.json",
        "settings": {"width": 1280, "height": 720, "spp": 5, "depth": 5, "seed": 1},
        "gpu": "NVIDIA H100 80GB HBM3", "git_commit": "92eaf7b0c1d2",
        "source_root": "/work/main",
        "sass": {"status": "ok", "reason": "", "metrics": keys, "unsupported": [],
                 "records": len(SASS), "dropped_records": 0, "pass_ms": 180.2},
        "sampling": {"status": "ok", "reason": "", "period_log2": 17, "period_cycles": 131072,
                     "collection_mode": "kernel-serialized", "samples": total_samples,
                     "dropped": 0, "hardware_buffer_full": False, "non_user_kernel_samples": 0,
                     "pass_ms": 60.1, "stall_reasons": ["long_scoreboard", "selected"]},
        "costs": {"frame_ms": 92.1, "sass_pass_ms": 180.2, "sampling_pass_ms": 60.1,
                  "sass_pass_x_frame": 1.96, "sampling_pass_x_frame": 0.65},
        "check": {"status": "ok", "reason": "",
                  "rows": [{"kernel": KERNEL, "counter": k, "per_line_sum": totals[k],
                            "kernel_level": totals[k], "ok": True} for k in keys[:1]]},
        "kernels": [{
            "name": KERNEL, "function": MANGLED, "cubin_crc": 2868471111, "has_line_info": True,
            "instructions": len(SASS), "totals": totals,
            "stalls": {"long_scoreboard": sum(line["stalls"].get("long_scoreboard", 0)
                                              for line in lines),
                       "selected": sum(line["stalls"].get("selected", 0) for line in lines)},
            "lines": lines,
            "unattributed": {"pcs": len(unattributed),
                             "counters": {keys[0]: sum(r[2] for r in unattributed)},
                             "samples": sum(r[5] for r in unattributed)}}],
    }


def main():
    with open(os.path.join(HERE, "cuda-fixed.source.csv"), "w") as f:
        f.write(source_csv())
    with open(os.path.join(HERE, "cuda-fixed.sass.csv"), "w") as f:
        f.write(sass_csv())
    with open(os.path.join(HERE, "cuda-fixed.raylab.json"), "w") as f:
        json.dump(raylab_json(), f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
