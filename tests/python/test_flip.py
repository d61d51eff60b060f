"""FLIP: NVIDIA's flip-evaluator as the reports use it (reports/flip_errors.py), the sidecar
RESULTS.flip.json, how the readers merge it into the records' error objects, and the report
without the package.

Known results: FLIP's colour error is normalised by the HyAB distance between pure green and
pure blue (the largest of any two colours), so LDR-FLIP of a green image against a blue one is
exactly 1; identical images give 0. The package's own example pair (images/reference.png and
test.png of the FLIP repository; mean 0.159691 in its src/tests/test.py) is not shipped in the
wheel or the sdist: set RAYLAB_FLIP_EXAMPLES=DIR (a folder with both) to check it too.
"""

import json
import os
import shutil

import numpy as np
import pytest

from conftest import DATA

import flip_errors  # noqa: E402
import images  # noqa: E402
import raylab_results  # noqa: E402

needs_flip = pytest.mark.skipif(flip_errors.flip_module() is None,
                                reason="flip-evaluator is not installed (scripts/install-deps.sh "
                                       "puts it in .venv)")
RUNNER_DIR = os.path.join(DATA, "runner")


def uniform(rgb, size=64):
    img = np.zeros((size, size, 3), np.float32)
    img[...] = rgb
    return img


@needs_flip
def test_green_against_blue_is_flips_maximum_and_identical_images_zero():
    flip = flip_errors.flip_module()
    _, mean, _ = flip.evaluate(uniform((0, 1, 0)), uniform((0, 0, 1)), "LDR")
    assert mean == pytest.approx(1.0, abs=1e-6)
    emap, mean, _ = flip.evaluate(uniform((0, 1, 0)), uniform((0, 1, 0)), "LDR")
    assert mean == 0.0
    # The map is coloured with magma: 0 is magma's first colour.
    assert np.allclose(emap.reshape(-1, 3), [0.001462, 0.000466, 0.013866], atol=1e-6)


@needs_flip
def test_hdr_flip_as_the_reports_compute_it():
    ref = uniform((0.2, 0.4, 0.1))
    emap, mean, params = flip_errors.evaluate(ref, ref.copy())
    assert mean == 0.0 and emap.shape == (64, 64, 3)
    assert params["tonemapper"].lower() == "aces" and params["ppd"] == pytest.approx(67.02, 0.01)
    _, far, _ = flip_errors.evaluate(uniform((0, 1, 0)), uniform((0, 0, 1)))
    _, near, _ = flip_errors.evaluate(ref, ref * 1.05)
    assert 0 < near < far <= 1
    bad = ref.copy()
    bad[0, 0] = [np.nan, -1, np.inf]  # a broken pixel counts as black, not as a crash
    _, m, _ = flip_errors.evaluate(ref, bad)
    assert 0 < m < 0.01


@needs_flip
def test_flip_of_flips_own_example_pair():
    folder = os.environ.get("RAYLAB_FLIP_EXAMPLES")
    if not folder:
        pytest.skip("RAYLAB_FLIP_EXAMPLES is not set (a folder with the FLIP repository's "
                    "images/reference.png and test.png)")
    flip = flip_errors.flip_module()
    _, mean, _ = flip.evaluate(os.path.join(folder, "reference.png"),
                               os.path.join(folder, "test.png"), "LDR")
    assert round(mean, 6) == 0.159691


@pytest.fixture
def runner_copy(tmp_path):
    shutil.copytree(RUNNER_DIR, tmp_path / "runner")
    return tmp_path / "runner" / "runner-cpu.json"


@needs_flip
def test_sidecar_holds_flip_per_record_and_readers_merge_it(runner_copy):
    res = raylab_results.load(str(runner_copy))
    state = flip_errors.update(res)
    assert state.computed == 16 and not state.problems  # 8 records x 2 references
    side = json.loads((runner_copy.parent / "runner-cpu.flip.json").read_text())
    assert side["schema"] == "raylab-flip" and side["flip"]["mode"] == "HDR"
    assert side["flip"]["version"] == "1.7"
    again = raylab_results.load(str(runner_copy))  # a fresh read merges the sidecar
    for rec in again.records:
        for fld in flip_errors.ERROR_FIELDS:
            err = rec.raw[fld]
            assert 0 <= err["flip_mean"] <= 1 and "rmse" in err
    # The value is FLIP of the kept image against the cached reference, nothing else.
    rec = again.records[0]
    refs = flip_errors.reference_paths(again, rec)
    assert os.path.basename(refs["error_vs_converged"]).endswith("spp-8_depth-2_seed-987654321.pfm")
    _, direct, _ = flip_errors.evaluate(images.read_pfm(refs["error_vs_converged"]),
                                        images.read_pfm(again.resolve(rec.raw["image"])))
    assert rec.raw["error_vs_converged"]["flip_mean"] == pytest.approx(direct, rel=1e-6)
    # A second update computes nothing; a rewritten image is recomputed.
    assert flip_errors.update(again).computed == 0
    img = again.resolve(rec.raw["image"])
    with open(img, "ab") as f:
        f.write(b"\0")
    third = raylab_results.load(str(runner_copy))
    assert "flip_mean" not in third.records[0].raw["error_vs_converged"]  # stale: not merged
    assert flip_errors.update(third).computed == 2


def test_a_sidecar_naming_another_image_is_not_merged(runner_copy):
    res = raylab_results.load(str(runner_copy))
    entries = {r.id: {"image": "elsewhere.pfm", "error_vs_converged": {"flip_mean": 0.5}}
               for r in res.records}
    (runner_copy.parent / "runner-cpu.flip.json").write_text(json.dumps(
        {"schema": "raylab-flip", "schema_version": 1, "flip": {}, "records": entries}))
    res = raylab_results.load(str(runner_copy))
    assert all("flip_mean" not in r.raw["error_vs_converged"] for r in res.records)
    (runner_copy.parent / "runner-cpu.flip.json").write_text("{not json")
    res = raylab_results.load(str(runner_copy))
    assert any("runner-cpu.flip.json: ignored" in w for w in res.warnings)


def test_results_reader_checks_flip_mean_is_a_number(tmp_path):
    with open(os.path.join(DATA, "runner", "runner-cpu.json")) as f:
        doc = json.load(f)
    doc["records"][1]["error_vs_converged"]["flip_mean"] = "low"
    p = tmp_path / "r.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(raylab_results.ResultsError, match=r"records\[1\]\.error_vs_converged"
                                                          r"\.flip_mean"):
        raylab_results.load(str(p))


def test_report_without_flip_evaluator_says_flip_is_missing(runner_copy, monkeypatch, capsys):
    import report

    monkeypatch.setattr(flip_errors, "_flip_module", None)
    monkeypatch.setattr(flip_errors, "_flip_reason", flip_errors.INSTALL_HINT)
    out = runner_copy.parent / "o"
    assert report.run([str(runner_copy), "-o", str(out), "--format", "html,md",
                       "--no-charts"]) == 0
    assert "FLIP missing" in capsys.readouterr().err
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "FLIP missing" in page and "RMSE" in page
    assert "FLIP missing" in (out / "tables.md").read_text(encoding="utf-8")
    assert not (runner_copy.parent / "runner-cpu.flip.json").exists()


@needs_flip
def test_report_shows_flip_in_the_summary_and_the_gallery(runner_copy):
    import report

    out = runner_copy.parent / "o"
    assert report.run([str(runner_copy), "-o", str(out), "--format", "html,csv",
                       "--no-charts"]) == 0
    page = (out / "report.html").read_text(encoding="utf-8")
    summary = page[page.index('id="summary"'):page.index('id="anomalies"')]
    assert "FLIP vs converged" in summary
    assert page.count('class="flip"') == 8  # one FLIP map per record
    assert (out / "csv" / "summary.csv").read_text().count("flip_mean") >= 2
