"""raylab compare: 0 on identical input, 1 on a doctored regression of each kind, 2 on bad
input; the noise test itself; and the raylab binary's wrapper when RAYLAB_BIN is set."""

import copy
import itertools
import json
import os
import random
import subprocess

import pytest

from conftest import DATA, REPORTS

import compare  # noqa: E402

PYTHON = "/usr/bin/python3"
TABLE2 = os.path.join(DATA, "table2.json")
RAYLAB_BIN = os.environ.get("RAYLAB_BIN")


def base_doc():
    with open(TABLE2) as f:
        return json.load(f)


def rec(doc, variant):
    return next(r for r in doc["records"] if r["params"]["variant"] == variant)


def set_times(r, samples, key="wall_ms"):
    import statistics as st
    r["timing"][key] = samples
    r["timing"][key + "_stats"] = {
        "median": st.median(samples), "mean": st.fmean(samples), "min": min(samples),
        "max": max(samples), "stddev": st.stdev(samples) if len(samples) > 1 else 0.0,
        "rel_noise": (st.stdev(samples) / st.fmean(samples)) if len(samples) > 1 else 0.0}


def scale_times(r, factor):
    for key in ("wall_ms", "kernel_ms"):
        if key in r["timing"]:
            set_times(r, [s * factor for s in r["timing"][key]], key)


def metric(r, name, value):
    r["metrics"]["values"][name]["value"] = value


def run_compare(tmp_path, baseline, current, *extra, binary=False):
    paths = []
    for name, doc in (("baseline.json", baseline), ("current.json", current)):
        if isinstance(doc, str):
            paths.append(doc)
            continue
        p = tmp_path / name
        p.write_text(json.dumps(doc))
        paths.append(str(p))
    cmd = [RAYLAB_BIN, "compare"] if binary else [PYTHON, os.path.join(REPORTS, "compare.py")]
    proc = subprocess.run(cmd + paths + list(extra), capture_output=True, text=True,
                          timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


# ---------------------------------------------------------------------------------------------
# Exit 0

def test_identical_input_is_within_budget(tmp_path):
    rc, out, err = run_compare(tmp_path, TABLE2, TABLE2)
    assert rc == 0, err
    assert "**Result: PASS**" in out
    assert out.count("same (within noise)") == 6
    assert "Mann-Whitney U" in out  # the test used is named


def test_jsonl_against_json(tmp_path):
    rc, out, _ = run_compare(tmp_path, TABLE2, TABLE2 + ".jsonl")
    assert rc == 0 and "PASS" in out


def test_slowdown_inside_the_noise_is_not_a_regression(tmp_path):
    b, c = base_doc(), base_doc()
    noisy = [100, 60, 140, 80, 120, 95, 105, 70, 130, 100]
    set_times(rec(b, "cuda-fixed"), noisy)
    set_times(rec(c, "cuda-fixed"), [x * 1.10 for x in noisy])  # +10%, but the noise is 25%
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0, out
    line = next(l for l in out.splitlines() if "| cuda-fixed |" in l and "ms" in l)
    assert "+10.00%" in line and "same (within noise)" in line


def test_significant_but_inside_the_budget(tmp_path):
    b, c = base_doc(), base_doc()
    scale_times(rec(c, "cuda-fixed"), 1.03)
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0, out
    assert "slower, within budget" in out


def test_faster_is_not_a_regression(tmp_path):
    b, c = base_doc(), base_doc()
    scale_times(rec(c, "cuda-fixed"), 0.5)
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0
    assert "| faster |" in out


def test_budget_file_loosens_the_limit(tmp_path):
    b, c = base_doc(), base_doc()
    scale_times(rec(c, "cuda-fixed"), 1.10)
    budget = tmp_path / "budget.json"
    budget.write_text(json.dumps({"time_pct": 20}))
    rc, out, _ = run_compare(tmp_path, b, c, "--budget", str(budget))
    assert rc == 0, out


def test_points_in_one_file_only_are_listed(tmp_path):
    b, c = base_doc(), base_doc()
    gone = c["records"].pop(1)
    extra = copy.deepcopy(c["records"][0])
    extra["id"] = extra["id"].replace("seed=1", "seed=2")
    extra["params"]["seed"] = 2
    c["records"].append(extra)
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0
    assert "## Only in baseline" in out and gone["id"] in out
    assert "## Only in current" in out and extra["id"] in out


# ---------------------------------------------------------------------------------------------
# Exit 1: one doctored regression of each kind

def _time_regression(c):
    scale_times(rec(c, "cuda-fixed"), 1.10)


def _gld(c):
    metric(rec(c, "cuda-shared"), "gld_efficiency", 19.8 - 3)


def _branch(c):
    metric(rec(c, "cuda-fixed"), "branch_efficiency", 91.6 - 2.5)


def _occupancy(c):
    metric(rec(c, "cuda-baseline"), "achieved_occupancy", 41.3 - 6)


def _flops(c):
    metric(rec(c, "cuda-fixed"), "flop_count_dp", 1024)


def _local(c):
    metric(rec(c, "cuda-shared"), "local_load_transactions", 3.1e7 * 1.25)


def _now_fails(c):
    r = rec(c, "cuda-iterative")
    r.update(status="failed", error="CUDA error: an illegal memory access was encountered",
             timing=None)


@pytest.mark.parametrize("doctor, what", [
    (_time_regression, "REGRESSION (slower by more than 5.00%)"),
    (_gld, "| gld_efficiency |"), (_branch, "| branch_efficiency |"),
    (_occupancy, "| achieved_occupancy |"), (_flops, "| flop_count_dp |"),
    (_local, "| local memory traffic"), (_now_fails, "REGRESSION (now fails)"),
])
def test_each_kind_of_regression_exits_1(tmp_path, doctor, what):
    b, c = base_doc(), base_doc()
    doctor(c)
    rc, out, err = run_compare(tmp_path, b, c)
    assert rc == 1, out + err
    assert "**Result: FAIL**: 1 regression," in out
    assert any(what in line and "REGRESSION" in line for line in out.splitlines()), out


@pytest.mark.parametrize("name, value", [("gld_efficiency", 18.4 - 1.5),
                                         ("achieved_occupancy", 44.0 - 4.5),
                                         ("local_store_transactions", 2.8e7 * 1.05)])
def test_metric_changes_inside_the_budget(tmp_path, name, value):
    b, c = base_doc(), base_doc()
    metric(rec(c, "cuda-fixed"), name, value)
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0, out


def test_flop_count_dp_of_a_double_precision_variant_is_not_a_regression(tmp_path):
    # cuda-baseline uses doubles on purpose: its count is above 0 in both runs, unchanged.
    rc, _, _ = run_compare(tmp_path, base_doc(), base_doc())
    assert rc == 0
    b, c = base_doc(), base_doc()
    metric(rec(c, "cuda-baseline"), "flop_count_dp", 2e9)  # ... but more of them is
    assert run_compare(tmp_path, b, c)[0] == 1


def test_few_samples_use_the_noise_intervals(tmp_path):
    b, c = base_doc(), base_doc()
    set_times(rec(b, "cuda-fixed"), [10.0, 10.1, 9.9])
    set_times(rec(c, "cuda-fixed"), [12.0, 12.1, 11.9])
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 1
    line = next(l for l in out.splitlines() if "| cuda-fixed |" in l and "ms" in l)
    assert "noise intervals" in line and "disjoint" in line
    set_times(rec(c, "cuda-fixed"), [10.2, 10.3, 10.1])  # +2%, intervals overlap
    rc, out, _ = run_compare(tmp_path, b, c)
    assert rc == 0
    assert "overlap" in out


# ---------------------------------------------------------------------------------------------
# Exit 2: bad input

def test_different_experiments_exit_2_unless_allowed(tmp_path):
    b, c = base_doc(), base_doc()
    c["experiment"]["name"] = "another-experiment"
    rc, _, err = run_compare(tmp_path, b, c)
    assert rc == 2 and "different experiments" in err
    rc, out, _ = run_compare(tmp_path, b, c, "--allow-different-experiments")
    assert rc == 0 and "PASS" in out


def _no_median(d):
    t = d["records"][3]["timing"]
    t.pop("wall_ms")
    t["wall_ms_stats"].pop("median")


@pytest.mark.parametrize("break_it, message", [
    (_no_median, "records[3].timing.wall_ms_stats.median"),
    (lambda d: d["records"][0].pop("status"), "records[0].status"),
    (lambda d: d.pop("schema"), "schema"),
    (lambda d: d.update(records=[]) or d["records"].append({"id": "x"}), "records[0].status"),
])
def test_missing_fields_exit_2(tmp_path, break_it, message):
    c = base_doc()
    break_it(c)
    rc, _, err = run_compare(tmp_path, base_doc(), c)
    assert rc == 2, err
    assert message in err


def test_not_json_and_missing_file_exit_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert run_compare(tmp_path, TABLE2, str(bad))[0] == 2
    assert run_compare(tmp_path, str(tmp_path / "nope.json"), TABLE2)[0] == 2


def test_nothing_in_common_exit_2(tmp_path):
    c = base_doc()
    for r in c["records"]:
        r["id"] += ";other"
    rc, _, err = run_compare(tmp_path, base_doc(), c)
    assert rc == 2 and "no record ids in common" in err


@pytest.mark.parametrize("budget", ['{"time_percent": 5}', '{"time_pct": "five"}',
                                    '{"time_pct": -1}', "[5]", "{"])
def test_bad_budget_exit_2(tmp_path, budget):
    p = tmp_path / "budget.json"
    p.write_text(budget)
    rc, _, err = run_compare(tmp_path, TABLE2, TABLE2, "--budget", str(p))
    assert rc == 2 and "--budget" in err


# ---------------------------------------------------------------------------------------------
# The noise test

def _brute_force_p(a, b):
    def u(x, y):
        return sum((xi > yi) + 0.5 * (xi == yi) for xi in x for yi in y)
    allv, n1 = a + b, len(a)
    mu = len(a) * len(b) / 2
    u0 = abs(u(a, b) - mu)
    hits = total = 0
    for comb in itertools.combinations(range(len(allv)), n1):
        x = [allv[i] for i in comb]
        y = [allv[i] for i in range(len(allv)) if i not in comb]
        total += 1
        hits += abs(u(x, y) - mu) >= u0 - 1e-9
    return hits / total


@pytest.mark.parametrize("seed", range(4))
def test_mann_whitney_exact_matches_permutations(seed):
    rnd = random.Random(seed)
    a = [rnd.random() for _ in range(5)]
    b = [rnd.random() + 0.2 * seed for _ in range(6)]
    _, p, method = compare.mann_whitney_u(a, b)
    assert method == "exact"
    assert p == pytest.approx(_brute_force_p(a, b))


def test_mann_whitney_known_values():
    u, p, _ = compare.mann_whitney_u([1, 2, 3, 4, 5], [6, 7, 8, 9, 10])
    assert u == 0 and p == pytest.approx(2 / 252)
    _, p, method = compare.mann_whitney_u([5.0] * 10, [5.0] * 10)
    assert p == 1.0 and method == "normal approximation"


# ---------------------------------------------------------------------------------------------
# Through the raylab binary

needs_bin = pytest.mark.skipif(not RAYLAB_BIN, reason="RAYLAB_BIN is not set (path to the "
                                                      "built raylab binary)")


@needs_bin
def test_raylab_compare_exit_codes(tmp_path):
    assert run_compare(tmp_path, TABLE2, TABLE2, binary=True)[0] == 0
    b, c = base_doc(), base_doc()
    _time_regression(c)
    assert run_compare(tmp_path, b, c, binary=True)[0] == 1
    c["experiment"]["name"] = "x"
    assert run_compare(tmp_path, b, c, binary=True)[0] == 2
    rc, out, _ = run_compare(tmp_path, b, c, "--allow-different-experiments", binary=True)
    assert rc == 1 and "REGRESSION" in out


@needs_bin
def test_raylab_compare_help_and_usage():
    p = subprocess.run([RAYLAB_BIN, "compare", "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "--budget" in p.stdout
    p = subprocess.run([RAYLAB_BIN, "compare", TABLE2], capture_output=True, text=True)
    assert p.returncode == 2


def test_runner_output_against_itself(tmp_path):
    runner = os.path.join(DATA, "runner", "runner-cpu.json")
    rc, out, err = run_compare(tmp_path, runner, runner)
    assert rc == 0, err
    assert out.count("same (within noise)") == 8
