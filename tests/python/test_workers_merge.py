"""raylab run --shard / --devices and raylab merge, driving the binary (RAYLAB_BIN): shards
cover every point exactly once, merged shards equal one run and read with reports/, merge
refuses other specs and builds (exit 2) unless --force, bad input exits 2 naming the file.
There is no GPU here: RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU=1 lets CPU points stand in for GPU
points on the device workers (experiments/coordinator.h)."""

import json
import os
import re
import subprocess

import pytest

from conftest import DATA

import raylab_results  # noqa: E402

RAYLAB_BIN = os.environ.get("RAYLAB_BIN")
pytestmark = pytest.mark.skipif(not RAYLAB_BIN, reason="RAYLAB_BIN is not set (path to the "
                                                       "built raylab binary)")
SPEC = os.path.join(DATA, "specs", "tiny-sweep.json")
POINTS = 12
STAND_IN = {"RAYLAB_TEST_CPU_STANDS_IN_FOR_GPU": "1"}


def raylab(*args, env=None):
    full_env = dict(os.environ, **(env or {}))
    return subprocess.run([RAYLAB_BIN, *args], capture_output=True, text=True, timeout=300,
                          env=full_env)


def dry_run_ids(*extra):
    p = raylab("run", SPEC, "--dry-run", *extra)
    assert p.returncode == 0, p.stderr
    return re.findall(r"(scene=\S+)$", p.stdout, re.MULTILINE)


def ids_of(path):
    return [r.id for r in raylab_results.load(str(path)).records]


@pytest.mark.parametrize("n", [1, 2, 3, 5, POINTS, POINTS + 1])
def test_shards_cover_every_point_exactly_once(n):
    everything = dry_run_ids()
    assert len(everything) == POINTS
    parts = [dry_run_ids("--shard", f"{k}/{n}") for k in range(1, n + 1)]
    flat = [i for part in parts for i in part]
    assert sorted(flat) == sorted(everything)  # no gaps, no overlaps
    assert max(map(len, parts)) - min(map(len, parts)) <= 1


@pytest.mark.parametrize("bad", ["0/2", "3/2", "1", "a/b", "1/0"])
def test_bad_shards_exit_2(bad):
    p = raylab("run", SPEC, "--dry-run", "--shard", bad)
    assert p.returncode == 2 and "--shard" in p.stderr


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The sweep in one process, and as two shards, the second on two stand-in workers."""
    d = tmp_path_factory.mktemp("runs")
    whole, s1, s2 = d / "whole.json", d / "shard1" / "s.json", d / "shard2" / "s.json"
    for args, env in (([], None), (["--shard", "1/2"], None),
                      (["--shard", "2/2", "--devices", "0,1"], STAND_IN)):
        out = {0: whole, 2: s1, 4: s2}[len(args)]
        p = raylab("run", SPEC, "-o", str(out), *args, env=env)
        assert p.returncode == 0, p.stderr
    return d, whole, s1, s2


def test_merged_shards_equal_the_whole_run_and_read_as_results(runs):
    d, whole, s1, s2 = runs
    all_path = d / "all.json"
    p = raylab("merge", str(s2), str(s1), "-o", str(all_path))
    assert p.returncode == 0, p.stderr
    assert "complete" in p.stdout
    assert ids_of(all_path) == ids_of(whole)  # same points, same order
    merged = raylab_results.load(str(all_path))
    assert all(r.ok for r in merged.records)
    doc = json.loads(all_path.read_text())
    assert doc["complete"] is True
    assert [i["shard"]["index"] for i in doc["merged"]["inputs"]] == [2, 1]
    # Records run on workers say which; images point into each shard's own folder.
    by_worker = [r for r in doc["records"] if "worker" in r]
    assert len(by_worker) == POINTS // 2
    assert {r["worker"]["device_index"] for r in by_worker} <= {0, 1}
    assert all(r["worker"]["stand_in"] for r in by_worker)
    for r in doc["records"]:
        assert os.path.isfile(d / r["image"]), r["image"]


def test_merge_refuses_another_build_unless_forced(runs, tmp_path):
    _, _, s1, s2 = runs
    doc = json.loads(s2.read_text())
    doc["environment"]["build"]["git_commit"] = "feedfacecafe"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(doc))
    out = tmp_path / "all.json"
    p = raylab("merge", str(s1), str(other), "-o", str(out))
    assert p.returncode == 2
    assert "cannot merge" in p.stderr and "feedfacecafe" in p.stderr
    assert not out.exists()
    p = raylab("merge", str(s1), str(other), "-o", str(out), "--force")
    assert p.returncode == 0, p.stderr
    assert "feedfacecafe" in json.loads(out.read_text())["merged"]["mismatches"][0]


def test_merge_of_bad_input_exits_2_naming_the_file(runs, tmp_path):
    _, _, s1, _ = runs
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "raylab-results", "records": [{"status": "ok"}]}')
    p = raylab("merge", str(s1), str(bad), "-o", str(tmp_path / "all.json"))
    assert p.returncode == 2
    assert str(bad) in p.stderr
    p = raylab("merge", str(s1), str(tmp_path / "missing.json"), "-o", str(tmp_path / "a.json"))
    assert p.returncode == 2 and "missing.json" in p.stderr
