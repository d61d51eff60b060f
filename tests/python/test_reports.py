"""Reports: reading results files, the paper's tables (golden files), charts, the HTML file,
and the `raylab report` command.

Golden tables live in data/golden/. After a deliberate change to the tables, regenerate them
with `RAYLAB_UPDATE_GOLDEN=1 /usr/bin/python3 -m pytest tests/python/test_reports.py` and
review the diff.
"""

import csv
import io
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import DATA, REPORTS

import charts  # noqa: E402
import html_report  # noqa: E402
import raylab_results  # noqa: E402
import tables  # noqa: E402
import units  # noqa: E402

sys.path.insert(0, DATA)  # make_fixtures.write_pfm

GOLDEN = os.path.join(DATA, "golden")
UPDATE = os.environ.get("RAYLAB_UPDATE_GOLDEN") == "1"
PYTHON = "/usr/bin/python3"


def load(name):
    return raylab_results.load(os.path.join(DATA, name))


def check_golden(name, text):
    path = os.path.join(GOLDEN, name)
    if UPDATE:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w", encoding="utf-8", newline="") as f:
            f.write(text)
    with open(path, encoding="utf-8", newline="") as f:
        expected = f.read()
    assert text == expected, f"{name} differs from the golden file (see module docstring)"


def write_doc(tmp_path, doc, name="r.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return str(path)


def fixture_doc(name="table2.json"):
    with open(os.path.join(DATA, name)) as f:
        return json.load(f)


# ---------------------------------------------------------------------------------------------
# Reading

def test_json_and_jsonl_forms_read_the_same():
    a, b = load("table2.json"), load("table2.json.jsonl")
    assert [r.id for r in a.records] == [r.id for r in b.records]
    assert [r.wall.median for r in a.records] == [r.wall.median for r in b.records]
    assert a.experiment_name == b.experiment_name == "paper-table2"
    assert a.variants() == ["cpu-baseline", "cpu-omp", "cuda-baseline", "cuda-fixed",
                            "cuda-iterative", "cuda-shared"]


def test_jsonl_with_a_half_written_last_line_keeps_the_rest(tmp_path):
    with open(os.path.join(DATA, "table2.json.jsonl")) as f:
        text = f.read()
    path = tmp_path / "partial.json.jsonl"
    path.write_text(text + '{"id": "scene=paper-random;spheres=1000;variant=cuda-x", "sta')
    res = raylab_results.load(str(path))
    assert len(res.records) == 6
    assert res.warnings and "incomplete last record" in res.warnings[0]


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(schema="something-else"), "schema"),
    (lambda d: d.update(schema_version=2), "schema_version"),
    (lambda d: d["experiment"].pop("name"), "experiment.name"),
    (lambda d: d.pop("records"), "records"),
    (lambda d: d["records"][2].pop("id"), "records[2].id"),
    (lambda d: d["records"][1].update(status="maybe"), "records[1].status"),
    (lambda d: d["records"][3]["params"].pop("variant"), "records[3].params.variant"),
    (lambda d: d["records"][0].pop("timing"), "records[0].timing"),
    (lambda d: (d["records"][4]["timing"].pop("wall_ms"),
                d["records"][4]["timing"]["wall_ms_stats"].pop("median")),
     "records[4].timing.wall_ms_stats.median"),
    (lambda d: d["records"][5]["timing"]["wall_ms"].append("fast"), "records[5].timing.wall_ms"),
    (lambda d: d["records"][1].update(status="failed", error=None), "records[1].error"),
    (lambda d: d["records"][1].update(id=d["records"][0]["id"]), "records[1].id: duplicate"),
    (lambda d: d["records"][2].update(rays_per_second="many"), "records[2].rays_per_second"),
    (lambda d: d["records"][3].update(scene_ms="slow"), "records[3].scene_ms"),
])
def test_invalid_files_name_the_field(tmp_path, mutate, field):
    doc = fixture_doc()
    mutate(doc)
    with pytest.raises(raylab_results.ResultsError) as e:
        raylab_results.load(write_doc(tmp_path, doc))
    assert field in str(e.value)


def test_not_json_says_where(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"schema": "raylab-results",\n "records": [1, 2,,]}')
    with pytest.raises(raylab_results.ResultsError, match="line 2"):
        raylab_results.load(str(p))


def test_stats_computed_from_samples_when_absent(tmp_path):
    doc = fixture_doc()
    doc["records"][0]["timing"].pop("wall_ms_stats")
    doc["records"][0]["timing"]["wall_ms"] = [1.0, 2.0, 3.0, 10.0]
    r = raylab_results.load(write_doc(tmp_path, doc)).records[0]
    assert (r.wall.median, r.wall.mean, r.wall.min, r.wall.max) == (2.5, 4.0, 1.0, 10.0)


# ---------------------------------------------------------------------------------------------
# Formatting

@pytest.mark.parametrize("x, text", [(273460, "273,000"), (4.18, "4.18"), (0.0031234, "0.00312"),
                                     (12345, "12,300"), (999.96, "1,000"), (0, "0"),
                                     (-65.1234, "-65.1")])
def test_three_significant_digits(x, text):
    assert units.sig(x) == text


@pytest.mark.parametrize("ms, text", [(273460, "273 s"), (2550, "2.55 s"), (999.96, "1.00 s"),
                                      (9.0, "9.00 ms"), (0.9, "900 \u00b5s"),
                                      (1234567, "1,230 s")])
def test_times_carry_their_unit(ms, text):
    assert units.time(ms) == text


def test_relative_time_like_the_paper():
    assert units.relative(0.0) == "+0.00%"
    assert units.relative(-1e-7) == "+0.00%"
    assert units.relative(95420 / 273460 - 1) == "-65.11%"
    assert units.relative(0.5) == "+50.00%"


def test_metric_units():
    assert units.metric(18.19, "%") == "18.2%"
    assert units.metric(2.6201e9, "B/s") == "2.62 GB/s"
    assert units.metric(438.33e6, "B/s") == "438 MB/s"
    assert units.metric(1001, "") == "1,001"
    assert units.metric(3.21e7, "sector") == "32.1 M sectors"
    assert units.metric(48234496, "B") == "48.2 MB"


# ---------------------------------------------------------------------------------------------
# Tables

def test_table2_golden():
    res = load("table2.json")
    tl = tables.build_tables(res)
    check_golden("table2.md", tables.to_markdown(tl, "raylab report: paper-table2"))
    for t in tl:
        check_golden(f"table2/{t.key}.csv", tables.to_csv(t))
    check_golden("table2.tex", tables.to_latex(tl))


def test_sweeps_golden():
    res = load("sweeps.json")
    tl = tables.build_tables(res)
    check_golden("sweeps.md", tables.to_markdown(tl, "raylab report: sweeps"))
    for t in tl:
        if t.kind.startswith("sweep") or t.kind == "failed":
            check_golden(f"sweeps/{t.key}.csv", tables.to_csv(t))


def test_table2_values():
    res = load("table2.json")
    t2 = tables.build_tables(res)[0]
    assert t2.kind == "table2"
    by_variant = {row[0]: row for row in t2.rows}
    assert by_variant["cpu-baseline"][1] == "273 s"
    assert by_variant["cpu-baseline"][-1] == "+0.00%"
    assert by_variant["cpu-omp"][-1] == "-65.11%"
    assert by_variant["cuda-fixed"][-1] == "-99.07%"
    assert by_variant["cuda-shared"][-1] == "-95.34%"
    # Spread: min - max and standard deviation, in the same unit as the value.
    assert by_variant["cuda-fixed"][2].endswith(" s") and by_variant["cuda-fixed"][3].startswith(
        "\u00b1 ")
    # Raw numbers for CSV.
    row = next(d for d in t2.data if d["variant"] == "cuda-fixed")
    assert row["median_ms"] == pytest.approx(2550.0)
    assert row["relative_time_pct"] == pytest.approx((2550 / 273460 - 1) * 100, abs=1e-5)


def test_baseline_variant_can_be_chosen():
    res = load("table2.json")
    t2 = tables.build_tables(res, tables.Options(baseline_variant="cuda-baseline"))[0]
    by_variant = {row[0]: row for row in t2.rows}
    assert by_variant["cuda-baseline"][-1] == "+0.00%"
    assert by_variant["cuda-fixed"][-1] == units.relative(2550 / 4180 - 1) == "-39.00%"
    assert "vs cuda-baseline" in t2.columns[-1].header
    with pytest.raises(ValueError, match="no such variant"):
        tables.build_tables(res, tables.Options(baseline_variant="gpu-magic"))


def test_mean_and_kernel_time_options():
    res = load("table2.json")
    t2 = tables.build_tables(res, tables.Options(stat="mean", time="kernel"))[0]
    assert t2.columns[1].header == "Mean time"
    row = next(d for d in t2.data if d["variant"] == "cuda-fixed")
    rec = next(r for r in res.records if r.variant == "cuda-fixed")
    assert row["mean_ms"] == pytest.approx(rec.kernel.mean)
    assert "kernel time" in t2.caption


def test_table1_metrics_per_variant():
    res = load("table2.json")
    t1 = next(t for t in tables.build_tables(res) if t.kind == "table1")
    header = [c.header for c in t1.columns]
    assert header[:2] == ["Metric", "Description"]
    assert header[2:] == ["cpu-baseline", "cuda-baseline", "cuda-fixed", "cuda-shared"]
    rows = {r[0]: r for r in t1.rows}
    assert rows["gld_efficiency"][3:] == ["18.2%", "18.4%", "19.8%"]
    assert rows["gld_throughput"][3:] == ["2.62 GB/s", "4.10 GB/s", "438 MB/s"]
    assert rows["shared_load_throughput"][5] == "13.6 GB/s"
    assert rows["peak_rss_bytes"][2] == "48.2 MB"
    assert any("cpu-omp: no metrics (CPU variant)" in n for n in t1.notes)


def test_sweep_tables_and_failed_record():
    res = load("sweeps.json")
    tl = tables.build_tables(res)
    kinds = [t.kind for t in tl]
    assert {"sweep-spheres", "sweep-depth", "sweep-spp", "failed"} <= set(kinds)
    spheres = next(t for t in tl if t.kind == "sweep-spheres")
    variants = ["cpu-omp", "cuda-fixed", "cuda-iterative", "cuda-shared", "reference"]
    # Rows: the axis values; columns: the variants, for time, rays per second and error.
    assert [r[0] for r in spheres.rows] == ["100", "1,000", "10,000"]
    assert [c.header for c in spheres.columns] == ["Spheres"] + variants * 3
    assert [c.group for c in spheres.columns[1:]] == \
        ["Median time"] * 5 + ["Rays per second"] * 5 + ["RMSE vs converged"] * 5
    row = spheres.rows[2]  # 10,000 spheres: cuda-shared failed
    assert row[1 + variants.index("cuda-shared")] == "failed"
    assert row[1 + variants.index("cuda-fixed")] == "90.0 ms"
    assert row[6 + variants.index("cpu-omp")] == "444 k rays/s"
    assert any("shared memory" in n for n in spheres.notes)
    spp = next(t for t in tl if t.kind == "sweep-spp")
    assert all("rays/s" in c or c == "\u2013" for r in spp.rows for c in r[6:11])
    assert spp.rows[0][0] == "1"
    failed = next(t for t in tl if t.kind == "failed")
    assert len(failed.rows) == 1 and failed.rows[0][0] == "cuda-shared"


def test_sweep_table_csv_has_one_row_per_axis_value_and_raw_numbers():
    res = load("sweeps.json")
    t = next(t for t in tables.build_tables(res) if t.kind == "sweep-spheres")
    rows = list(csv.DictReader(io.StringIO(tables.to_csv(t))))
    assert [r["spheres"] for r in rows] == ["100", "1000", "10000"]
    assert float(rows[1]["cuda-fixed.median_ms"]) == pytest.approx(9.0)
    assert float(rows[1]["cuda-fixed.rays_per_second"]) == pytest.approx(362887000.0, rel=1e-6)
    assert rows[2]["cuda-shared.status"] == "failed" and rows[2]["cuda-shared.median_ms"] == ""
    assert float(rows[1]["cuda-iterative.rmse"]) == pytest.approx(0.0257148, rel=1e-5)


def test_sweep_table_in_every_format():
    res = load("sweeps.json")
    t = next(t for t in tables.build_tables(res) if t.kind == "sweep-spheres")
    md = tables.to_markdown([t])
    assert "| Spheres | Median time: cpu-omp |" in md and "| 10,000 |" in md
    tex = tables.to_latex([t])
    assert "\\multicolumn{5}{c}{Median time}" in tex and "\\cmidrule(lr){2-6}" in tex
    assert "\\multicolumn{5}{c}{Rays per second}" in tex
    page = tables.to_html(t)
    assert page.count('colspan="5"') == 3 and "<th class=\"group\"" in page


def test_a_full_grid_is_one_sweep_table_and_a_star_one_per_axis():
    grid = raylab_results.load(RUNNER)  # spheres {10, 40} x spp {1, 2}
    tl = tables.build_tables(grid)
    sweeps = [t for t in tl if t.kind.startswith("sweep")]
    assert [t.kind for t in sweeps] == ["sweep-spheres-spp"]
    assert [r[:2] for r in sweeps[0].rows] == [["10", "1"], ["10", "2"], ["40", "1"],
                                               ["40", "2"]]
    star = tables.build_tables(load("sweeps.json"))  # one axis at a time around a centre
    assert [t.kind for t in star if t.kind.startswith("sweep")] == \
        ["sweep-spheres", "sweep-depth", "sweep-spp"]


def test_summary_table_leads_with_time_noise_speedup_and_error():
    res = load("sweeps.json")
    summary = tables.summary_tables(res)
    assert [t.kind for t in summary] == ["summary"] * 3
    s = summary[0]  # the sphere sweep
    assert [c.group for c in s.columns[1:4]] == ["cpu-omp"] * 3
    assert [c.header for c in s.columns[1:4]] == ["Time", "\u00d7", "RMSE"]
    row = s.rows[1]  # 1,000 spheres
    assert row[0] == "1,000"
    assert row[1].startswith("800 ms \u00b1")  # the baseline: cpu-omp (no paper baseline here)
    assert row[2] == "1.00\u00d7"
    fixed = 1 + 3 * 1
    assert row[fixed + 1] == units.speedup(800 / 9.0) == "88.9\u00d7"
    d = s.data[1]
    assert d["fastest"] == "cuda-iterative" and d["cuda-fixed.speedup"] == pytest.approx(800 / 9)
    best_col = 1 + 3 * 2
    assert s.cell_classes[(1, best_col)] == "best"


def test_baseline_is_the_specs_then_the_papers():
    res = load("sweeps.json")
    assert tables.baseline_variant(res, tables.Options()) == "cpu-omp"  # first: no paper one
    res.header["experiment"]["spec"] = {"baseline": "cuda-fixed"}
    assert tables.baseline_variant(res, tables.Options()) == "cuda-fixed"
    assert tables.baseline_variant(res, tables.Options(baseline_variant="reference")) == \
        "reference"
    t2 = load("table2.json")
    t2.records.insert(0, t2.records.pop(2))  # cuda-baseline first: still the paper's cpu-baseline
    assert tables.baseline_variant(t2, tables.Options()) == "cpu-baseline"


def test_notes_shared_by_tables_are_said_once():
    res = raylab_results.load(RUNNER)
    tl = tables.build_tables(res)
    common = tables.shared_notes(tl)
    assert any("hardware counters unavailable" in n for n in common)
    md = tables.to_markdown(tl)
    for n in common:
        assert md.count(n) == 1


def test_latex_escapes():
    assert tables.latex_escape("50% of a_b & c\u2013d \u00b1 1") == \
        r"50\% of a\_b \& c--d $\pm$ 1"


# ---------------------------------------------------------------------------------------------
# Charts

@pytest.fixture(scope="module")
def sweep_charts(tmp_path_factory):
    out = tmp_path_factory.mktemp("charts")
    return charts.draw_charts(load("sweeps.json"), str(out)), out


def test_charts_have_the_right_series(sweep_charts):
    manifest, out = sweep_charts
    kinds = sorted(c["kind"] for c in manifest)
    assert kinds == ["speed-vs-error", "time-vs-depth", "time-vs-spheres", "time-vs-spp"]
    sph = next(c for c in manifest if c["kind"] == "time-vs-spheres")
    assert sph["xscale"] == "log" and sph["yscale"] == "log"
    series = {s["variant"]: s for s in sph["series"]}
    assert series["cuda-fixed"]["x"] == [100.0, 1000.0, 10000.0]
    assert series["cuda-fixed"]["slope"] == pytest.approx(1.0, abs=0.005)
    assert series["cpu-omp"]["slope"] == pytest.approx(0.95, abs=0.005)
    assert series["cuda-fixed"]["label"] == "cuda-fixed (slope 1.00)"
    assert series["cuda-shared"]["x"] == [100.0, 1000.0]  # the failed point is left out
    assert "paper-random" in sph["title"] and "NVIDIA H100 80GB HBM3" in sph["title"]
    assert "(ms)" in sph["ylabel"]
    depth = next(c for c in manifest if c["kind"] == "time-vs-depth")
    assert {s["variant"] for s in depth["series"]} >= {"cpu-omp", "cuda-fixed",
                                                        "cuda-iterative", "cuda-shared"}
    assert next(s for s in depth["series"] if s["variant"] == "cuda-fixed")["x"] == [1, 3, 5]
    with open(os.path.join(out, "charts.json")) as f:
        assert json.load(f) == json.loads(json.dumps(manifest))


def test_chart_files_are_png_and_svg_with_the_legend(sweep_charts):
    manifest, _ = sweep_charts
    for c in manifest:
        png = next(f for f in c["files"] if f.endswith(".png"))
        svg = next(f for f in c["files"] if f.endswith(".svg"))
        with open(png, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
        ET.parse(svg)  # well-formed
    sph = next(c for c in manifest if c["kind"] == "time-vs-spheres")
    with open(next(f for f in sph["files"] if f.endswith(".svg")), encoding="utf-8") as f:
        svg_text = f.read()
    assert "cuda-fixed (slope 1.00)" in svg_text  # text kept as text, editable for papers
    assert "Sphere count" in svg_text


def test_pareto_front_is_marked_and_correct(sweep_charts):
    manifest, _ = sweep_charts
    se = next(c for c in manifest if c["kind"] == "speed-vs-error")
    pts = [(t, e) for s in se["series"] for t, e in zip(s["x"], s["y"])]
    front = [(p["time_ms"], p["error"]) for p in se["pareto"]]
    assert front, "no Pareto front"
    for t, e in front:  # nothing is both faster and more accurate than a front point
        assert not any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in pts)
    for t, e in pts:  # every point off the front is dominated by one on it
        if (t, e) not in front:
            assert any(t2 <= t and e2 <= e for t2, e2 in front)
    assert min(pts)[0] == front[0][0]  # the fastest point is on the front
    assert {p["variant"] for p in se["pareto"]} == {"cuda-fixed", "cuda-iterative"}
    assert "RMSE" in se["ylabel"]


def test_pareto_front_function():
    pts = [(1, 5, "a"), (2, 3, "b"), (3, 4, "c"), (4, 1, "d"), (2, 6, "e")]
    assert [p[2] for p in charts.pareto_front(pts)] == ["a", "b", "d"]


def test_metric_bars(tmp_path):
    manifest = charts.draw_charts(load("table2.json"), str(tmp_path))
    m = next(c for c in manifest if c["kind"] == "metrics")
    gld = next(s for s in m["series"] if s["label"] == "gld_efficiency")
    assert gld["x"] == ["cuda-baseline", "cuda-fixed", "cuda-shared"]
    assert gld["y"] == [18.19, 18.4, 19.8]
    assert gld["unit"] == "%"


# ---------------------------------------------------------------------------------------------
# HTML and images

def test_pfm_reader_orientation_and_tone_map(tmp_path):
    import make_fixtures  # noqa: E402  (tests/python/data is not a package)

    p = str(tmp_path / "t.pfm")
    make_fixtures.write_pfm(p, 3, 2, lambda x, y: (x / 2, y, 0.5))
    img = html_report.read_pfm(p)
    assert img.shape == (2, 3, 3)
    assert img[0, 2, 0] == pytest.approx(1.0) and img[0, 0, 1] == 0.0  # row 0 is the top
    assert img[1, 0, 1] == pytest.approx(1.0)
    enc = html_report.srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0, 7.0, np.nan]))
    assert enc[0] == 0 and enc[3] == pytest.approx(1.0) and enc[4] == pytest.approx(1.0)
    assert enc[2] == pytest.approx(0.7353569830524495)
    assert enc[5] == 0


def test_bad_pfm_is_an_error(tmp_path):
    p = tmp_path / "bad.pfm"
    p.write_bytes(b"P6\n2 2\n255\n")
    with pytest.raises(html_report.ImageError):
        html_report.read_pfm(str(p))


def test_html_is_self_contained(tmp_path, sweep_charts):
    res = load("sweeps.json")
    tl = tables.build_tables(res, summaries=True)
    cl, chart_dir = sweep_charts  # drawn once for the module
    path = html_report.write_html(res, tl, cl, str(chart_dir / "report.html"))
    text = open(path, encoding="utf-8").read()
    others = [t for t in tl if t.kind != "summary"]
    assert text.count('<table class="summary"') == 3  # one per sweep
    assert text.count('<table class="results"') == len(others)
    assert text.count('<img class="chart"') == len(cl)  # every chart once
    assert "NVIDIA H100 80GB HBM3" in text and "7eab528c0ffe" in text and "gpu-node-07" in text
    assert text.count("error heat map") == 3  # cpu-omp, cuda-fixed, cuda-iterative vs reference
    assert "src=\"http" not in text and "href=\"http" not in text and "<script" not in text
    assert "<link" not in text
    # The summary comes first, the details last; per point tables are folded.
    assert text.index('id="summary"') < text.index('id="anomalies"') < \
        text.index('id="gallery"') < text.index('id="details"')
    assert '<details id="sweep-tables">' in text and '<details id="run">' in text
    from test_source_report import parse_html  # balanced tags, unique ids
    parse_html(path)


def test_html_summary_says_which_variant_how_fast_how_accurate(tmp_path):
    res = load("sweeps.json")
    path = html_report.write_html(res, tables.build_tables(res, summaries=True), [],
                                  str(tmp_path / "report.html"))
    text = open(path, encoding="utf-8").read()
    first = text[text.index('id="summary-1"'):text.index('id="summary-2"')]
    assert "Fastest: <b>cuda-iterative</b>" in first
    assert "faster than cpu-omp" in first
    assert "RMSE vs converged" in first


def test_anomalies_list_failed_noisy_and_throttled():
    res = load("sweeps.json")
    items = html_report.anomalies(res, tables.Options())
    kinds = [k for k, _ in items]
    assert kinds.count("failed") == 1
    failed = next(t for k, t in items if k == "failed")
    assert "cuda-shared" in failed and "10,000 spheres" in failed and "shared memory" in failed
    res.environment["clocks"] = {"start": {"sm_mhz": 1980}, "end": {"sm_mhz": 1500},
                                 "throttled": True}
    rec = next(r for r in res.records if r.ok)
    rec.raw["timing"]["wall_ms_stats"]["rel_noise"] = 0.3  # what the runner measured
    rec.raw["timing"]["stop_reason"] = "max runs reached"
    also = next(r for r in res.records if r.ok and r is not rec)
    also.raw["timing"]["wall_ms_stats"]["rel_noise"] = 0.3  # but it reached the target: fine
    items = html_report.anomalies(res, tables.Options(), flip_note="FLIP is missing")
    kinds = [k for k, _ in items]
    assert "throttled" in kinds and "noisy" in kinds and "FLIP missing" in kinds
    noisy = next(t for k, t in items if k == "noisy")
    assert rec.variant in noisy and "\u00b130% (max runs reached)" in noisy
    assert noisy.count("\u00b130%") == 1


def test_anomalies_name_metrics_past_the_budget_of_a_baseline(tmp_path):
    base = fixture_doc()
    cur = fixture_doc()
    rec = next(r for r in cur["records"] if r["params"]["variant"] == "cuda-fixed")
    rec["metrics"]["values"]["gld_efficiency"]["value"] -= 10
    bpath, cpath = write_doc(tmp_path, base, "base.json"), write_doc(tmp_path, cur, "cur.json")
    out = tmp_path / "o"
    p = run_report([cpath, "-o", str(out), "--format", "md,html", "--no-charts",
                    "--against", bpath])
    assert p.returncode == 0, p.stderr
    md = (out / "tables.md").read_text(encoding="utf-8")
    assert "**regression**: cuda-fixed" in md and "gld_efficiency" in md
    assert "regression</span>: cuda-fixed" in (out / "report.html").read_text(encoding="utf-8")


def test_auto_baseline_is_the_last_measured_of_the_same_experiment_and_gpu(tmp_path):
    import report
    folder = tmp_path / "baselines"
    folder.mkdir()
    doc = fixture_doc()
    cur_path = write_doc(tmp_path, doc, "cur.json")
    # Named so that the older sorts first by name and the newer last: the date decides.
    for name, date in (("exp-gpu-0aaaaaa.json", "2026-12-22T06:00:00Z"),
                       ("exp-gpu-fbbbbbb.json", "2026-12-22T12:00:00Z"),
                       ("exp-gpu-7cccccc.json", "2026-12-21T23:00:00Z")):
        d = fixture_doc()
        d["environment"]["date"] = date
        (folder / name).write_text(json.dumps(d))
    other = fixture_doc()
    other["experiment"]["name"] = "another-experiment"
    other["environment"]["date"] = "2027-01-01T00:00:00Z"
    (folder / "another-gpu-9dddddd.json").write_text(json.dumps(other))
    res = raylab_results.load(cur_path)
    assert os.path.basename(report.find_baseline(res, str(folder))) == "exp-gpu-fbbbbbb.json"
    (folder / "exp-gpu-fbbbbbb.json").unlink()
    assert os.path.basename(report.find_baseline(res, str(folder))) == "exp-gpu-0aaaaaa.json"


def test_html_without_reference_or_image_says_so(tmp_path):
    doc = fixture_doc("sweeps.json")
    doc["records"] = [r for r in doc["records"] if r["params"]["variant"] != "reference"]
    rec = next(r for r in doc["records"] if r.get("image"))
    rec["image"] = "images/missing.pfm"
    path = tmp_path / "sweeps.json"
    path.write_text(json.dumps(doc))
    shutil.copytree(os.path.join(DATA, "images"), tmp_path / "images")
    res = raylab_results.load(str(path))
    out = html_report.write_html(res, tables.build_tables(res), [], str(tmp_path / "r.html"))
    text = open(out, encoding="utf-8").read()
    assert "cannot read images/missing.pfm" in text
    assert "no reference image kept" in text


# ---------------------------------------------------------------------------------------------
# The report command (Python entry point, and the raylab binary when RAYLAB_BIN is set)

def run_report(args, **kw):
    return subprocess.run([PYTHON, os.path.join(REPORTS, "report.py")] + args,
                          capture_output=True, text=True, timeout=300, **kw)


def test_report_py_writes_everything(tmp_path):
    out = tmp_path / "out"
    p = run_report([os.path.join(DATA, "table2.json"), "-o", str(out), "--against", "none"])
    assert p.returncode == 0, p.stderr
    for f in ("tables.md", "tables.tex", "report.html", "charts/charts.json", "csv/summary.csv",
              "csv/table2.csv", "csv/table1.csv", "charts/metrics.png", "charts/metrics.svg"):
        assert (out / f).is_file(), f
    check_golden("table2-report.md", (out / "tables.md").read_text(encoding="utf-8"))


def test_report_py_default_output_dir(tmp_path):
    shutil.copy(os.path.join(DATA, "table2.json"), tmp_path / "run.json")
    p = run_report([str(tmp_path / "run.json"), "--format", "md", "--no-charts"])
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "run-report" / "tables.md").is_file()
    assert not (tmp_path / "run-report" / "report.html").exists()


def test_report_py_per_point_adds_the_table2_of_swept_points(tmp_path):
    sweeps = os.path.join(DATA, "sweeps.json")
    for extra, expected in (([], 0), (["--per-point"], 8)):
        out = tmp_path / ("per-point" if extra else "default")
        p = run_report([sweeps, "-o", str(out), "--format", "md", "--no-charts",
                        "--against", "none"] + extra)
        assert p.returncode == 0, p.stderr
        text = (out / "tables.md").read_text(encoding="utf-8")
        assert text.count("## Table 2:") == expected
        assert text.count("## Sweep:") == 3


@pytest.mark.parametrize("args", [["--format", "md,pdf"], ["--baseline-variant", "nope"]])
def test_report_py_bad_options_exit_2(tmp_path, args):
    p = run_report([os.path.join(DATA, "table2.json"), "-o", str(tmp_path)] + args)
    assert p.returncode == 2
    assert "error" in p.stderr


def test_report_py_bad_file_exit_2(tmp_path):
    doc = fixture_doc()
    del doc["records"][0]["params"]
    p = run_report([write_doc(tmp_path, doc), "-o", str(tmp_path / "o")])
    assert p.returncode == 2
    assert "records[0].params" in p.stderr
    p = run_report([str(tmp_path / "missing.json")])
    assert p.returncode == 2 and "cannot read" in p.stderr


RAYLAB_BIN = os.environ.get("RAYLAB_BIN")
needs_bin = pytest.mark.skipif(not RAYLAB_BIN, reason="RAYLAB_BIN is not set (path to the "
                                                      "built raylab binary)")


@needs_bin
def test_raylab_report_help():
    p = subprocess.run([RAYLAB_BIN, "report", "--help"], capture_output=True, text=True)
    assert p.returncode == 0
    for opt in ("--format", "--output-dir", "--baseline-variant", "--against", "--no-flip",
                "--error-metric", "results"):
        assert opt in p.stdout


@needs_bin
def test_raylab_report_runs_the_script(tmp_path):
    out = tmp_path / "o"
    p = subprocess.run([RAYLAB_BIN, "report", os.path.join(DATA, "table2.json"), "-o", str(out),
                        "--format", "md,csv", "--no-charts", "--against", "none"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    check_golden("table2-report.md", (out / "tables.md").read_text(encoding="utf-8"))
    assert (out / "csv" / "table2.csv").is_file()


@needs_bin
def test_raylab_python_names_the_interpreter(tmp_path):
    # An interpreter that only says who it is and what it was asked to run.
    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\necho \"fake python: $1\"\n")
    fake.chmod(0o755)
    p = subprocess.run([RAYLAB_BIN, "report", os.path.join(DATA, "table2.json"), "-o",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RAYLAB_PYTHON": str(fake)})
    assert p.returncode == 0, p.stderr
    assert "fake python: " in p.stdout and p.stdout.strip().endswith("reports/report.py")
    p = subprocess.run([RAYLAB_BIN, "report", os.path.join(DATA, "table2.json"), "-o",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RAYLAB_PYTHON": str(tmp_path / "missing")})
    assert p.returncode != 0 and f"cannot run {tmp_path / 'missing'}" in p.stderr


@needs_bin
def test_raylab_report_passes_per_point_on(tmp_path):
    out = tmp_path / "o"
    p = subprocess.run([RAYLAB_BIN, "report", os.path.join(DATA, "sweeps.json"), "-o", str(out),
                        "--format", "md", "--no-charts", "--per-point"], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert (out / "tables.md").read_text(encoding="utf-8").count("## Table 2:") == 8


@needs_bin
@pytest.mark.parametrize("args", [["--format", "pdf"], ["--stat", "mode"], []])
def test_raylab_report_usage_errors_exit_2(tmp_path, args):
    target = [os.path.join(DATA, "table2.json")] if args else []
    p = subprocess.run([RAYLAB_BIN, "report"] + target + args + ["-o", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2


@needs_bin
def test_raylab_report_invalid_file_exit_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    p = subprocess.run([RAYLAB_BIN, "report", str(bad), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "schema" in p.stderr


# ---------------------------------------------------------------------------------------------
# A file written by `raylab run` itself (CPU variants, 16x9; data/runner/, see its README)

RUNNER = os.path.join(DATA, "runner", "runner-cpu.json")


def test_runner_output_reads_and_reports(tmp_path):
    res = raylab_results.load(RUNNER)
    assert len(res.records) == 8 and all(r.ok for r in res.records)
    assert all(r.kernel is None for r in res.records)  # "kernel_ms": [] on the CPU
    kinds = {t.kind for t in tables.build_tables(res)}
    # Every point is covered by a sweep table, so no Table 2 unless asked for per point.
    assert {"table1", "sweep-spheres-spp"} <= kinds and "table2" not in kinds
    per_point = tables.build_tables(res, tables.Options(per_point=True))
    assert sum(t.kind == "table2" for t in per_point) == 4
    t1 = next(t for t in tables.build_tables(res) if t.kind == "table1")
    assert "cpu_time_ms" in [r[0] for r in t1.rows]
    runner = tmp_path / "runner"
    shutil.copytree(os.path.dirname(RUNNER), runner)  # the FLIP sidecar goes beside it
    p = run_report([str(runner / "runner-cpu.json"), "-o", str(tmp_path / "o"), "--format",
                    "html,md"])
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "o" / "report.html").read_text(encoding="utf-8")
    # The records carry no reference variant: the maps use the runner's converged reference.
    assert text.count("error heat map") == 8
    assert "reference, 8 spp, converged" in text


def test_jsonl_errors_name_the_line(tmp_path):
    lines = open(os.path.join(DATA, "table2.json.jsonl")).read().splitlines()
    rec = json.loads(lines[3])
    del rec["params"]
    lines[3] = json.dumps(rec)
    p = tmp_path / "r.json.jsonl"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(raylab_results.ResultsError, match=r"line 4 \(records\[2\]\)\.params"):
        raylab_results.load(str(p))


def test_unfinished_run_reads_the_jsonl(tmp_path):
    shutil.copy(os.path.join(DATA, "table2.json.jsonl"), tmp_path / "run.json.jsonl")
    res = raylab_results.load(str(tmp_path / "run.json"))
    assert len(res.records) == 6
    assert "unfinished run" in res.warnings[0]


def test_roofline_table_from_the_roofline_metrics(tmp_path):
    doc = json.load(open(os.path.join(DATA, "table2.json")))
    rec = next(r for r in doc["records"] if r["params"]["variant"] == "cuda-fixed")
    rays = rec["rays"]
    values = {"inst_executed": (400.0 * rays, "count"), "l1_bytes": (800.0 * rays, "bytes"),
              "l2_bytes": (200.0 * rays, "bytes"), "dram_bytes": (2.5 * rays, "bytes"),
              "issue_slots_used": (41.5, "%"), "l2_pct_of_peak": (63.0, "%"),
              "dram_pct_of_peak": (0.4, "%")}
    for name, (v, unit) in values.items():
        rec["metrics"]["values"][name] = {"value": v, "unit": unit, "source": []}
    path = tmp_path / "roofline.json"
    path.write_text(json.dumps(doc))
    res = raylab_results.load(str(path))
    roof = [t for t in tables.build_tables(res) if t.kind == "roofline"]
    assert len(roof) == 1, "only cuda-fixed has the roofline metrics"
    (row,) = roof[0].data
    fixed = next(r for r in res.records if r.variant == "cuda-fixed")
    assert row["variant"] == "cuda-fixed"
    assert row["rays_per_second"] == pytest.approx(rays / (fixed.kernel.median * 1e-3))
    assert row["warp_instructions_per_ray"] == pytest.approx(400)
    assert row["l2_bytes_per_ray"] == pytest.approx(200)
    assert row["dram_bytes_per_ray"] == pytest.approx(2.5)
    assert (row["nearest_limit"], row["nearest_limit_pct"]) == ("L2 bandwidth", 63.0)
    assert roof[0].rows[0][-1] == "L2 bandwidth (63.0%)"
    # A record without them (the fixture as it is) has no roofline table.
    assert not [t for t in tables.build_tables(load("table2.json")) if t.kind == "roofline"]


def test_html_summary_gives_the_fastest_variants_own_error_where_all_agree(tmp_path):
    # The demo's first screen on an H100 (73a4e0a) said every variant had the same FLIP but not
    # what it was: the fastest variant's own error (the range over the points) is in the verdict.
    res = load("sweeps.json")
    table = next(t for t in tables.build_tables(res, summaries=True) if t.kind == "summary")
    variants = list(dict.fromkeys(c.group for c in table.columns if c.group))
    choice = tables.error_choice(table.records)
    metric = choice[1]
    for d in table.data:  # make every variant's error equal at each point
        vals = [d[f"{v}.{metric}"] for v in variants if d.get(f"{v}.{metric}") is not None]
        for v in variants:
            if d.get(f"{v}.{metric}") is not None:
                d[f"{v}.{metric}"] = vals[0]
    text = html_report.verdict(table, "cpu-omp", choice)
    best = text.split("<b>")[1].split("</b>")[0]
    own = [d[f"{best}.{metric}"] for d in table.data if d.get(f"{best}.{metric}") is not None]
    assert f"Error of {best}" in text and "the same for every variant" in text
    lo = html_report.units.sig(min(own))
    assert f"<b>{lo}" in text


def test_the_header_says_how_the_frames_were_timed():
    res = load("sweeps.json")
    spec = res.header.setdefault("experiment", {}).setdefault("spec", {})
    spec["repetitions"] = {"warmup_runs": 2, "min_runs": 5, "max_runs": 50, "min_time_s": 1,
                           "target_rel_noise": 0.02, "max_time_s": 30}
    rows = dict(html_report._header_rows(res))
    assert rows["Timing"] == ("2 warm-up, then 5 to 50 runs a point until the noise is at most "
                              "2% (at least 1 s measured, at most 30 s); one point after another")
    spec["repetitions"]["interleave"] = True
    assert dict(html_report._header_rows(res))["Timing"].endswith(
        "the variants of each setting took their frames in turns")
    spec["repetitions"] = 10
    assert dict(html_report._header_rows(res))["Timing"].startswith("1 warm-up, then 10 runs")
