"""reports/specialisation.py: the specialised kernel against the all-features one, scene by
scene. A loss beyond the noise fails; noise alone does not; failed and unpaired points are
named, not compared; unusable input exits 2 naming the file."""

import json
import subprocess
import sys

import pytest

import specialisation as sp  # noqa: E402

SCRIPT = sp.__file__


def record(scene, variant, median, stddev=0.0, runs=20, status="ok"):
    return {"id": f"scene={scene};variant={variant}", "status": status,
            "error": None if status == "ok" else "boom",
            "params": {"scene": scene, "variant": variant, "width": 1280, "height": 720},
            "gpu": "NVIDIA H100 80GB HBM3", "scene_features": "spheres, reflection",
            "kernel": f"render_bvh<{variant}>",
            "timing": {"kernel_ms": [median] * runs,
                       "kernel_ms_stats": {"median": median, "stddev": stddev}}}


def run(tmp_path, records):
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"records": records}))
    md = tmp_path / "out.md"
    p = subprocess.run([sys.executable, SCRIPT, str(path), "--markdown", str(md)],
                       capture_output=True, text=True)
    return p, (md.read_text() if md.exists() else "")


def test_a_gain_everywhere_passes_and_leads_with_it(tmp_path):
    p, md = run(tmp_path, [record("a", "cuda-bvh", 5.0), record("a", "cuda-bvh-general", 6.0),
                           record("b", "cuda-bvh", 3.0), record("b", "cuda-bvh-general", 3.0)])
    assert p.returncode == 0, p.stdout + p.stderr
    assert md.splitlines()[2].startswith("**Specialising never loses: faster on 1 of 2 scenes")
    assert "| a | render_bvh<cuda-bvh> | 5.000 | 6.000 | 1.200x | gain |" in md
    assert "| b |" in md and "| even |" in md


def test_a_loss_beyond_the_noise_fails_naming_the_scene(tmp_path):
    p, md = run(tmp_path, [record("paper", "cuda-bvh", 10.4, 0.05),
                           record("paper", "cuda-bvh-general", 5.4, 0.05)])
    assert p.returncode == 1
    assert "**Specialising loses on 1 of 1 scenes** (paper)" in md


def test_a_small_difference_inside_the_noise_is_even(tmp_path):
    # 3% apart, but each run's spread is 20% over 10 runs: the standard error covers it.
    rows, _ = sp.compare([record("n", "cuda-bvh", 1.03, 0.2, runs=10),
                          record("n", "cuda-bvh-general", 1.0, 0.2, runs=10)])
    assert rows[0]["verdict"] == "even"
    # The same 3% with no spread is past the 1% tolerance: a loss.
    rows, _ = sp.compare([record("n", "cuda-bvh", 1.03), record("n", "cuda-bvh-general", 1.0)])
    assert rows[0]["verdict"] == "loss"


def test_failed_and_unpaired_points_are_named_not_compared(tmp_path):
    p, md = run(tmp_path, [record("a", "cuda-bvh", 1.0), record("a", "cuda-bvh-general", 1.0),
                           record("b", "cuda-bvh", 1.0, status="failed"),
                           record("b", "cuda-bvh-general", 1.0),
                           record("c", "cuda-bvh", 1.0)])
    assert p.returncode == 0
    assert "scene=b;variant=cuda-bvh: failed (boom)" in md
    assert "scene=c;variant=cuda-bvh: no cuda-bvh-general record" in md
    assert "scene=b;variant=cuda-bvh-general: no cuda-bvh record" in md


def test_nothing_to_compare_fails(tmp_path):
    p, md = run(tmp_path, [record("a", "cuda-fixed", 1.0)])
    assert p.returncode == 1
    assert "nothing was compared" in md


def no_kernel_time():
    r = record("a", "cuda-bvh", 1.0)
    r["timing"] = {}
    return r


@pytest.mark.parametrize("content", ["{not json", json.dumps({"records": 3}),
                                     json.dumps({"records": [
                                         no_kernel_time(), record("a", "cuda-bvh-general", 1.0)]})])
def test_unusable_input_exits_2_naming_the_file(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_text(content)
    p = subprocess.run([sys.executable, SCRIPT, str(path)], capture_output=True, text=True)
    assert p.returncode == 2
    assert str(path) in p.stderr


def test_the_spec_covers_every_shipped_scene():
    # "Specialising is a gain on every shipped scene": a scene added to scenes/ must be added to
    # experiments/specs/specialisation.json too, or the claim silently stops covering it.
    import glob
    import os
    import re

    from conftest import ROOT
    with open(os.path.join(ROOT, "experiments", "specs", "specialisation.json"),
              encoding="utf-8") as f:
        text = re.sub(r"^\s*//.*$", "", f.read(), flags=re.M)  # the spec's // comments
    listed = {s["file"] for s in json.loads(text)["scenes"] if "file" in s}
    shipped = {os.path.relpath(p, ROOT) for pattern in ("scenes/*.json", "scenes/hard/*.json")
               for p in glob.glob(os.path.join(ROOT, pattern))}
    assert shipped - listed == set(), "scenes missing from specialisation.json"
