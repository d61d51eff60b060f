"""scripts/device-session.sh without a device: its steps run in `bash -c`, so every helper a step
calls must be exported to it, and every step the header lists must exist. A device call that
finds out otherwise has spent its minutes on nothing; these run the script's own code here, with
a stand-in raylab that records what it is asked to do."""

import json
import os
import re
import shutil
import stat
import subprocess

from conftest import ROOT

SCRIPT = os.path.join(ROOT, "scripts", "device-session.sh")

# Answers `info` (the script's check that the carried binary runs) and writes whatever file a
# `-o`/`--json` names, so the step goes on as it would on the device.
STAND_IN = """#!/usr/bin/env bash
echo "$*" >>"$RAYLAB_STAND_IN_LOG"
prev=
for a in "$@"; do
  case $prev in -o|--json) mkdir -p "$(dirname "$a")"; echo '{}' >"$a" ;; esac
  prev=$a
done
exit 0
"""


def script_text():
    with open(SCRIPT, encoding="utf-8") as f:
        return f.read()


def test_every_function_the_steps_call_is_exported():
    text = script_text()
    defined = set(re.findall(r"^([a-z_]+)\(\) \{", text, re.M))
    exported = set()
    for line in re.findall(r"^export -f (.*)$", text, re.M):
        exported |= set(line.split())
    assert "run_step" in defined and defined <= exported, sorted(defined - exported)


def test_every_listed_step_has_a_case_and_every_case_is_listed():
    text = script_text()
    # The list of steps starts at its first, check (the lines above it are the usage).
    header = "#   check" + text.split("set -uo pipefail")[0].split("#   check", 1)[1]
    listed = set(re.findall(r"^#   ([a-z0-9-]+)\s", header, re.M))
    body = text.split("run_step() {")[1].split("\n}\n")[0]
    cases = set(re.findall(r"^    ([a-z0-9-]+)\)", body, re.M))
    assert listed == cases, (sorted(listed - cases), sorted(cases - listed))


def test_a_step_runs_with_the_helpers_it_calls(tmp_path):
    # advisor-minblocks calls paper_point_spec inside the step's own bash: a helper left out of
    # `export -f` is "command not found" there, and the step fails on the device.
    tree = tmp_path / "tree"
    (tree / "scripts").mkdir(parents=True)
    shutil.copy(SCRIPT, tree / "scripts")
    (tree / "scripts" / "use-device-debs.sh").write_text("")
    (tree / ".prebuilt").mkdir()
    raylab = tree / ".prebuilt" / "raylab"
    raylab.write_text(STAND_IN)
    raylab.chmod(raylab.stat().st_mode | stat.S_IXUSR)
    log = tmp_path / "raylab.log"
    out = tmp_path / "out"
    env = {**os.environ, "OUT": str(out), "RAYLAB_STAND_IN_LOG": str(log)}
    p = subprocess.run(["bash", str(tree / "scripts" / "device-session.sh"),
                        "advisor-minblocks:60"], cwd=tree, env=env, capture_output=True,
                       text=True, timeout=120, check=False)
    print(p.stdout, p.stderr)
    assert "advisor-minblocks: exit 0" in (out / "summary.txt").read_text()
    calls = log.read_text().splitlines()
    runs = [c for c in calls if c.startswith("run ")]
    assert len(runs) == 2 and "advise" in calls[-1].split()[0]
    spec_path = runs[0].split()[1]
    # The spec the step wrote for itself is the paper's point on cuda-bvh.
    subprocess.run(["tar", "xzf", str(out / "advisor-minblocks.tgz"), "-C", str(tmp_path)],
                   check=True)
    with open(tmp_path / os.path.basename(spec_path), encoding="utf-8") as f:
        spec = json.load(f)
    assert spec["axes"]["variant"] == "cuda-bvh" and spec["axes"]["resolution"] == "1280x720"
