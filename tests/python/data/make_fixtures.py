#!/usr/bin/env -S /usr/bin/python3
"""Writes the hand-made results files the report tests read (docs/results-schema.md, v1).

The numbers are chosen by hand (Table 2's times are the paper's, in milliseconds); this script
only spreads them into repetitions and computes the statistics the runner would. Run it again
after changing a number, then regenerate the golden tables (tests/python/README.md says how).

  table2.json   one point, the paper's six variants, metrics for Table 1 (CPU: unavailable)
  sweeps.json   spheres, depth and spp sweeps (spp with error_vs_converged), a failed record,
                images (PFM) for three variants and the reference at the base point
"""

import json
import math
import os
import statistics
import struct

HERE = os.path.dirname(os.path.abspath(__file__))

ENVIRONMENT = {
    "date": "2026-12-13T11:00:00Z",
    "build": {"version": "0.1.0", "git_commit": "7eab528c0ffe", "build_type": "Release",
              "compiler": "GNU 12.2.0", "cxx_flags": "-O3 -DNDEBUG",
              "features": {"cuda": True, "cuda_architectures": "90", "cupti": True,
                           "nvtx": True, "openmp": True, "openmp_threads": 16,
                           "embree": True}},
    "host": {"hostname": "gpu-node-07", "cpu_model": "AMD EPYC 9454 48-Core Processor",
             "logical_cores": 16, "memory_bytes": 137438953472},
    "gpus": {"driver_version": "13.0", "runtime_version": "13.0", "devices": [
        {"index": 0, "name": "NVIDIA H100 80GB HBM3", "compute_capability": "9.0",
         "memory_bytes": 85520809984, "sm_count": 132, "sm_clock_khz": 1980000,
         "memory_clock_khz": 2619000}]},
    "clocks": {"start": {"sm_mhz": 1980, "memory_mhz": 2619},
               "end": {"sm_mhz": 1980, "memory_mhz": 2619}, "throttled": False},
}
GPU = "NVIDIA H100 80GB HBM3"
# Relative deviations of the ten repetitions from the median (a fixed, skewed pattern).
PATTERN = [-0.012, -0.008, -0.004, -0.002, 0.0, 0.0, 0.002, 0.006, 0.011, 0.021]


def stats(samples):
    return {"median": statistics.median(samples), "mean": statistics.fmean(samples),
            "min": min(samples), "max": max(samples),
            "stddev": statistics.stdev(samples),
            "rel_noise": statistics.stdev(samples) / statistics.fmean(samples)}


def r6(x):
    return float(f"{x:.6g}")


def record(params, median_ms, *, device, metrics=None, error=None, image=None, noise=1.0,
           kernel_fraction=0.97):
    p = dict(params)
    rid = ";".join(f"{k}={p[k]}" for k in ("scene", "spheres", "variant", "width", "height",
                                             "spp", "depth", "seed"))
    wall = [r6(median_ms * (1 + noise * d)) for d in PATTERN]
    timing = {"warmup_runs": 1, "runs": len(wall), "wall_ms": wall,
              "wall_ms_stats": stats(wall), "stop_reason": "target noise reached"}
    t_rays = statistics.median(wall)
    if device == "cuda":
        kern = [r6(w * kernel_fraction) for w in wall]
        timing["kernel_ms"] = kern
        timing["kernel_ms_stats"] = stats(kern)
        t_rays = statistics.median(kern)
    rays = p["width"] * p["height"] * p["spp"] * (1 + 2 * p["depth"])
    rec = {"id": rid, "status": "ok", "error": None, "params": p, "device": device,
           "gpu": GPU if device == "cuda" else None,
           "scene_features": "spheres, reflection, area-light", "prepare_ms": 1.25,
           "timing": timing, "rays": rays, "rays_per_second": r6(rays / (t_rays / 1000)),
           "metrics": metrics or {"status": "unavailable",
                                  "reason": "CPU variant" if device == "cpu" else "not requested"},
           "error_vs_same_seed": None, "error_vs_converged": error, "image": image}
    return rec


def failed(params, device, why):
    p = dict(params)
    rid = ";".join(f"{k}={p[k]}" for k in ("scene", "spheres", "variant", "width", "height",
                                             "spp", "depth", "seed"))
    return {"id": rid, "status": "failed", "error": why, "params": p, "device": device,
            "gpu": GPU, "prepare_ms": 3.5, "timing": None, "rays": None,
            "rays_per_second": None, "metrics": {"status": "not requested"},
            "error_vs_same_seed": None, "error_vs_converged": None, "image": None}


def gpu_metrics(values):
    src = {
        "shared_efficiency": ["smsp__sass_average_data_bytes_per_wavefront_mem_shared.pct"],
        "shared_load_throughput": ["l1tex__data_pipe_lsu_wavefronts_mem_shared_op_ld.sum.per_second"],
        "gld_efficiency": ["smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct"],
        "gld_throughput": ["l1tex__t_bytes_pipe_lsu_mem_global_op_ld.sum.per_second"],
        "branch_efficiency": ["smsp__sass_average_branch_targets_threads_uniform.pct"],
        "achieved_occupancy": ["sm__warps_active.avg.pct_of_peak_sustained_active"],
        "flop_count_dp": ["smsp__sass_thread_inst_executed_op_dadd_pred_on.sum",
                          "smsp__sass_thread_inst_executed_op_dmul_pred_on.sum",
                          "smsp__sass_thread_inst_executed_op_dfma_pred_on.sum"],
        "local_load_transactions": ["l1tex__t_sectors_pipe_lsu_mem_local_op_ld.sum"],
        "local_store_transactions": ["l1tex__t_sectors_pipe_lsu_mem_local_op_st.sum"],
    }
    # Units as profiling/metric_catalog.cpp writes them.
    unit = {"shared_efficiency": "%", "shared_load_throughput": "bytes/s",
            "gld_efficiency": "%", "gld_throughput": "bytes/s", "branch_efficiency": "%",
            "achieved_occupancy": "%", "flop_count_dp": "count",
            "local_load_transactions": "sectors", "local_store_transactions": "sectors"}
    vals = {k: {"value": v, "unit": unit[k], "source": src[k]} for k, v in values.items()}
    return {"status": "ok", "passes": 5,
            "kernels": [{"name": "render", "launch": 0, "values": vals}], "values": vals}


PAPER_POINT = {"scene": "paper-random", "spheres": 1000, "width": 1280, "height": 720,
               "spp": 5, "depth": 5, "seed": 1}


def table2_fixture():
    times = [("cpu-baseline", 273460.0, "cpu"), ("cpu-omp", 95420.0, "cpu"),
             ("cuda-baseline", 4180.0, "cuda"), ("cuda-fixed", 2550.0, "cuda"),
             ("cuda-iterative", 2400.0, "cuda"), ("cuda-shared", 12740.0, "cuda")]
    metrics = {
        "cuda-baseline": {"shared_efficiency": 0.0, "shared_load_throughput": 0.0,
                          "gld_efficiency": 18.19, "gld_throughput": 2.6201e9,
                          "branch_efficiency": 91.4, "achieved_occupancy": 41.3,
                          "flop_count_dp": 1.5552e9, "local_load_transactions": 3.21e7,
                          "local_store_transactions": 2.9e7},
        "cuda-fixed": {"shared_efficiency": 0.0, "shared_load_throughput": 0.0,
                       "gld_efficiency": 18.4, "gld_throughput": 4.1e9,
                       "branch_efficiency": 91.6, "achieved_occupancy": 44.0,
                       "flop_count_dp": 0.0, "local_load_transactions": 3.1e7,
                       "local_store_transactions": 2.8e7},
        "cuda-shared": {"shared_efficiency": 3.07, "shared_load_throughput": 1.3595e10,
                        "gld_efficiency": 19.8, "gld_throughput": 4.3833e8,
                        "branch_efficiency": 90.2, "achieved_occupancy": 12.5,
                        "flop_count_dp": 0.0, "local_load_transactions": 3.1e7,
                        "local_store_transactions": 2.8e7},
    }
    records = []
    for variant, ms, dev in times:
        p = dict(PAPER_POINT, variant=variant)
        m = gpu_metrics(metrics[variant]) if variant in metrics else None
        records.append(record(p, ms, device=dev, metrics=m))
    # CPU counters as the runner records them for CPU variants.
    records[0]["metrics"] = {"status": "unavailable",
                             "reason": "CPU variant: the GPU metrics do not apply", "cpu": {
        "wall_ms": 273400.0, "cpu_time_ms": 273100.0, "peak_rss_bytes": 48234496,
        "instructions": "unavailable", "cycles": "unavailable", "branch_misses": "unavailable",
        "hw_counters_reason": "perf_event_open: permission denied (perf_event_paranoid 3)"}}
    return {"schema": "raylab-results", "schema_version": 1,
            "experiment": {"name": "paper-table2", "spec_path": "experiments/specs/paper-table2.json",
                           "spec_sha256": "0" * 64, "spec": {}},
            "environment": ENVIRONMENT, "records": records}


def write_pfm(path, width, height, pixel):
    with open(path, "wb") as f:
        f.write(f"PF\n{width} {height}\n-1.0\n".encode())
        for y in range(height - 1, -1, -1):  # PFM stores the bottom row first
            for x in range(width):
                f.write(struct.pack("<3f", *pixel(x, y)))


def scene_pixel(x, y, w, h, noise):
    # A lit sphere over a floor, plus a deterministic "noise" pattern per variant.
    cx, cy, r = w * 0.5, h * 0.45, h * 0.3
    d = math.hypot(x - cx, y - cy)
    n = noise * math.sin(x * 12.9898 + y * 78.233) * 0.5
    if d < r:
        s = math.sqrt(1 - (d / r) ** 2)
        base = (0.9 * s, 0.3 * s, 0.2 * s)
    elif y > h * 0.7:
        base = (0.2, 0.2, 0.2)
    else:
        base = (0.02, 0.02, 0.05 + 0.1 * y / h)
    return tuple(max(0.0, c + n) for c in base) if noise else base


def sweeps_fixture():
    os.makedirs(os.path.join(HERE, "images"), exist_ok=True)
    base = {"scene": "paper-random", "spheres": 1000, "width": 320, "height": 180, "spp": 5,
            "depth": 5, "seed": 1}
    variants = [("cpu-omp", 800.0, "cpu", 0.95), ("cuda-fixed", 9.0, "cuda", 1.0),
                ("cuda-iterative", 8.0, "cuda", 0.9), ("cuda-shared", 30.0, "cuda", 1.0)]
    points = {}

    def add(params, rec):
        points[rec["id"]] = rec

    for v, t0, dev, slope in variants:
        for spheres in (100, 1000, 10000):
            p = dict(base, spheres=spheres, variant=v)
            if v == "cuda-shared" and spheres == 10000:
                add(p, failed(p, dev, "scene needs 480000 bytes of shared memory; the device "
                                      "allows 232448 per block"))
                continue
            add(p, record(p, t0 * (spheres / 1000) ** slope, device=dev))
        for depth in (1, 3, 5):
            p = dict(base, depth=depth, variant=v)
            add(p, record(p, t0 * (1 + 2 * depth) / 11, device=dev))
        for spp in (1, 2, 5, 10):
            p = dict(base, spp=spp, variant=v)
            rmse = 0.05 * (1.0 if v != "cuda-iterative" else 1.15) / math.sqrt(spp)
            err = {"rmse": r6(rmse), "psnr_db": r6(-20 * math.log10(rmse)),
                   "relative_mse": r6(4 * rmse * rmse), "max_abs": r6(8 * rmse),
                   "mean_abs": r6(0.6 * rmse), "nan_or_inf": 0, "differing_fraction": 0.4}
            add(p, record(p, t0 * spp / 5, device=dev, error=err))
    w, h = 32, 18
    imgs = {"reference": 0.0, "cpu-omp": 0.05, "cuda-fixed": 0.05, "cuda-iterative": 0.08}
    for v, noise in imgs.items():
        write_pfm(os.path.join(HERE, "images", f"{v}.pfm"), w, h,
                  lambda x, y, n=noise: scene_pixel(x, y, w, h, n))
    for rec in points.values():
        if rec["status"] == "ok" and rec["params"] == dict(base, variant=rec["params"]["variant"]) \
                and rec["params"]["variant"] in imgs:
            rec["image"] = f"images/{rec['params']['variant']}.pfm"
    ref = record(dict(base, variant="reference"), 2400.0, device="cpu")
    ref["image"] = "images/reference.pfm"
    records = list(points.values()) + [ref]
    return {"schema": "raylab-results", "schema_version": 1,
            "experiment": {"name": "sweeps", "spec_path": "experiments/specs/sweeps.json",
                           "spec_sha256": "1" * 64, "spec": {}},
            "environment": ENVIRONMENT, "records": records}


def main():
    for name, doc in (("table2.json", table2_fixture()), ("sweeps.json", sweeps_fixture())):
        with open(os.path.join(HERE, name), "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
    # The JSON-lines form of table2.json, as the runner leaves it while it works.
    doc = table2_fixture()
    header = {k: v for k, v in doc.items() if k != "records"}
    with open(os.path.join(HERE, "table2.json.jsonl"), "w") as f:
        f.write(json.dumps(header) + "\n")
        for r in doc["records"]:
            f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
