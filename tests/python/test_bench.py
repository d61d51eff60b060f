"""raylab bench end to end, with real builds (the `cpu` preset, the `raylab` target, ccache).

In a temporary clone of this repository the module makes its own history on top of HEAD:

    base     HEAD as checked out
    c1       a README line (no code change)
    c2       cpu-baseline renders every frame six times (a real code change in the copy)
    c3       another README line
    c4       cpu-baseline renders each frame once again (c2 undone: a speed-up)
    broken   (a branch off c3) a C++ file that does not compile

and runs `raylab bench` on it: base against c2 exits 1 naming cpu-baseline's point (and not
cpu-omp's); base against itself exits 0; `--bisect base c3` finds c2 and resumes from its state
file; `--bisect c2 c4 --speedup` finds c4, and BAD no faster than GOOD exits 1; the broken
ref exits 2 with the compiler's error while the other ref still runs; a dirty
tree is refused for --bisect and measured as WORKTREE (its diff hash in the header).

The builds go to one cache per module run (shared by the tests: base, c1, c2, c3, broken and
one WORKTREE build in all); ccache's own cache is the user's, so a second run of the module
compiles little. The CPU here is shared and noisy, so the time budget and the bisect threshold
are both 100%: far below the 500% that c2 adds, above what noise does to a median (a clean CI
run once measured the same commit 44% slower against itself on one 48x27 point, when the
budget was 25%).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess

import pytest

from bench import bisection, runs
from conftest import ROOT

RAYLAB = os.environ.get("RAYLAB_BIN")
TIMEOUT_S = 1800
VARIANTS = os.path.join("renderers", "cpu", "cpu_variants.cpp")

# The slow change: cpu-baseline's renderer wrapped in one that renders each frame six times.
# Six, not three: a 48x27 frame's fixed costs dilute the factor, and 3x once measured under the
# bisect's 2x threshold on a loaded 2-core CI machine.
SLOW_CLASS = """// raylab bench test: cpu-baseline renders every frame six times.
class SixFrames final : public Renderer {
 public:
  explicit SixFrames(std::unique_ptr<Renderer> inner) : inner_(std::move(inner)) {}
  void prepare(const Scene& scene, const RenderSettings& settings) override {
    inner_->prepare(scene, settings);
  }
  RenderStats render(Image& image) override {
    for (int i = 0; i < 5; ++i) inner_->render(image);
    return inner_->render(image);
  }
  PrepareStats prepare_stats() const override { return inner_->prepare_stats(); }

 private:
  std::unique_ptr<Renderer> inner_;
};

void register_cpu_variants(Registry& registry) {"""
BASELINE_FACTORY = 'std::make_unique<CpuRenderer<Fp32, CpuThreading::Single>>("cpu-baseline")'
BROKEN_TOKEN = "raylab_bench_test_syntax_error"

SPEC = {
    "name": "bench-tiny",
    "scenes": {"generator": "paper-random", "name": "paper-random", "spheres": 20},
    "axes": {"variant": ["cpu-baseline", "cpu-omp"], "resolution": "48x27", "spp": 2,
             "depth": 3},
    "repetitions": {"warmup_runs": 1, "min_runs": 10, "max_runs": 30, "min_time_s": 0.05,
                    "target_rel_noise": 0.02, "max_time_s": 10},
    "references": False,
}
BASELINE_POINT = ("scene=paper-random;spheres=20;variant=cpu-baseline;width=48;height=27;"
                  "spp=2;depth=3;seed=1")
OMP_POINT = BASELINE_POINT.replace("cpu-baseline", "cpu-omp")


def git(repo, *args) -> str:
    return subprocess.run(["git", "-C", repo, *args], check=True, capture_output=True,
                          text=True).stdout.strip()


def make_slow(source: str) -> str:
    if "void register_cpu_variants(Registry& registry) {" not in source or \
            BASELINE_FACTORY not in source:
        pytest.fail(f"the test's slow change no longer applies to {VARIANTS}: update SLOW_CLASS "
                    "and BASELINE_FACTORY in this test")
    source = source.replace("void register_cpu_variants(Registry& registry) {", SLOW_CLASS)
    return source.replace(BASELINE_FACTORY,
                          f"std::make_unique<SixFrames>({BASELINE_FACTORY})")


class History:
    def __init__(self, root):
        self.root = root
        self.repo = os.path.join(root, "repo")
        self.cache = os.path.join(root, "cache")
        self.spec = os.path.join(root, "tiny.json")
        self.budget = os.path.join(root, "budget.json")
        self.commits: dict[str, str] = {}

    def edit(self, rel, change) -> None:
        path = os.path.join(self.repo, rel)
        with open(path, encoding="utf-8") as f:
            text = f.read()
        with open(path, "w", encoding="utf-8") as f:
            f.write(change(text))

    def commit(self, name, message) -> None:
        git(self.repo, "commit", "-qam", message)
        self.commits[name] = git(self.repo, "rev-parse", "HEAD")

    def bench(self, *args, cwd=None) -> subprocess.CompletedProcess:
        p = subprocess.run([RAYLAB, "bench", *args], cwd=cwd or self.repo, capture_output=True,
                           text=True, timeout=TIMEOUT_S, check=False)
        # Shown when a test fails: the whole output of the command it judged.
        print(f"$ raylab bench {' '.join(args)}\n--- exit {p.returncode}\n--- stdout\n{p.stdout}"
              f"\n--- stderr\n{p.stderr}")
        return p

    def common(self) -> list[str]:
        return ["--preset", "cpu", "--cache-dir", self.cache, "--budget", self.budget]


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    if not RAYLAB:
        pytest.skip("RAYLAB_BIN is not set")
    for tool in ("git", "cmake", "ninja"):
        if not shutil.which(tool):
            pytest.skip(f"{tool} is not installed")
    try:
        git(ROOT, "rev-parse", "HEAD")
    except subprocess.CalledProcessError:
        pytest.skip(f"{ROOT} is not a git checkout")
    h = History(str(tmp_path_factory.mktemp("bench")))
    subprocess.run(["git", "clone", "-q", "--local", "--no-hardlinks", ROOT, h.repo], check=True)
    git(h.repo, "config", "user.email", "bench-test@raylab")
    git(h.repo, "config", "user.name", "raylab bench test")
    git(h.repo, "checkout", "-q", "-b", "bench-test")
    h.commits["base"] = git(h.repo, "rev-parse", "HEAD")
    h.edit("README.md", lambda t: t + "\nA line that changes no code (bench test c1).\n")
    h.commit("c1", "c1: a README line")
    h.edit(VARIANTS, make_slow)
    h.commit("c2", "c2: cpu-baseline renders every frame six times")
    h.edit("README.md", lambda t: t + "\nAnother line that changes no code (bench test c3).\n")
    h.commit("c3", "c3: another README line")
    git(h.repo, "checkout", "-q", "-b", "broken")
    h.edit(VARIANTS, lambda t: t + f"\n{BROKEN_TOKEN}\n")
    h.commit("broken", "broken: does not compile")
    git(h.repo, "checkout", "-q", "bench-test")
    git(h.repo, "checkout", h.commits["base"], "--", VARIANTS)
    h.commit("c4", "c4: cpu-baseline renders each frame once again")
    with open(h.spec, "w", encoding="utf-8") as f:
        json.dump(SPEC, f)
    with open(h.budget, "w", encoding="utf-8") as f:
        json.dump({"time_pct": 100}, f)
    return h


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def test_slower_commit_is_a_regression_naming_its_point(history):
    h, c = history, history.commits
    out = os.path.join(h.root, "slow")
    p = h.bench(h.spec, "--ref", c["base"], "--ref", c["c2"], "-o", out, *h.common())
    assert p.returncode == 1
    base, slow = c["base"], c["c2"]
    assert f"REGRESSION {slow}: {BASELINE_POINT}" in p.stdout
    assert OMP_POINT not in "\n".join(line for line in p.stdout.splitlines()
                                      if line.startswith("REGRESSION"))
    page = open(os.path.join(out, "compare.md"), encoding="utf-8").read()
    rows = [line for line in page.splitlines() if line.startswith("| ") and "REGRESSION" in line]
    assert rows and all("cpu-baseline" in row for row in rows)
    for commit in (base, slow):
        doc = load(os.path.join(out, f"{commit}.json"))
        assert doc["bench"]["commit"] == commit
        assert doc["bench"]["diff_sha256"] is None
        assert doc["environment"]["build"]["git_commit"] == commit[:12]
        by_id = {r["id"]: r for r in doc["records"]}
        assert set(by_id) == {BASELINE_POINT, OMP_POINT}
        rounds = by_id[BASELINE_POINT]["bench"]["rounds"]
        assert [r["round"] for r in rounds] == [1, 2]
        timing = by_id[BASELINE_POINT]["timing"]
        assert timing["runs"] == sum(r["runs"] for r in rounds)
        assert len(timing["wall_ms"]) == timing["runs"]
    # Interleaved: per point, round 1 runs base first, round 2 the slow commit first.
    first = load(os.path.join(out, f"{base}.json"))["records"][0]["bench"]["rounds"]
    assert [r["position"] for r in first] == [1, 2]
    slow_median = {r["id"]: r["timing"]["wall_ms_stats"]["median"]
                   for r in load(os.path.join(out, f"{slow}.json"))["records"]}
    base_median = {r["id"]: r["timing"]["wall_ms_stats"]["median"]
                   for r in load(os.path.join(out, f"{base}.json"))["records"]}
    assert slow_median[BASELINE_POINT] > 2 * base_median[BASELINE_POINT]


def test_commit_against_itself_is_within_budget(history):
    h, c = history, history.commits
    out = os.path.join(h.root, "self")
    p = h.bench(h.spec, "--ref", c["base"], "--ref", c["base"], "-o", out, *h.common())
    assert p.returncode == 0
    assert os.path.exists(os.path.join(out, f"{c['base']}.json"))
    assert os.path.exists(os.path.join(out, f"{c['base']}.2.json"))
    assert "REGRESSION" not in p.stdout
    # The folder is in use now: a second bench there must say so, not overwrite it.
    p = h.bench(h.spec, "--ref", c["base"], "--ref", c["base"], "-o", out, *h.common())
    assert p.returncode == 2 and "--resume" in p.stderr
    p = h.bench(h.spec, "--ref", c["base"], "--ref", c["base"], "-o", out, "--resume",
                *h.common())
    assert p.returncode == 0 and "point 1/2 round 1/2" not in p.stderr  # nothing run again
    # Built once, by the first call here (or by an earlier test): found in the cache now,
    # whatever order the tests run in.
    assert "cached" in p.stderr


def test_bisect_finds_the_slow_commit_and_resumes(history):
    h, c = history, history.commits
    out = os.path.join(h.root, "bisect")
    # c2 makes the point 6x slower (+500%); a threshold of +100% leaves room for the noise of
    # 48x27 frames on a loaded 2-core machine, where +25% once judged c1 bad.
    args = ["--bisect", c["base"], c["c3"], h.spec, "--only", "variant=cpu-baseline",
            "--threshold", "100", "-o", out, "--preset", "cpu", "--cache-dir", h.cache]
    p = h.bench(*args)
    assert p.returncode == 0
    assert f"first slower commit: {c['c2']}" in p.stdout
    state = load(os.path.join(out, "bisect.json"))
    verdicts = {s["commit"]: s["verdict"] for s in state["steps"]}
    assert verdicts == {c["c3"]: "bad", c["c2"]: "bad", c["c1"]: "good"}
    assert state["candidates"] == [c["c1"], c["c2"], c["c3"]]
    assert "| 3 |" in open(os.path.join(out, "bisect.md"), encoding="utf-8").read()
    # Interrupted after two steps: the same command measures only the step that is left.
    state["steps"] = state["steps"][:2]
    state["status"] = "interrupted"
    with open(os.path.join(out, "bisect.json"), "w", encoding="utf-8") as f:
        json.dump(state, f)
    p = h.bench(*args)
    assert p.returncode == 0
    assert "resuming, 2 steps already measured" in p.stderr
    assert f"first slower commit: {c['c2']}" in p.stdout
    assert p.stderr.count("step 3:") == 1 and "step 1:" not in p.stderr


def test_bisect_speedup_finds_the_commit_that_ended_the_slowdown(history):
    h, c = history, history.commits
    out = os.path.join(h.root, "bisect-speedup")
    # c4 undoes c2: the point is 6x faster (-83%) than at c2; c3 is c2's code.
    args = ["--bisect", c["c2"], c["c4"], h.spec, "--only", "variant=cpu-baseline", "--speedup",
            "--threshold", "50", "-o", out, "--preset", "cpu", "--cache-dir", h.cache]
    p = h.bench(*args)
    assert p.returncode == 0
    assert f"first faster commit: {c['c4']}" in p.stdout
    state = load(os.path.join(out, "bisect.json"))
    assert state["speedup"] is True
    assert {s["commit"]: s["verdict"] for s in state["steps"]} == {c["c4"]: "bad",
                                                                    c["c3"]: "good"}
    assert "looking for a speed-up" in open(os.path.join(out, "bisect.md"),
                                            encoding="utf-8").read()
    # A slowdown is no speed-up: nothing to find.
    p = h.bench("--bisect", c["base"], c["c3"], h.spec, "--only", "variant=cpu-baseline",
                "--speedup", "--threshold", "50", "-o", os.path.join(h.root, "no-speedup"),
                "--preset", "cpu", "--cache-dir", h.cache)
    assert p.returncode == 1 and "is not faster than GOOD" in p.stdout


def test_ref_that_does_not_compile_exits_2_and_says_why(history):
    h, c = history, history.commits
    out = os.path.join(h.root, "broken")
    p = h.bench(h.spec, "--ref", c["base"], "--ref", "broken", "-o", out, *h.common())
    assert p.returncode == 2
    assert "could not be built (build)" in p.stdout
    assert BROKEN_TOKEN in p.stdout            # the compiler's error, from the build log
    page = open(os.path.join(out, "compare.md"), encoding="utf-8").read()
    assert BROKEN_TOKEN in page and "Build log" in page
    # The other ref still ran.
    assert {r["id"] for r in load(os.path.join(out, f"{c['base']}.json"))["records"]} == \
        {BASELINE_POINT, OMP_POINT}


def test_dirty_tree_refused_for_bisect_and_measured_as_worktree(history):
    h, c = history, history.commits
    git(h.repo, "checkout", "-q", c["base"])
    h.edit(VARIANTS, make_slow)   # uncommitted: the same change as c2's
    try:
        p = h.bench("--bisect", c["base"], c["c3"], h.spec, "--only", "variant=cpu-baseline",
                    "-o", os.path.join(h.root, "dirty-bisect"), "--cache-dir", h.cache,
                    "--preset", "cpu")
        assert p.returncode == 2 and "uncommitted changes" in p.stderr
        out = os.path.join(h.root, "worktree")
        p = h.bench(h.spec, "--ref", "HEAD", "--ref", "WORKTREE", "-o", out, *h.common())
        assert p.returncode == 1
        assert f"REGRESSION WORKTREE: {BASELINE_POINT}" in p.stdout
        diff = subprocess.run(["git", "-C", h.repo, "diff", "--binary", "HEAD"], check=True,
                              capture_output=True).stdout
        digest = hashlib.sha256(diff).hexdigest()
        doc = load(os.path.join(out, "WORKTREE.json"))
        assert doc["bench"]["worktree"] is True
        assert doc["bench"]["commit"] == c["base"]
        assert doc["bench"]["diff_sha256"] == digest
        assert doc["environment"]["build"]["git_commit"] == f"{c['base'][:12]}+{digest[:12]}"
        # The caller's checkout is as it was: still dirty, still at base, no build folder.
        assert git(h.repo, "rev-parse", "HEAD") == c["base"]
        assert git(h.repo, "status", "--porcelain", "--untracked-files=no")
        assert not os.path.exists(os.path.join(h.repo, "build"))
    finally:
        git(h.repo, "checkout", "-q", "--", VARIANTS)
        git(h.repo, "checkout", "-q", "bench-test")


def test_build_only_fills_the_cache_and_measures_nothing(history):
    h, c = history, history.commits
    args = ["--bisect", c["base"], c["c3"], h.spec, "--only", "variant=cpu-baseline",
            "--build-only", "--build-levels", "1", "--preset", "cpu", "--cache-dir", h.cache]
    p = h.bench(*args)
    assert p.returncode == 0
    # GOOD, BAD, then the search's first pick after BAD: c1 of (c1, c2, c3).
    assert [line.split()[0] for line in p.stdout.splitlines()] == \
        [c["base"][:12], c["c3"][:12], c["c1"][:12]]
    p = h.bench(*args)
    assert p.returncode == 0 and p.stdout.count(" cached ") == 3
    assert not os.path.exists(os.path.join(h.repo, f"bisect-{c['base'][:8]}-{c['c3'][:8]}"))
    # A bench's refs; one that does not compile makes the exit 1, the other is still built.
    p = h.bench(h.spec, "--ref", c["c1"], "--ref", "broken", "--build-only", *h.common())
    assert p.returncode == 1
    assert f"{c['c1'][:12]} cached" in p.stdout and "FAILED at build" in p.stdout


def test_bad_input_exits_2_before_building(history):
    h, c = history, history.commits
    p = h.bench(h.spec, "--ref", c["base"], "--ref", "no-such-ref", "-o",
                os.path.join(h.root, "bad-ref"), *h.common())
    assert p.returncode == 2 and "--ref no-such-ref: not a commit" in p.stderr
    p = h.bench(os.path.join(h.root, "missing.json"), "--ref", c["base"], "--ref", c["c1"],
                "-o", os.path.join(h.root, "bad-spec"), *h.common())
    assert p.returncode == 2 and "no such spec file" in p.stderr
    p = h.bench("--bisect", c["c3"], c["base"], h.spec, "--only", "variant=cpu-baseline",
                "-o", os.path.join(h.root, "bad-bisect"), "--cache-dir", h.cache)
    assert p.returncode == 2 and "not an ancestor" in p.stderr
    p = h.bench("--bisect", c["base"], c["c3"], h.spec, "--only", "variant=cpu-*",
                "-o", os.path.join(h.root, "bad-bisect"), "--cache-dir", h.cache)
    assert p.returncode == 2 and "picks 2 points" in p.stderr


# ---------------------------------------------------------------------------------------------
# The parts without a build: the order of the refs, pooling, the search


def test_ref_order_flips_every_round():
    labels = ["A", "B", "C"]
    orders = [runs.order_for(step, labels) for step in range(4)]
    assert orders == [labels, labels[::-1], labels, labels[::-1]]
    # Over a pair of rounds every ref has the same mean position: a linear drift cancels.
    positions = {x: sum(o.index(x) for o in orders[:2]) for x in labels}
    assert len(set(positions.values())) == 1


def _record(samples, status="ok", kernel=None):
    timing = {"warmup_runs": 1, "runs": len(samples), "wall_ms": samples,
              "wall_ms_stats": runs._stats(samples) if samples else None,
              "stop_reason": "max runs reached"}
    if kernel:
        timing["kernel_ms"] = kernel
        timing["kernel_ms_stats"] = runs._stats(kernel)
    return {"id": BASELINE_POINT, "status": status, "error": None if status == "ok" else "boom",
            "params": runs.params_from_id(BASELINE_POINT), "timing": timing,
            "rays": 1000}


def test_rounds_pool_every_sample():
    a, b = _record([1.0, 2.0, 3.0], kernel=[0.5, 1.5, 2.5]), _record([4.0, 5.0], kernel=[3, 4])
    pooled = runs.pool_rounds([a, b], [{"round": 1}, {"round": 2}])
    t = pooled["timing"]
    assert t["wall_ms"] == [1.0, 2.0, 3.0, 4.0, 5.0] and t["runs"] == 5
    assert t["wall_ms_stats"]["median"] == 3.0 and t["wall_ms_stats"]["min"] == 1.0
    assert t["kernel_ms_stats"]["median"] == 2.5 and t["warmup_runs"] == 2
    assert abs(t["wall_ms_stats"]["stddev"] - 1.5811388) < 1e-6
    assert [r["runs"] for r in pooled["bench"]["rounds"]] == [3, 2]
    assert pooled["rays_per_second"] == 1000 / 0.0025  # rays over the kernel's median
    failed = runs.pool_rounds([a, _record([], status="failed")], [{}, {}])
    assert failed["status"] == "failed" and failed["error"] == "boom"


def test_durations_read_as_raylab_run_prints_them():
    for text, seconds in (("1.2s", 1.2), ("12s", 12), ("3m05s", 185), ("1h02m", 3720)):
        assert runs.parse_duration(text) == seconds
        assert runs.format_duration(seconds) == text
    assert runs.parse_duration("?") is None


class _Args:
    rounds, threshold, metric, direction, time, alpha, only, force = 1, 5, None, None, \
        "wall", 0.05, ["variant=x"], False
    speedup = False


def _search(tmp_path, monkeypatch, first_bad: int, skip: set[int],
            n: int = 9) -> tuple[list, object, int]:
    """Bisect.run over n fake commits with a judge in place of the measurement."""
    candidates = [f"{i:040x}" for i in range(1, n + 1)]
    monkeypatch.setattr(bisection.builds, "subject_of", lambda repo, c: "")
    b = bisection.Bisect.__new__(bisection.Bisect)
    b.args, b.out_dir, b.candidates = _Args(), str(tmp_path), candidates
    b.state_path = os.path.join(str(tmp_path), "bisect.json")
    b.state = {"steps": []}
    b.repo, b.caller_points = str(tmp_path), []
    b.good = bisection.Ref("GOOD", "good", "0" * 40, "")
    b.bad = bisection.Ref("BAD", "bad", candidates[-1], "")
    b.cache = type("Cache", (), {"typical_build_s": staticmethod(lambda: 1.0)})()
    measured = []

    def measure(commit, progress):
        i = candidates.index(commit)
        measured.append(i)
        verdict = "skip" if i in skip else ("bad" if i >= first_bad else "good")
        step = {"commit": commit, "index": i, "subject": "", "verdict": verdict, "why": ""}
        b.state["steps"].append(step)
        return step

    b.measure = measure
    b.print_steps = lambda: None
    b.save = lambda **kw: b.state.update(kw)
    code = b.run()
    return measured, b.state.get("first_bad"), code


def test_search_finds_the_first_bad_commit_in_log_steps(tmp_path, monkeypatch):
    for first_bad in range(9):
        measured, found, code = _search(tmp_path, monkeypatch, first_bad, set())
        assert code == 0 and found == f"{first_bad + 1:040x}"
        assert measured[0] == 8 and len(measured) <= 1 + 4  # BAD, then log2(9) rounded up
        assert len(set(measured)) == len(measured)


def test_first_picks_hold_every_step_the_search_can_take(tmp_path, monkeypatch):
    # --build-only builds these ahead: whatever the verdicts, the search's first L steps after
    # BAD are among them, and there are no more than 2^L - 1.
    for n in (1, 2, 3, 9, 86):
        for levels in (1, 2, 3):
            ahead = bisection.first_picks(n, levels)
            assert len(ahead) == len(set(ahead)) <= 2 ** levels - 1
            for first_bad in range(n):
                measured, _, _ = _search(tmp_path, monkeypatch, first_bad, set(), n=n)
                assert set(measured[1:1 + levels]) <= set(ahead), (n, levels, first_bad)


def test_search_steps_around_skipped_commits(tmp_path, monkeypatch):
    measured, found, code = _search(tmp_path, monkeypatch, 6, {3})
    assert code == 0 and found == f"{7:040x}" and 3 in measured
    # A skipped commit just before the first bad one: it may be the one, so both are named.
    measured, found, code = _search(tmp_path, monkeypatch, 4, {3})
    assert code == 0 and found == [f"{4:040x}", f"{5:040x}"]


def test_search_with_a_good_bad_has_nothing_to_find(tmp_path, monkeypatch):
    measured, found, code = _search(tmp_path, monkeypatch, 99, set())
    assert code == 1 and measured == [8]


def _judged_record(samples, metrics=None):
    """A record of these wall-time samples and metrics ({name: (value, unit)}), as loaded."""
    import raylab_results
    raw = _record(samples)
    raw["metrics"] = {"status": "ok", "values": {
        k: {"value": v, "unit": u, "source": []} for k, (v, u) in (metrics or {}).items()}}
    return raylab_results._record(0, raw)


def test_judge_time_and_metric_directions():
    rec = _judged_record
    args = _Args()
    fast = rec([10.0, 10.1, 9.9, 10.0, 10.2, 9.8], {"gld_efficiency": (80.0, "%"),
                                                    "flop_count_dp": (100.0, "")})
    slow = rec([12.0, 12.1, 11.9, 12.0, 12.2, 11.8], {"gld_efficiency": (74.0, "%"),
                                                      "flop_count_dp": (104.0, "")})
    assert bisection.judge(args, fast, slow)["verdict"] == "bad"     # +20%, beyond noise
    args.threshold = 25
    assert bisection.judge(args, fast, slow)["verdict"] == "good"    # +20% < 25%
    args.threshold, args.metric = 5, "gld_efficiency"                   # -6 points, % unit
    assert bisection.judge(args, fast, slow)["verdict"] == "bad"
    args.direction = "lower"
    assert bisection.judge(args, fast, slow)["verdict"] == "good"
    args.direction, args.metric = None, "flop_count_dp"                 # +4%, lower is better
    assert bisection.judge(args, fast, slow)["verdict"] == "good"
    args.threshold = 3
    assert bisection.judge(args, fast, slow)["verdict"] == "bad"
    args.metric = "achieved_occupancy"
    with pytest.raises(bisection.BenchError, match="no achieved_occupancy"):
        bisection.judge(args, fast, slow)


def test_judge_with_speedup_looks_for_the_gain():
    rec = _judged_record
    args = _Args()
    args.speedup = True
    slow = rec([12.0, 12.1, 11.9, 12.0, 12.2, 11.8], {"gld_efficiency": (74.0, "%")})
    fast = rec([10.0, 10.1, 9.9, 10.0, 10.2, 9.8], {"gld_efficiency": (80.0, "%")})
    v = bisection.judge(args, slow, fast)                            # -17%, beyond noise
    assert v["verdict"] == "bad" and "faster by more than 5" in v["why"]
    assert bisection.judge(args, fast, slow)["verdict"] == "good"    # a slowdown is no gain
    assert bisection.judge(args, slow, slow)["verdict"] == "good"
    args.threshold = 25
    v = bisection.judge(args, slow, fast)
    assert v["verdict"] == "good" and "faster, but by less than 25" in v["why"]
    args.threshold, args.metric = 5, "gld_efficiency"                   # +6 points
    assert bisection.judge(args, slow, fast)["verdict"] == "bad"
    assert bisection.judge(args, fast, slow)["verdict"] == "good"


def test_a_state_from_before_speedup_resumes(tmp_path):
    b = bisection.Bisect.__new__(bisection.Bisect)
    b.args, b.out_dir = _Args(), str(tmp_path)
    b.state_path = os.path.join(str(tmp_path), "bisect.json")
    b.state = {"schema": bisection.STATE_SCHEMA, **{k: None for k in bisection.Bisect.KEYS},
               "speedup": False, "steps": []}
    old = {k: v for k, v in b.state.items() if k != "speedup"}
    old["steps"] = [{"commit": "a" * 40, "verdict": "good"}]
    with open(b.state_path, "w", encoding="utf-8") as f:
        json.dump(old, f)
    b.restore()
    assert len(b.state["steps"]) == 1
    b.state["speedup"] = True  # but a slowdown's state is not a speed-up's
    with pytest.raises(bisection.BenchError, match="speedup"):
        b.restore()
