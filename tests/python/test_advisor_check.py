"""profiling/validation/advisor_check.py: the advisor's device checks (docs/advisor.md,
"Checking an estimate") judged on a folder of profiles and times. The profiles here are made
so the answer is known: each "after" variant removes one cause of its "before" exactly, and
the times are set from the estimates, so the ratios are 1 (pass) or chosen to fail.
"""

import copy
import json
import os
import subprocess

import pytest

from conftest import DATA, ROOT

RAYLAB = os.environ.get("RAYLAB_BIN")
CHECK = os.path.join(ROOT, "profiling", "validation", "advisor_check.py")
PYTHON = "/usr/bin/python3"

pytestmark = pytest.mark.skipif(not RAYLAB, reason="RAYLAB_BIN is not set")

INST = "smsp__sass_inst_executed"
THREADS = "smsp__sass_thread_inst_executed"
PRED = "smsp__sass_thread_inst_executed_pred_on"
DFMA = "smsp__sass_thread_inst_executed_op_dfma_pred_on"
LOCAL_LD = "smsp__sass_inst_executed_op_local_ld"
GLD = "smsp__sass_inst_executed_op_global_ld"
GST = "smsp__sass_inst_executed_op_global_st"
COUNTERS = [INST, THREADS, PRED, DFMA, "smsp__sass_thread_inst_executed_op_dadd_pred_on",
            "smsp__sass_thread_inst_executed_op_dmul_pred_on",
            "smsp__sass_thread_inst_executed_op_conversion_pred_on", LOCAL_LD,
            "smsp__sass_inst_executed_op_local_st", GLD, GST,
            "smsp__sass_branch_targets_threads_divergent",
            "smsp__sass_branch_targets_threads_uniform"]


def line(file, n, stalls, **counters):
    c = {k: 0 for k in COUNTERS}
    c.update({INST: 1000, THREADS: 32000, PRED: 32000})
    c.update({k: v for k, v in counters.items()})
    return {"file": file, "line": n, "code": f"line {n}", "pcs": 1, "counters": c,
            "derived": {}, "samples": sum(stalls.values()), "sample_share": None,
            "stalls": stalls}


def profile(variant, kernel, lines):
    totals = {k: sum(ln["counters"][k] for ln in lines) for k in COUNTERS}
    totals["samples"] = sum(ln["samples"] for ln in lines)
    stalls = {}
    for ln in lines:
        for r, n in ln["stalls"].items():
            stalls[r] = stalls.get(r, 0) + n
    return {"schema": "raylab-source-profile", "schema_version": 1, "variant": variant,
            "scene": "scenes/paper-benchmark.json", "settings_summary": "1280x720, 5 spp, depth 5",
            "gpu": "NVIDIA H100 80GB HBM3", "git_commit": "abc1234",
            "kernels": [{"name": f"render_{kernel}", "function": f"_Z{kernel}", "cubin_crc": 1,
                         "has_line_info": True, "instructions": len(lines), "totals": totals,
                         "stalls": stalls, "lines": lines,
                         "unattributed": {"pcs": 0, "counters": {}, "samples": 0},
                         "launch": {"grid": [10, 1, 1], "block": [64, 1, 1],
                                    "threads_per_block": 64, "registers_per_thread": 64,
                                    "local_bytes_per_thread": 0, "static_shared_bytes": 0,
                                    "dynamic_shared_bytes": 0,
                                    "occupancy": {"occupancy": 1.0,
                                                  "occupancy_without_limiter": 1.0,
                                                  "limiter": "warps"}}}]}


TRACER = "renderers/core/tracer.h"
BASE = "renderers/cuda/cuda_baseline.cu"
SECTORS, IDEAL = "smsp__sass_sectors_mem_global", "smsp__sass_sectors_mem_global_ideal"
SHARED = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared"
SHARED_IDEAL = "smsp__sass_l1tex_pipe_lsu_wavefronts_mem_shared_ideal"


def filler():
    return line(TRACER, 99, {"selected": 700})


def folder(tmp_path, measured=None):
    tmp_path.mkdir(parents=True, exist_ok=True)
    """Six profiles and their times, each pair's "after" removing exactly one or two causes:
    - cuda-baseline (1100 samples): fp64 (100 math_pipe_throttle samples at a fp64 share of
      1/4: 25), the framebuffer's RMW (5 stores a warp: 4/5 of 100 = 80), local memory (a
      local-only line's 100 long_scoreboard samples) and an uncoalesced line (below);
      cuda-fixed keeps the last two, so the pair predicts (25 + 80) / 1100;
    - cuda-fixed (900): local memory 100, which cuda-iterative removes: 100 / 900;
    - cuda-iterative (800): the line of 4 sectors for each ideal one, 100 lg_throttle samples,
      (1 - 1/4) x 100 = 75, which cuda-shared removes: 75 / 800;
    - cuda-bvh-general (800): two wavefronts for each ideal one, 100 mio_throttle: 50 / 800.
    The times are set so that every measured gain equals its prediction."""
    fp64 = line(TRACER, 10, {"math_pipe_throttle": 100}, **{DFMA: 8000})
    rmw = line(BASE, 30, {"selected": 100}, **{GLD: 100, GST: 100})
    local = line(TRACER, 20, {"long_scoreboard": 100}, **{LOCAL_LD: 1000})
    clean_fp64 = line(TRACER, 10, {})
    uncoalesced = line(TRACER, 40, {"lg_throttle": 100}, **{SECTORS: 4000, IDEAL: 1000})
    conflicts = line(TRACER, 50, {"mio_throttle": 100}, **{SHARED: 2000, SHARED_IDEAL: 1000})
    docs = {
        "cuda-baseline": profile("cuda-baseline", "baseline",
                                 [fp64, rmw, local, uncoalesced, filler()]),
        "cuda-fixed": profile("cuda-fixed", "fixed", [clean_fp64, local, uncoalesced, filler()]),
        "cuda-iterative": profile("cuda-iterative", "iterative",
                                  [clean_fp64, uncoalesced, filler()]),
        "cuda-shared": profile("cuda-shared", "shared", [clean_fp64, line(TRACER, 40, {}),
                                                           filler()]),
        "cuda-bvh-general": profile("cuda-bvh-general", "bvh_general", [conflicts, filler()]),
        "cuda-bvh": profile("cuda-bvh", "bvh", [line(TRACER, 50, {}), filler()]),
    }
    fixed = 100 * (1 - 105 / 1100)
    iterative = fixed * (1 - 100 / 900)
    ms = {"cuda-baseline": 100.0, "cuda-fixed": fixed, "cuda-iterative": iterative,
          "cuda-shared": iterative * (1 - 75 / 800), "cuda-bvh-general": 10.0,
          "cuda-bvh": 10.0 * (1 - 50 / 800)}
    ms.update(measured or {})
    for v, doc in docs.items():
        name = f"source-{v}.json" if v != "cuda-bvh-general" else \
            "source-cuda-bvh.cuda-bvh-general.json"
        (tmp_path / name).write_text(json.dumps(doc))
    with open(os.path.join(DATA, "table2.json"), encoding="utf-8") as f:
        results = json.load(f)
    template = next(r for r in results["records"] if r["status"] == "ok")
    recs = []
    for v, t in ms.items():
        r = copy.deepcopy(template)
        r["params"]["variant"] = v
        r["timing"]["kernel_ms_stats"] = {"median": t}
        recs.append(r)
    results["records"] = recs
    (tmp_path / "advisor-pairs.json").write_text(json.dumps(results))
    return tmp_path


def check(path, *extra):
    return subprocess.run([PYTHON, CHECK, str(path), "--raylab", RAYLAB, *extra],
                          capture_output=True, text=True, timeout=300)


def test_exact_predictions_pass_and_the_record_is_written(tmp_path):
    out = tmp_path / "record.md"
    p = check(folder(tmp_path), "-o", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    text = out.read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| cuda-")]
    assert [r.split(" |")[0] for r in rows] == [
        "| cuda-fixed against cuda-baseline", "| cuda-iterative against cuda-fixed",
        "| cuda-shared against cuda-iterative", "| cuda-bvh against cuda-bvh-general"]
    assert all(r.endswith("| 0.0% | 1.00 | yes |") for r in rows), rows
    assert "9.5%" in rows[0] and "11.1%" in rows[1] and "9.4%" in rows[2] and "6.2%" in rows[3]
    for cause in ("fp64-leftovers", "global-rmw-loop", "local-memory"):
        verdict = next(ln for ln in text.splitlines() if ln.startswith(f"- {cause}"))
        assert "among the top five" in verdict and verdict.endswith("(ok)"), verdict
    assert text == p.stdout


def test_a_prediction_far_from_the_measurement_fails(tmp_path):
    p = check(folder(tmp_path, {"cuda-fixed": 50.0}))  # measured 50%, predicted 9.5%
    assert p.returncode == 1
    row = next(ln for ln in p.stdout.splitlines() if ln.startswith("| cuda-fixed against"))
    assert row.endswith("| NO |")


def test_a_gain_within_the_noise_is_judged_by_the_noise(tmp_path):
    # cuda-fixed measured 1% faster where 9.5% is predicted: a ratio of 9.5, but with 3% noise
    # on each of 10 runs (u = 1.25 x 3% / sqrt(10) x sqrt(2) = 1.7%) the band reaches 1.4% +
    # 3.4%: still a fail; with 12% noise (u = 6.7%) it reaches 14.8%: a pass.
    for noise, verdict in ((0.03, "NO"), (0.12, "yes")):
        d = folder(tmp_path / str(noise), {"cuda-fixed": 99.0})
        results = json.loads((d / "advisor-pairs.json").read_text())
        for r in results["records"]:
            r["timing"]["kernel_ms_stats"]["rel_noise"] = noise
            r["timing"]["runs"] = 10
        (d / "advisor-pairs.json").write_text(json.dumps(results))
        row = next(ln for ln in check(d).stdout.splitlines()
                   if ln.startswith("| cuda-fixed against"))
        assert row.endswith(f"| {verdict} |"), row


def test_fp64_lines_that_still_run_fp64_after_the_fix_fail(tmp_path):
    d = folder(tmp_path)
    fixed = json.loads((d / "source-cuda-fixed.json").read_text())
    fixed["kernels"][0]["lines"][0]["counters"][DFMA] = 5
    (d / "source-cuda-fixed.json").write_text(json.dumps(fixed))
    p = check(d)
    assert "- fp64-leftovers: among the top five: 1 of its lines still run fp64 in cuda-fixed" \
        " (FAILED)" in p.stdout


def test_a_missing_profile_is_bad_input(tmp_path):
    d = folder(tmp_path)
    os.remove(d / "source-cuda-shared.json")
    p = check(d)
    assert p.returncode == 2 and "cuda-shared" in p.stderr


H100 = os.path.join(DATA, "advisor", "h100-7e3839d")


def unpacked_h100(tmp_path):
    """The paper variants' real profiles and kernel times (H100, 7e3839d: scripts/device-session.sh
    source-profiles advisor-profiles) and the binary's SASS listing, gunzipped into tmp_path."""
    import gzip
    for name in os.listdir(H100):
        with gzip.open(os.path.join(H100, name), "rb") as src:
            (tmp_path / name[:-3]).write_bytes(src.read())
    return tmp_path


def test_the_h100_profiles_give_the_recorded_verdicts(tmp_path):
    # What the device showed at 7e3839d, kept so that a change of the model shows in its effect
    # on real data: every pair within the band (the occupancy model for the two that changed
    # occupancy, no gain against no gain for the paper's fixes, the unneeded-features cause for
    # cuda-bvh's specialisation, read off the specialised kernel's lines in nvdisasm -g); fp64
    # leftovers and local memory in cuda-baseline's top five, the framebuffer's
    # read-modify-write sixth (both at 0.0% on an H100).
    d = unpacked_h100(tmp_path)
    out = tmp_path / "record.md"
    p = check(d, "--sass", str(d / "raylab-7e3839d.sass"),
              "--sass", str(d / "cuda-bvh-lines-7e3839d.sass"), "-o", str(out))
    assert p.returncode == 1, p.stderr
    text = out.read_text()
    rows = {r.split("|")[1].strip(): r for r in text.splitlines() if r.startswith("| cuda-")}
    assert rows["cuda-fixed against cuda-baseline"].rstrip().endswith("| yes |")
    assert rows["cuda-iterative against cuda-fixed"].rstrip().endswith("| yes |")
    assert "occupancy 12.5% -> 25.0%" in rows["cuda-iterative against cuda-fixed"]
    assert rows["cuda-shared against cuda-iterative"].rstrip().endswith("| yes |")
    bvh = rows["cuda-bvh against cuda-bvh-general"]
    assert bvh.rstrip().endswith("| yes |") and "code for features the scene does not use" in bvh
    assert "- fp64-leftovers: among the top five: 4 lines, none with fp64 in cuda-fixed (ok)" in text
    assert "- local-memory: among the top five (ok)" in text
    assert "- global-rmw-loop: NOT in the top five (FAILED)" in text
    # Without the line listing the specialisation is not predicted, and without any listing the
    # fp64 cause cannot be judged on a GH100 profile.
    p = check(d, "--sass", str(d / "raylab-7e3839d.sass"))
    assert "| cuda-bvh against cuda-bvh-general |" in p.stdout
    assert [r for r in p.stdout.splitlines()
            if r.startswith("| cuda-bvh against")][0].rstrip().endswith("| NO |")
    p = check(d)
    assert "- fp64-leftovers: NOT in the top five (FAILED)" in p.stdout
