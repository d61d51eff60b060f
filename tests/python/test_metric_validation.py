"""profiling/validation/metric_validation.py, the report of scripts/validate-metrics.sh: ncu's
CSV and pass count are read as ncu prints them, every verdict (within tolerance, within ncu's
own spread, past both) comes out as defined, and the report fails on what the issue says must
fail."""

import json
import math
import os

import pytest

from conftest import DATA

import metric_validation as mv  # noqa: E402

REAL = os.path.join(DATA, "validation")
HEADER = ('"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream",'
          '"Block Size","Grid Size","Device","CC","Section Name","Metric Name","Metric Unit",'
          '"Metric Value"')

CATALOG = [
    {"name": "inst_executed", "unit": "count", "is_percentage": False,
     "formula": "smsp__inst_executed.sum", "hw_metrics": ["smsp__inst_executed.sum"]},
    {"name": "gld_efficiency", "unit": "%", "is_percentage": True,
     "formula": "smsp__eff.pct", "hw_metrics": ["smsp__eff.pct"]},
    {"name": "ipc", "unit": "instructions/cycle", "is_percentage": False,
     "formula": "smsp__inst_executed.sum / sm__cycles.sum",
     "hw_metrics": ["smsp__inst_executed.sum", "sm__cycles.sum"]},
]


def ncu_csv(launches):
    """ncu's details-page CSV for launches given as {hw metric: value}; values printed with
    thousands separators, as ncu does."""
    lines = ["==PROF== Connected to process 1 (raylab)", HEADER]
    for i, hw in enumerate(launches):
        for name, value in hw.items():
            lines.append(f'"{i}","1","raylab","127.0.0.1","render_fixed(const SceneView *)","1",'
                         f'"7","(8, 8, 1)","(160, 90, 1)","0","9.0","Command line profiler '
                         f'metrics","{name}","","{value:,}"')
    return "\n".join(lines) + "\n"


def raylab_json(values_per_launch, mode, overhead=0.1):
    kernels = [{"name": "render_fixed", "launch": i,
                "values": {k: {"value": v, "unit": ""} for k, v in values.items()}}
               for i, values in enumerate(values_per_launch)]
    doc = {"metrics": {"status": "ok", "cache_control": mode, "passes": 2,
                       "collection_ms": 10.0, "kernels": kernels}}
    if mode == "none":
        doc["timing"] = {"median_ms_without_trace": 90.0, "median_ms_with_trace": 90.1,
                         "trace_overhead_pct": overhead}
    return doc


def hw(inst=1000.0, eff=37.1, cycles=500.0):
    return {"smsp__inst_executed.sum": inst, "smsp__eff.pct": eff, "sm__cycles.sum": cycles}


def ours(inst=1000.0, eff=37.1, ipc=2.0):
    return {"inst_executed": inst, "gld_efficiency": eff, "ipc": ipc}


def write_run(work, variant="cuda-fixed", raylab=None, ncu1=None, ncu2=None, overhead=0.1,
              recorded_mode=None):
    """Both cache modes, the same values in each unless given: raylab/ncu1/ncu2 map a mode to
    its values (raylab: ours(); ncu: a list of hw() per launch, warm-up first)."""
    raylab, ncu1, ncu2 = raylab or {}, ncu1 or {}, ncu2 or {}
    with open(os.path.join(work, "catalog.json"), "w") as f:
        json.dump({"catalog": CATALOG}, f)
    for mode in mv.MODES:
        stem = os.path.join(work, f"{variant}.{mode}")
        doc = raylab_json([raylab.get(mode, ours())], (recorded_mode or {}).get(mode, mode),
                          overhead)
        with open(f"{stem}.raylab.json", "w") as f:
            json.dump(doc, f)
        first = ncu1.get(mode, [hw(inst=7.0), hw()])
        with open(f"{stem}.ncu1.csv", "w") as f:
            f.write(ncu_csv(first))
        with open(f"{stem}.ncu2.csv", "w") as f:
            f.write(ncu_csv(ncu2.get(mode, first)))
        with open(f"{stem}.ncu1.log", "w") as f:
            f.write('==PROF== Profiling "render_fixed" - 0: 0%....50%....100% - 3 passes\n'
                    '==PROF== Profiling "render_fixed" - 1: 0%....50%....100% - 3 passes\n')
        with open(f"{stem}.walls", "w") as f:
            f.write("1.5 4.0\n")


def report(work, variants=("cuda-fixed",)):
    path = os.path.join(work, "report.md")
    code = mv.main(["--work", str(work), "--report", path, "--header", "GPU: test", *variants])
    with open(path) as f:
        return code, f.read()


def test_agreement_passes_and_reports_passes_and_walls(tmp_path):
    write_run(tmp_path)
    code, text = report(tmp_path)
    assert code == 0
    assert "Past tolerance" not in text
    # ncu's pass count from its progress lines, and the wall difference in ms.
    assert "| cuda-fixed | none | 1 | 2 | 3 | 10.0 | 2500.0 | 90.000 | 90.100 | +0.10% | 0 |" in text
    assert "| cuda-fixed | all | 1 | 2 | 3 | 10.0 | 2500.0 |  |  |  | 0 |" in text


def test_the_last_launches_are_compared_not_the_warm_up(tmp_path):
    # The warm-up launch (first) is far off; only the frame's launch counts.
    write_run(tmp_path, ncu1={m: [hw(inst=1.0, eff=1.0), hw()] for m in mv.MODES})
    assert report(tmp_path)[0] == 0


def test_a_count_past_one_percent_fails(tmp_path):
    write_run(tmp_path, raylab={"all": ours(inst=1020.0)})
    code, text = report(tmp_path)
    assert code == 1
    assert "cuda-fixed, cache all: inst_executed: raylab 1020 against ncu 1000" in text
    assert "| inst_executed | count | render_fixed | 1000 | 1000 | 0.000% | 0.000% | n/a | yes | " \
           "1020 | 1000 | 1.961% | 0.000% | n/a | NO |" in text


def test_percentages_are_compared_in_points(tmp_path):
    write_run(tmp_path, raylab={"none": ours(eff=37.5), "all": ours(eff=37.7)})
    code, text = report(tmp_path)
    assert code == 1
    assert "0.400 pt | 0.000 pt | n/a | yes" in text
    assert "0.600 pt | 0.000 pt | n/a | NO" in text


def test_within_ncus_own_spread_is_marked_spread(tmp_path):
    # raylab 3% off ncu's first run, ncu's second run 5% off its first: not raylab's error.
    write_run(tmp_path, raylab={"none": ours(inst=1030.0, ipc=2.06)},
              ncu2={"none": [hw(inst=7.0), hw(inst=1050.0)]})
    code, text = report(tmp_path)
    assert code == 0
    assert "| inst_executed | count | render_fixed | 1030 | 1000 | 2.913% | 4.762% | n/a | spread |" \
        in text


def write_second_run(work, values_per_mode, variant="cuda-fixed"):
    for mode in mv.MODES:
        with open(os.path.join(work, f"{variant}.{mode}.raylab2.json"), "w") as f:
            json.dump(raylab_json([values_per_mode.get(mode, ours())], mode), f)


def test_within_the_collectors_own_spread_is_marked_spread(tmp_path):
    # ncu agrees with itself; the collector's two runs are 4% apart and it is 3% off ncu: a
    # deviation that size is the collector's noise, and the table shows whose spread it was.
    write_run(tmp_path, raylab={"none": ours(inst=1030.0, ipc=2.06)})
    write_second_run(tmp_path, {"none": ours(inst=990.0, ipc=1.98)})
    code, text = report(tmp_path)
    assert code == 0
    assert "| inst_executed | count | render_fixed | 1030 | 1000 | 2.913% | 0.000% | 3.883% | " \
           "spread |" in text


def test_past_the_collectors_own_spread_fails(tmp_path):
    write_run(tmp_path, raylab={"none": ours(inst=1080.0, ipc=2.16)})
    write_second_run(tmp_path, {"none": ours(inst=1070.0, ipc=2.14)})
    code, text = report(tmp_path)
    assert code == 1
    assert "| 1080 | 1000 | 7.407% | 0.000% | 0.926% | NO |" in text


def test_verdict_takes_the_larger_spread_and_ignores_a_missing_one():
    nan = math.nan
    assert mv.verdict(103.0, nan, 100.0, 105.0, False)[0] == "spread"    # ncu's 4.8%
    assert mv.verdict(103.0, 107.0, 100.0, 100.0, False)[0] == "spread"  # the collector's 3.7%
    assert mv.verdict(103.0, nan, 100.0, 100.0, False)[0] == "NO"
    assert mv.verdict(100.5, nan, 100.0, nan, False)[0] == "yes"
    assert mv.verdict(nan, 100.0, 100.0, 100.0, False)[0] == "NO"      # no reading of ours


def test_past_both_tolerance_and_spread_fails(tmp_path):
    write_run(tmp_path, raylab={"none": ours(inst=1080.0, ipc=2.16)},
              ncu2={"none": [hw(inst=7.0), hw(inst=1050.0)]})
    assert report(tmp_path)[0] == 1


def test_formulas_use_the_catalogs_arithmetic(tmp_path):
    # ipc = inst / cycles: ours 2.0 against 1000 / 400 = 2.5 fails.
    write_run(tmp_path, ncu1={"all": [hw(), hw(cycles=400.0)]})
    code, text = report(tmp_path)
    assert code == 1
    assert "cache all: ipc: raylab 2 against ncu 2.5" in text
    assert mv.evaluate("a.sum / b.sum", {"a.sum": 1.0, "b.sum": 0.0}) == 0.0
    with pytest.raises(KeyError):
        mv.evaluate("a.sum * 2", {})


def test_a_metric_ncu_lacks_fails(tmp_path):
    write_run(tmp_path, ncu1={"none": [hw(), {"smsp__inst_executed.sum": 1000.0}]})
    code, text = report(tmp_path)
    assert code == 1
    assert "gld_efficiency: raylab 37.1 against ncu nan" in text


def test_activity_overhead_past_two_percent_fails(tmp_path):
    write_run(tmp_path, overhead=2.5)
    code, text = report(tmp_path)
    assert code == 1
    assert "cuda-fixed: Activity API overhead 2.50% > 2%" in text


def test_a_run_in_the_wrong_cache_mode_fails(tmp_path):
    write_run(tmp_path, recorded_mode={"all": "none"})
    code, text = report(tmp_path)
    assert code == 1
    assert "raylab recorded cache control 'none', asked for 'all'" in text


def test_fewer_ncu_launches_than_raylabs_fails(tmp_path):
    write_run(tmp_path, ncu1={"none": []})
    code, text = report(tmp_path)
    assert code == 1
    assert "raylab saw 1 launches, ncu 0" in text


def test_real_device_files_parse_and_compare():
    """H200 output of 0a9792b (before the cache modes): 2 launches (warm-up, frame) of 32 hardware
    metrics each, values with thousands separators; the deterministic metrics agree and the DRAM
    read rate shows the 7% that the cache modes were added for."""
    with open(os.path.join(REAL, "cuda-fixed.h200.ncu.csv")) as f:
        launches = mv.ncu_launches(f.read())
    assert len(launches) == 2
    assert all(len(l["hw"]) == 32 for l in launches)
    assert launches[1]["hw"]["gpu__time_duration.sum"] == 89332960.0
    assert launches[1]["hw"]["dram__bytes_read.sum.per_second"] == 755250917.47
    assert all(not math.isnan(v) for l in launches for v in l["hw"].values())
    with open(os.path.join(REAL, "cuda-fixed.h200.raylab.json")) as f:
        raylab = json.load(f)
    catalog = [{"name": n, "unit": u, "is_percentage": p, "formula": f, "hw_metrics": []}
               for n, u, p, f in [
                   ("gld_efficiency", "%", True,
                    "smsp__sass_average_data_bytes_per_sector_mem_global_op_ld.pct"),
                   ("inst_executed", "count", False, "smsp__inst_executed.sum"),
                   ("dram_read_throughput", "bytes/s", False, "dram__bytes_read.sum.per_second")]]
    rows, failures = mv.compare_mode(catalog, raylab, launches, launches)
    verdicts = {r[0]["name"]: r[4] for r in rows}
    assert verdicts == {"gld_efficiency": "yes", "inst_executed": "yes",
                        "dram_read_throughput": "NO"}
    assert len(failures) == 1 and failures[0].startswith("dram_read_throughput")


def test_pass_count_from_progress_lines():
    assert mv.ncu_passes('==PROF== Profiling "k" - 0: 0%....50%....100% - 1 pass\n') == 1
    assert mv.ncu_passes("- 5 passes\n- 7 passes\n") == 7
    assert mv.ncu_passes("no progress lines") is None


def test_calibration_rows_put_ncus_reading_beside_the_collectors():
    checks = [
        {"kernel": "calibrate_stream_read", "quantity": "L2 TEX read sectors", "measured": 1000.0,
         "low": 990, "high": 1010, "ok": True},
        {"kernel": "calibrate_stream_read", "quantity": "L2 TEX read hit %", "measured": 1.0,
         "low": 0, "high": 12.5, "ok": True},
        {"kernel": "calibrate_l2_resident", "quantity": "DRAM bytes read", "measured": None,
         "low": 0, "high": 103, "ok": False},
    ]
    raylab = {"calibration": {"checks": checks},
              "metrics": {"kernels": [{"name": "calibrate_stream_read", "values": {}},
                                      {"name": "calibrate_l2_resident", "values": {}}]}}
    warmup = {"name": "calibrate_stream_read", "hw": {}}
    launches = [warmup,
                {"name": "calibrate_stream_read",
                 "hw": {"lts__t_sectors_srcunit_tex_op_read.sum": 1020.0,
                        "lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum": 10.0,
                        "dram__bytes_read.sum": 5.0}},
                {"name": "calibrate_l2_resident",
                 "hw": {"lts__t_sectors_srcunit_tex_op_read.sum": 10.0,
                        "lts__t_sectors_srcunit_tex_op_read_lookup_hit.sum": 9.0,
                        "dram__bytes_read.sum": 100.0}}]
    rows = mv.calibration_rows(raylab, launches)
    assert [(r[0], r[1]) for r in rows] == [(c["kernel"], c["quantity"]) for c in checks]
    # ncu's last two launches are the calibration's; the warm-up's are skipped.
    assert rows[0][6] == 1020.0 and rows[0][7] is False  # 2% past the count
    assert rows[1][6] == pytest.approx(100 * 10 / 1020) and rows[1][7] is True
    assert math.isnan(rows[2][4]) and rows[2][5] is False  # raylab's missing reading fails
    assert rows[2][6] == 100.0 and rows[2][7] is True


def test_the_collectors_second_run_shows_its_own_spread(tmp_path):
    catalog = CATALOG
    first = raylab_json([{"inst_executed": 1000, "gld_efficiency": 37.1, "ipc": 2.0}], "none")
    second = raylab_json([{"inst_executed": 1000, "gld_efficiency": 38.0, "ipc": 2.1}], "none")
    rows, compared = mv.own_spread(catalog, first, second)
    assert compared == 3
    # inst_executed did not move; gld_efficiency moved 0.9 pt (> 0.5); ipc 4.8% (> 1%).
    assert [(m["name"], round(d, 4)) for m, _, _, _, d in rows] == [
        ("gld_efficiency", 0.9), ("ipc", round(0.1 / 2.1, 4))]


def test_the_report_lists_the_collectors_spread_when_it_ran_twice(tmp_path):
    write_run(tmp_path)
    assert "own spread" not in report(tmp_path)[1]  # one run: no section
    for mode in mv.MODES:
        with open(os.path.join(tmp_path, f"cuda-fixed.{mode}.raylab2.json"), "w") as f:
            json.dump(raylab_json([ours(ipc=2.1 if mode == "all" else 2.0)], mode), f)
    code, text = report(tmp_path)
    assert code == 0  # the spread is reported, not judged
    assert "| cuda-fixed | none | 3 of 3 | none |" in text
    assert "| cuda-fixed | all | 2 of 3 | ipc 4.762% (render_fixed) |" in text
