"""raylab slurm submit|status|resubmit against a real Slurm: scripts/slurm-local.sh starts munged,
slurmctld and slurmd on this machine (as root) for the module, and every job here goes through
them. A CPU spec in 3 shards gives, after the merge job, the points and images of a local run;
an array task cancelled mid-point loses only that point, which the merge job reports and a
resubmission completes; --dry-run is stable and sbatch --test-only accepts its scripts.

The Slurm tests skip, saying why, only where slurm-local.sh says Slurm cannot run here (exit 3:
not root, or slurm-wlm / munge not installed); RAYLAB_REQUIRE_SLURM=1 (.ci/run) makes that a
failure. The tests without a Slurm (a typo refused, the scripts' shape) always run."""

import glob
import json
import os
import re
import shutil
import subprocess
import tempfile
import time

import pytest

from conftest import DATA, ROOT

RAYLAB_BIN = os.environ.get("RAYLAB_BIN")
pytestmark = pytest.mark.skipif(not RAYLAB_BIN, reason="RAYLAB_BIN is not set (path to the "
                                                       "built raylab binary)")
SPEC = os.path.join(DATA, "specs", "tiny-sweep.json")
GPU_SPEC = os.path.join(DATA, "specs", "slurm-gpu.json")
GOLDEN = os.path.join(DATA, "golden", "slurm-dry-run.txt")
SLURM_LOCAL = os.path.join(ROOT, "scripts", "slurm-local.sh")
POINTS = 12
STALL_HOOK = "RAYLAB_TEST_POINT_STALL_ON"  # experiments/point_runner.h
JOB_TIMEOUT_S = 240


def raylab(*args, env=None, cwd=None):
    return subprocess.run([RAYLAB_BIN, *args], capture_output=True, text=True, timeout=300,
                          env=env or os.environ, cwd=cwd)


def dry_run_ids(*extra):
    p = raylab("run", SPEC, "--dry-run", *extra)
    assert p.returncode == 0, p.stderr
    return re.findall(r"(scene=\S+)$", p.stdout, re.MULTILINE)


class LocalSlurm:
    def __init__(self, folder, env):
        self.folder = folder
        self.env = env

    def run(self, *argv):
        return subprocess.run(list(argv), capture_output=True, text=True, timeout=60,
                              env=self.env)

    def state(self, job):
        p = self.run("squeue", "--noheader", "--array", "--states=all", f"--jobs={job}",
                     "--format=%T")
        return p.stdout.split()[0] if p.returncode == 0 and p.stdout.split() else None

    def wait_ended(self, job, timeout=JOB_TIMEOUT_S):
        deadline = time.time() + timeout
        while time.time() < deadline:
            state = self.state(job)
            if state and state not in ("PENDING", "RUNNING", "CONFIGURING", "COMPLETING"):
                return state
            time.sleep(0.5)
        pytest.fail(f"job {job} did not end within {timeout} s\n{self.diagnostics()}")

    def diagnostics(self):
        out = [self.run("squeue", "--states=all", "--array").stdout]
        for log in sorted(glob.glob(os.path.join(self.folder, "log", "*.log"))):
            with open(log, errors="replace") as f:
                out.append(f"--- {log}\n" + "".join(f.readlines()[-20:]))
        return "\n".join(out)


@pytest.fixture(scope="module")
def slurm():
    folder = tempfile.mkdtemp(prefix="raylab-slurm-")  # short: munge's socket path is limited
    env = dict(os.environ, RAYLAB_SLURM_LOCAL=folder)
    start = time.time()
    p = subprocess.run([SLURM_LOCAL, "start"], capture_output=True, text=True, timeout=120,
                       env=env)
    if p.returncode == 3:
        shutil.rmtree(folder, ignore_errors=True)
        if os.environ.get("RAYLAB_REQUIRE_SLURM") == "1":
            pytest.fail("RAYLAB_REQUIRE_SLURM=1 but Slurm cannot run here: " + p.stderr)
        pytest.skip("no local Slurm: " + p.stderr.strip())
    assert p.returncode == 0, f"slurm-local.sh start failed:\n{p.stdout}\n{p.stderr}"
    match = re.search(r"export SLURM_CONF=(\S+)", p.stdout)
    assert match, p.stdout
    env["SLURM_CONF"] = match.group(1)
    print(f"local Slurm up in {time.time() - start:.1f} s")
    yield LocalSlurm(folder, env)
    subprocess.run([SLURM_LOCAL, "stop"], capture_output=True, text=True, timeout=60, env=env)
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The sweep run here, in one process: what the cluster must reproduce."""
    path = tmp_path_factory.mktemp("local") / "local.json"
    p = raylab("run", SPEC, "-o", str(path))
    assert p.returncode == 0, p.stderr
    return path, json.loads(path.read_text())


def submitted_ids(stdout):
    m = re.search(r"submitted array job (\d+) \(tasks (\S+)\) and merge job (\d+)", stdout)
    assert m, stdout
    return int(m.group(1)), int(m.group(3))


def image_bytes(results_path, record):
    with open(os.path.join(os.path.dirname(results_path), record["image"]), "rb") as f:
        return f.read()


def status_json(slurm, results):
    p = raylab("slurm", "status", str(results), "--json", env=slurm.env)
    assert p.returncode in (0, 1), p.stderr
    return p.returncode, json.loads(p.stdout)


def merge_log(results_dir, job):
    path = os.path.join(results_dir, "sweep.slurm", "logs", f"merge-{job}.out")
    if not os.path.isfile(path):
        return f"(no {path})"
    with open(path) as f:
        return f.read()


def assert_same_as_local(results, local_run):
    local_path, local_doc = local_run
    doc = json.loads(results.read_text())
    local = {r["id"]: r for r in local_doc["records"]}
    assert [r["id"] for r in doc["records"]] == [r["id"] for r in local_doc["records"]]
    for r in doc["records"]:
        assert r["status"] == "ok", r["error"]
        # The same image, bit for bit: the same build, renderer, seed and settings.
        assert image_bytes(results, r) == image_bytes(local_path, local[r["id"]]), r["id"]
    return doc


def test_three_shards_on_slurm_equal_a_local_run(slurm, local_run, tmp_path):
    results = tmp_path / "sweep.json"
    p = raylab("slurm", "submit", SPEC, "-o", str(results), "--shards", "3", env=slurm.env,
               cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    array, merge = submitted_ids(p.stdout)
    assert slurm.wait_ended(merge) == "COMPLETED", merge_log(tmp_path, merge)
    for task in (1, 2, 3):
        assert slurm.state(f"{array}_{task}") == "COMPLETED"

    doc = assert_same_as_local(results, local_run)
    assert doc["complete"] is True
    assert doc["merged"]["missing"] == []
    for r in doc["records"]:
        # Where it ran: the array, the task, the task's own job id, the node.
        assert r["slurm"]["array_job_id"] == array
        assert r["slurm"]["array_task_id"] in (1, 2, 3)
        assert isinstance(r["slurm"]["job_id"], int)
        assert r["slurm"]["node"]
    contributed = sorted(j["array_task_id"] for i in doc["merged"]["inputs"] for j in i["slurm"])
    assert contributed == [1, 2, 3]
    assert (tmp_path / "sweep-report" / "report.html").is_file(), os.listdir(tmp_path)

    code, st = status_json(slurm, results)
    assert code == 0
    assert [t["state"] for t in st["tasks"]] == ["COMPLETED"] * 3
    assert [t["done"] for t in st["tasks"]] == [4, 4, 4]
    assert st["missing"] == 0 and st["failed_tasks"] == []
    assert "points: 12 done, 0 failed, 0 missing" in merge_log(tmp_path, merge)


def test_a_cancelled_task_loses_its_point_and_a_resubmission_completes_the_set(
        slurm, local_run, tmp_path):
    # Task 2 stalls on its last point (a test hook) until Slurm cancels it there.
    stalled = dry_run_ids("--shard", "2/3")[-1]
    results = tmp_path / "sweep.json"
    p = raylab("slurm", "submit", SPEC, "-o", str(results), "--shards", "3",
               env=dict(slurm.env, **{STALL_HOOK: stalled}), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    array, merge = submitted_ids(p.stdout)
    deadline = time.time() + JOB_TIMEOUT_S
    logs = str(tmp_path / "sweep.slurm" / "logs" / f"task-2-{array}.out")
    while not (os.path.isfile(logs) and f"stalling on {stalled}" in open(logs).read()):
        assert time.time() < deadline, f"task 2 never reached its last point\n{slurm.diagnostics()}"
        time.sleep(0.3)
    # While it runs, nothing may start a second writer of its part (tasks 1 and 3 may be
    # queued or running too).
    p = raylab("slurm", "submit", SPEC, "-o", str(results), "--shards", "3", "--resume",
               env=slurm.env, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert re.search(rf"task [123] is (RUNNING|PENDING) \(job {array}_[123]\)", p.stderr), p.stderr
    p = raylab("slurm", "resubmit", str(results), "--tasks", "2", env=slurm.env, cwd=tmp_path)
    assert p.returncode == 2 and f"task 2 is RUNNING (job {array}_2)" in p.stderr, p.stderr
    assert slurm.run("scancel", f"{array}_2").returncode == 0

    # The merge job runs all the same, merges what there is and says what is missing.
    assert slurm.wait_ended(merge) == "FAILED", merge_log(tmp_path, merge)
    assert slurm.state(f"{array}_2") == "CANCELLED"
    doc = json.loads(results.read_text())
    assert doc["complete"] is False
    assert doc["merged"]["missing"] == [stalled]
    assert len(doc["records"]) == POINTS - 1
    log = merge_log(tmp_path, merge)
    assert "1 point(s) are in no input" in log, log
    assert re.search(r"^\s+2\s+CANCELLED\s", log, re.MULTILINE), log
    resubmit = f"raylab slurm resubmit {results} --tasks 2"
    assert resubmit in log, log

    code, st = status_json(slurm, results)
    assert code == 1
    assert st["failed_tasks"] == [2]
    assert st["tasks"][1]["state"] == "CANCELLED" and st["tasks"][1]["missing"] == 1
    assert [t["missing"] for t in st["tasks"]] == [0, 1, 0]

    # Resubmitted (without the hook), task 2 resumes its part: only the lost point runs.
    p = raylab(*resubmit.split()[1:], env=slurm.env, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    array2, merge2 = submitted_ids(p.stdout)
    assert slurm.wait_ended(merge2) == "COMPLETED", merge_log(tmp_path, merge2)
    doc = assert_same_as_local(results, local_run)
    assert doc["complete"] is True and doc["merged"]["missing"] == []
    by_id = {r["id"]: r for r in doc["records"]}
    assert by_id[stalled]["slurm"]["array_job_id"] == array2
    assert sum(r["slurm"]["array_job_id"] == array2 for r in doc["records"]) == 1
    code, st = status_json(slurm, results)
    assert code == 0 and st["tasks"][1]["state"] == "COMPLETED"
    assert st["array_job_id"] == array2 and st["merge_state"] == "COMPLETED"


def dry_run(results, spec=SPEC, *extra, cwd):
    p = raylab("slurm", "submit", spec, "-o", str(results), "--shards", "3", "--dry-run", *extra,
               cwd=cwd)
    assert p.returncode == 0, p.stderr
    return p.stdout


def with_stable_paths(text, folder):
    """`text` with this machine's paths (the binary, the spec, the temporary folder) written as
    @RAYLAB@, @SPEC@ and @DIR@, so it compares with the golden file on any machine."""
    for path, name in ((os.path.realpath(RAYLAB_BIN), "@RAYLAB@"), (SPEC, "@SPEC@"),
                       (str(folder), "@DIR@")):
        text = text.replace(path, name)
    return text


def test_dry_run_is_stable_and_submits_nothing(tmp_path):
    results = tmp_path / "sweep.json"
    first = dry_run(results, SPEC, "--partition", "debug", "--time", "00:10:00", cwd=tmp_path)
    second = dry_run(results, SPEC, "--partition", "debug", "--time", "00:10:00", cwd=tmp_path)
    assert first == second
    assert not (tmp_path / "sweep.slurm" / "submissions.json").exists()
    assert not (tmp_path / "sweep.parts").exists()
    text = with_stable_paths(first, tmp_path)
    if os.environ.get("RAYLAB_UPDATE_GOLDEN") == "1":
        with open(GOLDEN, "w") as f:
            f.write(text)
    with open(GOLDEN) as f:
        assert text == f.read(), "the dry run changed: RAYLAB_UPDATE_GOLDEN=1 rewrites it"
    # What it prints is what it wrote.
    for name in ("array.sbatch", "merge.sbatch"):
        script = (tmp_path / "sweep.slurm" / name).read_text()
        assert script in first
        assert os.access(tmp_path / "sweep.slurm" / name, os.X_OK)


def test_dry_run_scripts_pass_sbatch_test_only(slurm, tmp_path):
    results = tmp_path / "sweep.json"
    dry_run(results, SPEC, "--extra-sbatch", "--nice=10", cwd=tmp_path)
    for name in ("array.sbatch", "merge.sbatch"):
        p = slurm.run("sbatch", "--test-only", str(tmp_path / "sweep.slurm" / name))
        assert p.returncode == 0, f"{name}: {p.stderr}"
        assert "to start at" in p.stderr, p.stderr
    assert slurm.run("squeue", "--noheader", "--states=PENDING,RUNNING").stdout.strip() == ""


def test_gpu_specs_ask_for_gpus(tmp_path):
    out = dry_run(tmp_path / "sweep.json", GPU_SPEC, "--gpus-per-task", "2", cwd=tmp_path)
    array, merge = out.split("==> ")[1:3]
    assert "#SBATCH --gres=gpu:2\n" in array and "--devices all" in array
    assert "--gres" not in merge
    out = dry_run(tmp_path / "cpu.json", SPEC, cwd=tmp_path)
    assert "--gres" not in out and "CPU only" in out


def test_a_variant_no_build_knows_is_refused_before_anything_is_submitted(tmp_path):
    spec = tmp_path / "typo.json"
    doc = json.loads(re.sub(r"^//.*$", "", open(SPEC).read(), flags=re.MULTILINE))
    doc["axes"]["variant"] = ["cpu-baseline", "cpu-nope"]
    spec.write_text(json.dumps(doc))
    for args in (["slurm", "submit", str(spec), "-o", str(tmp_path / "r.json"), "--shards", "2"],
                 ["run", str(spec), "-o", str(tmp_path / "r.json")]):
        p = raylab(*args, cwd=tmp_path)
        assert p.returncode == 2, p.stderr
        assert "unknown variant 'cpu-nope' (did you mean cpu-omp?)" in p.stderr, p.stderr
    assert not (tmp_path / "r.slurm").exists() and not (tmp_path / "r.json").exists()
