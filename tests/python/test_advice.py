"""raylab advise end to end (docs/advisor.md): the command on recorded profiles, its JSON
(docs/results-schema.md, "Advice schema"), its clean failures, the pair check with measured
times, and the findings in the reports (each kernel's source page, the anomalies).

The advice comes from the C++ advisor itself (`raylab advise --json`), put into a copy of the
source-report fixture the way the collector puts it into every profile (`advice`), so the
report is tested on what the binary writes, not on a hand-made imitation.
"""

import contextlib
import copy
import io
import json
import os
import re
import subprocess

import pytest

from conftest import DATA

import report  # noqa: E402
import source_report  # noqa: E402

RAYLAB = os.environ.get("RAYLAB_BIN")
SOURCE = os.path.join(DATA, "source")
PROFILE = os.path.join(SOURCE, "profile-fixture.json")

needs_binary = pytest.mark.skipif(not RAYLAB, reason="RAYLAB_BIN is not set")


def raylab(*args, timeout=120):
    return subprocess.run([RAYLAB, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def with_launch(doc):
    """The fixture with a launch record per kernel (10 x 10 blocks of 64 threads, occupancy
    limited by registers), as the collector records it, so the launch causes can fire."""
    doc = copy.deepcopy(doc)
    for k in doc["kernels"]:
        k["launch"] = {"grid": [10, 10, 1], "block": [64, 1, 1], "threads_per_block": 64,
                       "dynamic_shared_bytes": 0, "launches": 1, "shapes_varied": False,
                       "registers_per_thread": 128, "local_bytes_per_thread": 0,
                       "static_shared_bytes": 0, "max_threads_per_block": 1024,
                       "occupancy": {"active_blocks": 8, "active_warps": 16, "occupancy": 0.25,
                                     "limiter": "registers", "occupancy_without_limiter": 1.0,
                                     "blocks_by": {"warps": 32, "registers": 8,
                                                   "shared_memory": 228, "blocks": 32}},
                       "cuda_active_blocks": 8}
    return doc


@pytest.fixture(scope="module")
def advised(tmp_path_factory):
    """(the profile with its `advice`, the advice document) from the binary."""
    if not RAYLAB:
        pytest.skip("RAYLAB_BIN is not set")
    tmp = tmp_path_factory.mktemp("advice")
    prof = with_launch(load(PROFILE))
    (tmp / "profile.json").write_text(json.dumps(prof))
    p = raylab("advise", tmp / "profile.json", "--top", 5, "--json", tmp / "advice.json")
    assert p.returncode == 0, p.stderr
    advice = load(tmp / "advice.json")
    prof["advice"] = [{k: v for k, v in kernel.items() if k != "launch"}
                      for kernel in advice["kernels"]]
    (tmp / "profile.json").write_text(json.dumps(prof))
    return tmp, prof, advice, p.stdout


# ---------------------------------------------------------------------------------------------
# The command

@needs_binary
def test_advice_json_follows_the_schema(advised):
    _, prof, advice, _ = advised
    assert advice["schema"] == "raylab-advice" and advice["schema_version"] == 1
    assert advice["variant"] == prof["variant"]
    assert [k["name"] for k in advice["kernels"]] == [k["name"] for k in prof["kernels"]]
    found = [f for k in advice["kernels"] for f in k["findings"]]
    assert found, "the fixture shows divergence, uncoalesced lines and an occupancy limit"
    causes = {c["cause"] for c in found}
    assert "occupancy-limit" in causes  # the launch record's register limit
    for k in advice["kernels"]:
        gains = [f["estimate"]["gain"] for f in k["findings"]]
        assert gains == sorted(gains, reverse=True)  # ranked by the allocated estimate
        assert [f["rank"] for f in k["findings"]] == list(range(1, len(gains) + 1))
        assert sum(gains) <= 1 + 1e-9  # a sample is claimed once
        assert len(k["findings"]) <= 5 and k["findings_total"] >= len(k["findings"])
        for f in k["findings"]:
            assert f["advice"] and f["estimate"]["model"] and f["title"]
            assert f["estimate"]["standalone_gain"] >= f["estimate"]["gain"] - 1e-12
            lines = {(ln["file"], ln["line"]) for ln in
                     next(pk for pk in prof["kernels"] if pk["name"] == k["name"])["lines"]}
            for ln in f["lines"]:
                assert (ln["file"], ln["line"]) in lines


@needs_binary
def test_the_terminal_table_leads_with_the_top_finding(advised):
    _, _, advice, stdout = advised
    first = advice["kernels"][0]["findings"][0]
    rows = [ln for ln in stdout.splitlines() if re.match(r"\s+1\s", ln)]
    assert rows and first["title"] in rows[0]
    assert first["advice"] in stdout


@needs_binary
def test_a_uncoalesced_finding_names_its_line_and_estimate(advised):
    _, prof, advice, _ = advised
    for k, pk in zip(advice["kernels"], prof["kernels"]):
        for f in k["findings"]:
            if f["cause"] != "uncoalesced-global":
                continue
            ln = next(x for x in pk["lines"] if x["line"] == f["lines"][0]["line"]
                      and x["file"] == f["lines"][0]["file"])
            c = ln["counters"]
            rho = c["smsp__sass_sectors_mem_global"] / c["smsp__sass_sectors_mem_global_ideal"]
            assert rho >= 1.25
            claim = (1 - 1 / rho) * (ln["stalls"].get("long_scoreboard", 0) +
                                     ln["stalls"].get("lg_throttle", 0))
            total = pk["totals"]["samples"]
            assert f["estimate"]["standalone_gain"] == pytest.approx(claim / total, rel=1e-9)
            return
    pytest.skip("the fixture has no uncoalesced line over 1% of its kernel's sectors")


@needs_binary
@pytest.mark.parametrize("args, code, words", [
    (["advise", os.path.join(DATA, "table2.json")], 2, ["table2.json", "not a raylab source profile"]),
    (["advise", "--scene", "scenes/paper-benchmark.json", "--variant", "cpu-bvh"], 2,
     ["cpu-bvh", "runs on the CPU"]),
    (["advise", "--scene", "scenes/paper-benchmark.json", "--variant", "cuda-nope"], 2,
     ["cuda-nope"]),
    (["advise", PROFILE, "--times", os.path.join(DATA, "table2.json")], 2, ["--fixed-by"]),
    (["advise", PROFILE, "--variant", "cuda-fixed"], 2, ["recorded profile"]),
    (["advise"], 2, ["PROFILE.json", "--scene"]),
])
def test_bad_usage_and_input_exit_2_in_one_line(args, code, words):
    p = raylab(*args)
    assert p.returncode == code, p.stderr
    assert p.stderr.count("\n") == 1, p.stderr
    for w in words:
        assert w in p.stderr, p.stderr


@needs_binary
def test_no_gpu_is_a_clean_failure():
    p = raylab("advise", "--scene", "scenes/paper-benchmark.json", "--variant", "cuda-fixed",
               "--width", 64, "--height", 36)
    if p.returncode == 0:
        pytest.skip("a GPU is present")
    assert p.returncode == 1 and "needs a GPU" in p.stderr and p.stderr.count("\n") == 1, \
        p.stderr


@needs_binary
def test_malformed_and_kernel_without_lines_name_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "raylab-source-profile", "schema_version": 1, "kernels": [')
    p = raylab("advise", bad)
    assert p.returncode == 2 and str(bad) in p.stderr and "not valid JSON" in p.stderr
    doc = load(PROFILE)
    doc["kernels"][0]["has_line_info"] = False
    nolines = tmp_path / "nolines.json"
    nolines.write_text(json.dumps(doc))
    p = raylab("advise", nolines)
    assert p.returncode == 2 and "-lineinfo" in p.stderr and str(nolines) in p.stderr
    doc = load(PROFILE)
    doc["kernels"][1]["lines"][0]["counters"] = "many"
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps(doc))
    p = raylab("advise", broken)
    assert p.returncode == 2 and str(broken) in p.stderr and "counters" in p.stderr


@needs_binary
def test_fixed_by_names_the_fixed_cause_and_sets_the_measured_gain_beside(tmp_path, advised):
    tmp, prof, advice, _ = advised
    top = advice["kernels"][0]["findings"][0]
    # The "fix": the first kernel with the register limit lifted (occupancy 1.0), same lines.
    after = with_launch(load(PROFILE))
    after["variant"] = "cuda-after"
    for k in after["kernels"]:
        k["launch"]["occupancy"].update(occupancy=1.0, limiter="warps", active_blocks=32,
                                        active_warps=64)
    (tmp_path / "after.json").write_text(json.dumps(after))
    results = load(os.path.join(DATA, "table2.json"))
    recs = []
    for variant, ms in ((prof["variant"], 10.0), ("cuda-after", 8.0)):
        r = copy.deepcopy(next(r for r in results["records"] if r["status"] == "ok"))
        r["params"]["variant"] = variant
        r["timing"]["kernel_ms_stats"] = {"median": ms}
        recs.append(r)
    results["records"] = recs
    (tmp_path / "times.json").write_text(json.dumps(results))
    p = raylab("advise", tmp / "profile.json", "--fixed-by", tmp_path / "after.json", "--times",
               tmp_path / "times.json", "--json", tmp_path / "pair.json")
    assert p.returncode == 0, p.stderr
    pair = load(tmp_path / "pair.json")["pair"]
    assert [f["cause"] for f in pair["fixed"]] == ["occupancy-limit"]
    assert pair["measured_gain"] == pytest.approx(0.2)
    assert pair["before_ms"] == 10.0 and pair["after_ms"] == 8.0
    # The occupancy changed, so the occupancy model predicts its part (the finding's bound is
    # not added in as well): the latency samples scale with occupancy before / after.
    occ = pair["occupancy_change"]
    assert occ["after"] == 1.0 and occ["before"] < 1.0
    assert occ["gain"] == pytest.approx(occ["latency_share"] * (1 - occ["before"] / occ["after"]))
    assert pair["fixed_gain"] == pytest.approx(0.0)
    assert pair["predicted_gain"] == pytest.approx(
        1 - (1 - occ["gain"]) / (1 - pair["introduced_cost"]))
    assert pair["estimate_over_measured"] == pytest.approx(pair["predicted_gain"] / 0.2)
    assert "measured 20.0%" in p.stdout and top["title"] in p.stdout
    # A results file without the second variant is bad input naming it.
    results["records"] = recs[:1]
    (tmp_path / "one.json").write_text(json.dumps(results))
    p = raylab("advise", tmp / "profile.json", "--fixed-by", tmp_path / "after.json", "--times",
               tmp_path / "one.json")
    assert p.returncode == 2 and "cuda-after" in p.stderr


@needs_binary
def test_times_after_takes_a_knob_runs_time_of_the_same_variant(tmp_path, advised):
    # A change tried as a knob (RAYLAB_BVH_MIN_BLOCKS=6) is the same variant in a second
    # results file: --times-after gives the after kernel's time from it.
    tmp, prof, _, _ = advised
    after = with_launch(load(PROFILE))
    (tmp_path / "after.json").write_text(json.dumps(after))
    results = load(os.path.join(DATA, "table2.json"))
    rec = copy.deepcopy(next(r for r in results["records"] if r["status"] == "ok"))
    rec["params"]["variant"] = prof["variant"]
    for name, ms in (("before", 10.0), ("knob", 7.5)):
        rec["timing"]["kernel_ms_stats"] = {"median": ms}
        (tmp_path / f"{name}.json").write_text(json.dumps({**results, "records": [rec]}))
    p = raylab("advise", tmp / "profile.json", "--fixed-by", tmp_path / "after.json", "--times",
               tmp_path / "before.json", "--times-after", tmp_path / "knob.json", "--json",
               tmp_path / "pair.json")
    assert p.returncode == 0, p.stderr
    pair = load(tmp_path / "pair.json")["pair"]
    assert pair["before_ms"] == 10.0 and pair["after_ms"] == 7.5
    assert pair["measured_gain"] == pytest.approx(0.25)
    p = raylab("advise", tmp / "profile.json", "--times-after", tmp_path / "knob.json")
    assert p.returncode == 2 and "--times-after needs --times" in p.stderr


# ---------------------------------------------------------------------------------------------
# The reports

def page_of(out, prof, kernel):
    slug = source_report.kernel_slugs(
        source_report.load_profile(str(out / "profile.json")).kernels)[kernel]
    return (out / "pages" / f"{slug}.source.html").read_text()


@needs_binary
def test_each_kernel_page_leads_with_its_findings_linked_to_their_lines(advised):
    tmp, prof, advice, _ = advised
    assert source_report.run([str(tmp / "profile.json"), "-o", str(tmp / "pages"),
                              "--no-charts"]) == 0
    for i, k in enumerate(advice["kernels"]):
        page = page_of(tmp, prof, i)
        assert page.index('<section class="findings">') < page.index('<table class="source">')
        rows = re.findall(r'<tr class="finding" data-cause="([^"]+)" data-rank="(\d+)" '
                          r'data-gain="([^"]*)"', page)
        assert [(c, int(r)) for c, r, _ in rows] == \
            [(f["cause"], f["rank"]) for f in k["findings"]]
        for (_, _, gain), f in zip(rows, k["findings"]):
            assert float(gain) == pytest.approx(f["estimate"]["gain"], rel=1e-3)
        ids = set(re.findall(r'<tr class="line" id="([^"]+)"', page))
        section = page.split('<section class="findings">')[1].split("</section>")[0]
        targets = re.findall(r'<a href="#([^"]+)"', section)
        with_lines = [f for f in k["findings"] if f["lines"]]
        assert set(targets) <= ids and (targets or not with_lines)
        bound = [f for f in k["findings"] if f["estimate"]["bound"]]
        if bound:
            assert "\u2264 " in page


def test_a_profile_without_advice_says_how_to_get_it(tmp_path):
    assert source_report.run([PROFILE, "-o", str(tmp_path), "--no-charts"]) == 0
    page = next(tmp_path.glob("*.source.html")).read_text()
    assert "raylab advise PROFILE.json" in page


def test_an_advice_error_is_shown_and_the_page_still_written(tmp_path):
    doc = load(PROFILE)
    doc["advice"] = {"error": "kernel render_x: field 'lines' has the wrong type"}
    (tmp_path / "p.json").write_text(json.dumps(doc))
    assert source_report.run([str(tmp_path / "p.json"), "-o", str(tmp_path / "o"),
                              "--no-charts"]) == 0
    page = next((tmp_path / "o").glob("*.source.html")).read_text()
    assert "The advisor failed on this profile" in page and "render_x" in page


@pytest.mark.parametrize("mutate, field", [
    (lambda a: a[0].pop("findings"), "advice[0].findings"),
    (lambda a: a[0]["findings"][0].update(rank="first"), "advice[0].findings[0].rank"),
    (lambda a: a[0]["findings"][0]["estimate"].pop("bound"), "advice[0].findings[0].estimate.bound"),
    (lambda a: a[0]["findings"][0]["lines"][0].update(line=0), "advice[0].findings[0].lines[0].line"),
])
def test_malformed_advice_exits_2_naming_the_field(tmp_path, capsys, mutate, field):
    doc = load(PROFILE)
    doc["advice"] = [{"name": doc["kernels"][0]["name"], "function": doc["kernels"][0]["function"],
                      "findings": [{"rank": 1, "cause": "divergent-branches",
                                    "title": "divergent branches",
                                    "lines": [{"file": "a.h", "line": 3, "code": None,
                                               "samples": 1}],
                                    "estimate": {"gain": 0.1, "standalone_gain": 0.1,
                                                 "bound": True, "model": "m"},
                                    "advice": "do", "evidence": {}}]}]
    mutate(doc["advice"])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    assert source_report.run([str(path), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and field in err, err


@needs_binary
def test_the_reports_anomalies_name_the_top_finding(tmp_path, advised):
    _, prof, advice, _ = advised
    results = load(os.path.join(DATA, "table2.json"))
    rec = next(r for r in results["records"] if r["params"]["variant"] == "cuda-fixed")
    rec.pop("metrics", None)
    small = copy.deepcopy(prof)
    keep = min(range(len(small["kernels"])), key=lambda i: len(small["kernels"][i]["lines"]))
    small["kernels"] = [small["kernels"][keep]]
    small["advice"] = [small["advice"][keep]]
    (tmp_path / "run.source").mkdir()
    (tmp_path / "run.source" / "p.json").write_text(json.dumps(small))
    rec["source_profile"] = "run.source/p.json"
    results["records"] = [rec]
    (tmp_path / "run.json").write_text(json.dumps(results))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert report.run([str(tmp_path / "run.json"), "-o", str(tmp_path / "out"), "--format",
                           "html,md", "--no-charts"]) == 0
    top = small["advice"][0]["findings"][0]
    html = (tmp_path / "out" / "report.html").read_text()
    anomalies = html.split('id="anomalies"')[1].split("</section>")[0]
    assert "finding" in anomalies and top["title"] in anomalies
    md = (tmp_path / "out" / "tables.md").read_text()
    assert f"#1: {top['title']}" in md
