"""profiling/validation/source_validation.py, the report of scripts/validate-source.sh: ncu's
pages (the cuda,sass source page and the SASS view) are read as ncu prints them, instructions
are compared PC by PC and, per line, grouped by raylab's line of each PC on both sides, ncu's
source-page rows (which add the inlined callees listed under a call site) at ncu's own level,
and the checks pass or fail as the script promises: every PC's and every line's instructions
and divergent branch targets exactly equal, the same five most-sampled lines, shares within 5
points, exit 2 naming what is wrong with the input. Fixtures: data/source_validation/
(make_fixtures.py writes them); the recorded H100 run is test_source_validation_h100.py's."""

import copy
import csv
import io
import json
import os
import shutil

import pytest

from conftest import DATA

import source_validation as sv  # noqa: E402

FIXTURES = os.path.join(DATA, "source_validation")
VARIANT = "cuda-fixed"
KERNEL_FILE = "renderers/cuda/cuda_fixed.cu"
TRACER = "renderers/core/tracer.h"
INTERSECT = "renderers/core/intersect.h"
RNG = "renderers/core/rng.h"


def fixture(name):
    with open(os.path.join(FIXTURES, f"{VARIANT}.{name}")) as f:
        return f.read()


def raylab():
    return json.loads(fixture("raylab.json"))


def line_of(doc, file, number):
    (line,) = [x for x in doc["kernels"][0]["lines"] if x["file"] == file and x["line"] == number]
    return line


def run(tmp_path, doc=None, source=None, sass=None, extra=()):
    """Writes the work folder (the fixtures unless given) and runs the report: (exit status,
    report text)."""
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    (work / f"{VARIANT}.raylab.json").write_text(json.dumps(doc if doc is not None else raylab()))
    (work / f"{VARIANT}.source.csv").write_text(source if source is not None else
                                                 fixture("source.csv"))
    if sass is False:
        (work / f"{VARIANT}.sass.csv").unlink(missing_ok=True)
    else:
        (work / f"{VARIANT}.sass.csv").write_text(sass if sass is not None else
                                                   fixture("sass.csv"))
    report = tmp_path / "report.md"
    status = sv.main(["--work", str(work), "--report", str(report), *extra, VARIANT])
    return status, report.read_text()


def verdict_row(report):
    (row,) = [r for r in report.splitlines() if r.startswith(f"| {VARIANT} |")]
    return [c.strip() for c in row.strip("|").split("|")][1:]


CHECK_KEYS = [key for key, _ in sv.CHECKS]


def cell(report, key):
    return verdict_row(report)[CHECK_KEYS.index(key)]


def test_equal_data_passes(tmp_path):
    status, report = run(tmp_path)
    assert status == 0, report
    assert report.startswith("# Source-level validation")
    assert "**Verdict: PASS**" in report.splitlines()[2]
    assert all(c.startswith("pass") for c in verdict_row(report)), verdict_row(report)
    assert cell(report, "pc") == ("pass (11 PCs, warp and thread instructions, and the kernel "
                                  "total, 200,000 in all; 1 more on no raylab line, 1,000 "
                                  "executed, raylab's unattributed)")
    assert cell(report, sv.INST) == "pass (7 lines, 199,000 in all)"
    assert cell(report, sv.DIVERGENT) == "pass (2 lines, 127 in all)"
    assert cell(report, "page") == ("pass (9 line rows; every PC under raylab's line, 6 also "
                                    "under call-site lines)")


def test_the_fixture_files_are_what_the_generator_writes(tmp_path):
    """make_fixtures.py is the source of the committed fixtures."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "make_source_fixtures", os.path.join(FIXTURES, "make_fixtures.py"))
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert gen.source_csv() == fixture("source.csv")
    assert gen.sass_csv() == fixture("sass.csv")
    assert gen.raylab_json() == raylab()


def test_one_line_off_by_one_instruction_fails_and_names_that_line(tmp_path):
    """raylab's line counter off its own PCs' counts: the per-line check fails, the per-PC
    one still passes (the per-PC arrays are untouched)."""
    doc = raylab()
    line_of(doc, INTERSECT, 42)["counters"][sv.INST] += 1
    status, report = run(tmp_path, doc)
    assert status == 1
    assert cell(report, sv.INST) == ("FAIL (1 differ, of 7 lines; first "
                                     "renderers/core/intersect.h:42)")
    assert cell(report, sv.DIVERGENT).startswith("pass")
    assert cell(report, "pc").startswith("pass")
    assert "| renderers/core/intersect.h:42 | const float disc = b * b - c; | 100,001 | " \
           "100,000 | 1 |" in report
    assert "**Verdict: FAIL**" in report


def test_a_divergent_branch_target_off_fails_and_names_that_line(tmp_path):
    doc = raylab()
    line_of(doc, INTERSECT, 47)["counters"][sv.DIVERGENT] -= 1
    status, report = run(tmp_path, doc)
    assert status == 1
    assert "renderers/core/intersect.h:47" in cell(report, sv.DIVERGENT)
    assert cell(report, sv.INST).startswith("pass")


def test_one_pc_off_fails_per_pc_and_on_ncus_source_page(tmp_path):
    """One PC's count in raylab's per-PC array: the per-PC check names it, and ncu's source-page
    rows that list it (the innermost line and both call sites above it) no longer add up."""
    doc = raylab()
    line = line_of(doc, INTERSECT, 42)
    line["pc_inst_executed"][line["pc_offsets"].index(0x40)] += 1
    status, report = run(tmp_path, doc)
    assert status == 1
    assert cell(report, "pc").startswith("FAIL (1 differ, of 11 PCs")
    assert cell(report, "pc").endswith("first PC 0x40)")
    assert "| 0x40 | FFMA R5, R6, R6, -R7 | renderers/core/intersect.h:42 | instructions | " \
           "50,001 | 50,000 |" in report
    assert cell(report, "page") == ("FAIL (3 of 9 line rows differ; first "
                                    "renderers/core/intersect.h:42)")
    assert cell(report, sv.INST).startswith("pass")  # the line counter itself agrees


def test_a_kernel_total_off_fails_even_when_every_line_agrees(tmp_path):
    """PCs without line information count in the kernel's total against ncu's SASS view."""
    doc = raylab()
    doc["kernels"][0]["totals"][sv.INST] += 5
    status, report = run(tmp_path, doc)
    assert status == 1
    assert cell(report, "pc").endswith("first kernel total over all PCs)")
    assert cell(report, sv.INST).startswith("pass")
    assert "|  | kernel total over all PCs | (no line) | instructions | 200,005 | 200,000 |" \
        in report
    # Without the SASS view there is no total to compare.
    status, report = run(tmp_path, doc, sass=False)
    assert status == 0, report


def test_a_top_five_set_that_differs_fails(tmp_path):
    doc = raylab()
    # tracer.h:88 (8% in ncu) overtakes cuda_fixed.cu:22 (10%): each share moves 3 points.
    line_of(doc, TRACER, 88)["samples"] = 1100
    line_of(doc, KERNEL_FILE, 22)["samples"] = 700
    status, report = run(tmp_path, doc)
    assert status == 1
    top = cell(report, "top")
    assert top.startswith("FAIL")
    assert "raylab only: renderers/core/tracer.h:88" in top
    assert "ncu only: renderers/cuda/cuda_fixed.cu:22" in top
    assert cell(report, "shares").startswith("pass (max 3.00 pt)")


@pytest.mark.parametrize("samples, ok, worst", [(3600, False, "6.00"), (3400, True, "4.00")])
def test_a_share_six_points_off_fails_four_points_passes(tmp_path, samples, ok, worst):
    doc = raylab()
    # intersect.h:42 holds 30% of ncu's samples; the 6th line gives up what it gains, so the
    # total stays 10000 and the top five stays the same set.
    line_of(doc, INTERSECT, 42)["samples"] = samples
    line_of(doc, TRACER, 88)["samples"] = 800 - (samples - 3000)
    status, report = run(tmp_path, doc)
    assert status == (0 if ok else 1), report
    assert cell(report, "top") == "pass"
    assert cell(report, "shares") == f"{'pass' if ok else 'FAIL'} (max {worst} pt)"


def drop_column(text, name):
    rows = list(csv.reader(io.StringIO(text)))
    header = next(r for r in rows if name in r)
    i = header.index(name)
    out = io.StringIO()
    writer = csv.writer(out, quoting=csv.QUOTE_ALL, lineterminator="\n")
    for r in rows:
        writer.writerow(r[:i] + r[i + 1:] if len(r) == len(header) else r)
    return out.getvalue()


@pytest.mark.parametrize("column", ["Divergent Branches", "Instructions Executed",
                                    "Warp Stall Sampling (All Samples)", "Line No"])
def test_a_csv_missing_a_required_column_exits_2_naming_it(tmp_path, capsys, column):
    source = drop_column(fixture("source.csv"), column)
    if column == "Warp Stall Sampling (All Samples)":
        source = drop_column(source, "# Samples")  # the fallback column of the same counts
    status, report = run(tmp_path, source=source)
    assert status == 2
    err = capsys.readouterr().err
    for text in (err, report):
        assert f"no column '{column}'" in text
        assert "cuda-fixed.source.csv" in text
    assert "**Verdict: BAD INPUT**" in report


def test_ncu_output_without_a_table_exits_2_quoting_ncus_error(tmp_path, capsys):
    status, report = run(tmp_path, source="==PROF== Connected to process 1\n"
                                          "==ERROR== The application returned an error code (1)\n")
    assert status == 2
    assert "no source-page table" in report and "==ERROR== The application returned" in report


def test_a_raylab_file_that_is_not_a_source_profile_exits_2_naming_it(tmp_path, capsys):
    doc = raylab()
    doc["schema"] = "raylab-results"
    status, report = run(tmp_path, doc)
    assert status == 2
    assert "cuda-fixed.raylab.json: not a raylab source profile" in capsys.readouterr().err


def test_a_variant_the_script_could_not_run_is_bad_input(tmp_path):
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / f"{VARIANT}.error").write_text("ncu failed: ==ERROR== ERR_NVGPUCTRPERM\n")
    status, report = run(tmp_path)
    assert status == 2
    assert "could not run it: ncu failed: ==ERROR== ERR_NVGPUCTRPERM" in report


def test_raylab_sampling_unavailable_fails_the_sampling_checks(tmp_path):
    doc = raylab()
    doc["sampling"].update(status="unavailable", reason="another profiler holds the device")
    status, report = run(tmp_path, doc)
    assert status == 1
    assert "another profiler holds the device" in cell(report, "top")
    assert cell(report, sv.INST).startswith("pass")


def test_few_samples_are_not_judged(tmp_path):
    status, report = run(tmp_path, extra=["--min-samples", "20000"])
    assert status == 0
    assert cell(report, "top").startswith("n/a")


def test_an_inlined_instruction_is_on_raylabs_line_and_ncus_rows_add_its_call_sites():
    """ncu lists an inlined instruction under several lines; per line both tools' PCs go on
    raylab's line, and ncu's rows, which add the callees, are checked at ncu's own level."""
    launches = sv.parse_ncu_source(fixture("source.csv"), "source.csv")
    assert len(launches) == 1
    # ncu lists the FFMA of intersect.h:42 under that line and both call sites above it.
    ffma = launches[0].sass["0x7f3a2c6e0a40"]
    assert [line for _, line in ffma["locs"]] == [30, 42, 88]
    assert ffma["text"] == "FFMA R5, R6, R6, -R7"
    rk = raylab()["kernels"][0]
    files = [x["file"] for x in rk["lines"]]
    ours = sv.raylab_pcs(rk, "r.json")
    assert ours[0x40]["loc"] == (INTERSECT, 42)
    page = sv.source_page_check(launches, [sv.launch_base(launches[0])], ours,
                                lambda f: sv.match_file(f, files, "x"))
    assert page["missing"] == [] and page["rows"] == []
    assert page["several"] == 6 and page["pcs"] == 11 and page["compared"] == 9
    # cuda_fixed.cu:30's row: its own MOV and everything inlined under it; tracer.h:95 has
    # no instruction of its own, only rng.h:17's.
    assert page["inclusive"][(KERNEL_FILE, 30)] == (195000, 195000)
    assert page["inclusive"][(TRACER, 95)] == (40000, 40000)
    assert (TRACER, 95) not in {(x["file"], x["line"]) for x in rk["lines"]}
    assert launches[0].line_rows[("/work/main/renderers/cuda/cuda_fixed.cu", 30)]["values"][
        sv.INST] == 195000


def test_a_pc_that_ncu_lists_off_raylabs_line_fails_the_source_page_check(tmp_path):
    """raylab's PC-to-line mapping against ncu's: move the FFMA to a line ncu does not list it
    under (the per-line counts are moved with it, so only the mapping is wrong)."""
    doc = raylab()
    src, dst = line_of(doc, INTERSECT, 42), line_of(doc, INTERSECT, 47)
    i = src["pc_offsets"].index(0x40)
    for key in ("pc_offsets", "pc_inst_executed", "pc_thread_inst_executed"):
        dst[key].append(src[key].pop(i))
    dst["counters"][sv.INST] += 50000
    src["counters"][sv.INST] -= 50000
    status, report = run(tmp_path, doc)
    assert status == 1
    assert cell(report, "pc").startswith("pass")
    assert cell(report, "page").startswith("FAIL (1 PC(s) not under raylab's line on ncu's "
                                           "page; first PC 0x40 on renderers/core/intersect.h:47")


def test_a_table_with_a_file_column_reads_the_same(tmp_path):
    """The layout with the file on every row instead of a row per file block."""
    rows = list(csv.reader(io.StringIO(fixture("source.csv"))))
    out = [["Function Name", "raylab::(anonymous namespace)::render_fixed(const "
                              "raylab::SceneView *, raylab::PixelJob)"]]
    header_done, current = False, None
    for r in rows:
        if r[0] == "File Path":
            current = r[1]
        elif r[0] == "Line No":
            if not header_done:
                out.append(["File", *r])
                header_done = True
        elif r[0] not in ("Function Name",) and not r[0].startswith("=="):
            out.append([current, *r])
    text = io.StringIO()
    csv.writer(text, quoting=csv.QUOTE_ALL, lineterminator="\n").writerows(out)
    status, report = run(tmp_path, source=text.getvalue())
    assert status == 0, report


def twice(doc):
    """raylab's profile of a frame that launches the kernel twice: every count doubled."""
    doc = copy.deepcopy(doc)
    k = doc["kernels"][0]
    for line in k["lines"]:
        line["counters"] = {c: 2 * v for c, v in line["counters"].items()}
        line["samples"] *= 2
        line["pc_inst_executed"] = [2 * v for v in line["pc_inst_executed"]]
        line["pc_thread_inst_executed"] = [2 * v for v in line["pc_thread_inst_executed"]]
    k["totals"] = {c: 2 * v for c, v in k["totals"].items()}
    k["unattributed"]["counters"] = {c: 2 * v for c, v in k["unattributed"]["counters"].items()}
    return doc


def test_two_launches_of_a_kernel_are_summed_not_merged(tmp_path):
    """Two launches list the same addresses: a file block coming again starts the next
    launch, whose counts add to the first's."""
    source = fixture("source.csv")
    sass = fixture("sass.csv")
    status, report = run(tmp_path, twice(raylab()), source=source + source, sass=sass + sass)
    assert status == 0, report
    assert "2 launches" in report
    # Read as one launch, the doubled profile would be off on every line.
    status, report = run(tmp_path, twice(raylab()), source=source, sass=sass)
    assert status == 1


def test_conflicting_rows_of_one_address_are_bad_input():
    text = fixture("source.csv").replace(
        '"","","0x7f3a2c6e0a40","      FFMA R5, R6, R6, -R7","1,800"',
        '"","","0x7f3a2c6e0a40","      FFMA R5, R6, R6, -R7","1,801"', 1)
    with pytest.raises(sv.BadInput, match="0x7f3a2c6e0a40.*listed twice with different"):
        sv.parse_ncu_source(text, "source.csv")


def test_files_match_by_path_suffix():
    ours = ["renderers/core/intersect.h", "renderers/cuda/cuda_fixed.cu", "tests/a/common.h",
            "tests/b/common.h", "/usr/local/cuda/include/sm_30_intrinsics.hpp"]
    assert sv.match_file("/work/main/renderers/core/intersect.h", ours, "x") == ours[0]
    assert sv.match_file("intersect.h", ours, "x") == ours[0]
    assert sv.match_file("/w/build/gpu/../../renderers/cuda/cuda_fixed.cu", ours, "x") == ours[1]
    assert sv.match_file("C:\\w\\renderers\\core\\intersect.h", ours, "x") == ours[0]
    assert sv.match_file("/usr/local/cuda/include/sm_30_intrinsics.hpp", ours, "x") == ours[4]
    assert sv.match_file("/w/tests/b/common.h", ours, "x") == ours[3]
    assert sv.match_file("/w/other.h", ours, "x") == "/w/other.h"  # no raylab line there
    assert sv.match_file("core/intersect2.h", ours, "x") == "core/intersect2.h"
    with pytest.raises(sv.BadInput, match="common.h.*equally"):
        sv.match_file("common.h", ours, "x")


def test_kernels_match_by_mangled_name_name_or_identifier():
    ours = [{"name": "render_fixed", "function": "_ZN6raylab12_GLOBAL__N_112render_fixedEv"},
            {"name": "render_bvh<3u, 0, 64u>",
             "function": "_ZN6raylab10render_bvhILj3ELi0ELj64EEEvv"},
            {"name": "render_bvh<7u, 0, 64u>",
             "function": "_ZN6raylab10render_bvhILj7ELi0ELj64EEEvv"},
            {"name": "refit", "function": "_ZN6raylab5refitEjPNS_7BvhNodeEPKjPj"},
            {"name": "render_shared", "function": "_ZN6raylab13render_sharedEv"}]
    ncu = ["raylab::(anonymous namespace)::render_fixed(const raylab::SceneView *, "
           "raylab::PixelJob)",
           "void raylab::(anonymous namespace)::render_bvh<3u, 0, 64u>(raylab::PixelJob)",
           "_ZN6raylab10render_bvhILj7ELi0ELj64EEEvv", "refit",
           "void raylab::render_shared<>(int)"]
    assert sv.match_kernels(ours, ncu) == {
        "render_fixed": ncu[0], "render_bvh<3u, 0, 64u>": ncu[1],
        "render_bvh<7u, 0, 64u>": ncu[2], "refit": "refit", "render_shared": ncu[4]}
    # Two templates that ncu names only by their identifier cannot be told apart.
    assert sv.match_kernels(ours[1:3], ["render_bvh", "render_bvh"]) == {}
    assert sv._short("void ns::(anonymous namespace)::f<a::b<1>>(int (*)(int))") == "f<a::b<1>>"


def test_a_kernel_ncu_does_not_show_fails_the_kernels_check(tmp_path):
    doc = raylab()
    doc["kernels"].append(copy.deepcopy(doc["kernels"][0]))
    doc["kernels"][1].update(name="accumulate", function="_Z10accumulatev")
    status, report = run(tmp_path, doc)
    assert status == 1
    assert cell(report, "kernels") == "FAIL (1 matched; raylab only: accumulate)"


RAW_HEADER = '"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream",' \
             '"Block Size","Grid Size","Device","CC","gpu__time_duration.sum"'


def raw_csv(names):
    rows = ["==PROF== Connected to process 1 (raylab)", RAW_HEADER,
            '"","","","","","","","","","","","ns"']
    rows += [f'"{i}","1","raylab","127.0.0.1","{n}","1","7","(8, 8, 1)","(160, 90, 1)","0",'
             f'"9.0","90,123,456"' for i, n in enumerate(names)]
    return "\n".join(rows) + "\n"


def test_the_frame_is_the_second_half_of_ncus_launches(tmp_path, capsys):
    path = tmp_path / "raw.csv"
    path.write_text(raw_csv(["render_fixed"] * 2))
    assert sv.main(["--launch-skip", str(path)]) == 0
    assert capsys.readouterr().out.split() == ["1", "1"]
    path.write_text(raw_csv(["build", "render", "render"]))
    assert sv.main(["--launch-skip", str(path)]) == 2
    assert "3 launches" in capsys.readouterr().err
    path.write_text(raw_csv(["a", "b", "b", "a"]))
    assert sv.main(["--launch-skip", str(path)]) == 2
    frame = tmp_path / "frame.csv"
    path.write_text(raw_csv(["a", "b", "a", "b"]))
    frame.write_text(raw_csv(["a", "b"]))
    assert sv.main(["--check-launches", str(path), str(frame), "2", "2"]) == 0
    frame.write_text(raw_csv(["a"]))
    assert sv.main(["--check-launches", str(path), str(frame), "2", "2"]) == 2


def test_ncus_sampling_interval_is_raylabs_period(tmp_path, capsys):
    path = tmp_path / "r.json"
    doc = raylab()
    path.write_text(json.dumps(doc))
    assert sv.main(["--sampling-interval", str(path)]) == 0
    assert capsys.readouterr().out.strip() == "12"  # 2^(5 + 12) = 131072 cycles
    doc["sampling"]["period_cycles"] = 100000
    path.write_text(json.dumps(doc))
    assert sv.main(["--sampling-interval", str(path)]) == 2
    assert "period_cycles 100000" in capsys.readouterr().err
    doc["sampling"].update(status="unavailable", period_cycles=None)
    path.write_text(json.dumps(doc))
    assert sv.main(["--sampling-interval", str(path)]) == 0
    assert capsys.readouterr().out.strip() == "auto"


def test_the_committed_fixtures_pass_the_command_line(tmp_path):
    """As the script runs it: the report file, exit 0."""
    work = tmp_path / "w"
    shutil.copytree(FIXTURES, work)
    report = tmp_path / "r.md"
    assert sv.main(["--work", str(work), "--report", str(report), "--header", "GPU: test.",
                    VARIANT]) == 0
    assert "GPU: test." in report.read_text()


FAKE_RAYLAB = r"""#!/usr/bin/env bash
# Stands in for raylab: profile --source writes the fixture profile; --metrics none renders.
echo "raylab $*" >>"$FAKE_LOG"
json=""
while [[ $# -gt 0 ]]; do
  [[ $1 == --json ]] && json=$2
  shift
done
[[ -z $json ]] || cp "$FIXTURES/cuda-fixed.raylab.json" "$json"
"""

FAKE_NCU = r"""#!/usr/bin/env bash
# Stands in for ncu: a profile run writes an empty report that remembers its launches; --import
# prints the fixture's pages.
echo "ncu $*" >>"$FAKE_LOG"
[[ $1 == --version ]] && { echo "NVIDIA (R) Nsight Compute Command Line Profiler"; echo "Version 2025.3.1.0 (fake)"; exit 0; }
args=("$@") out="" import="" print=""
for ((i = 0; i < ${#args[@]}; i++)); do
  case ${args[i]} in
    -o) out=${args[i + 1]} ;;
    --import) import=${args[i + 1]} ;;
    --print-source) print=${args[i + 1]} ;;
  esac
done
name='raylab::(anonymous namespace)::render_fixed(const raylab::SceneView *, raylab::PixelJob)'
if [[ -n $out ]]; then
  [[ " $* " == *" --launch-count "* ]] && echo 1 >"$out.ncu-rep" || echo 2 >"$out.ncu-rep"
  exit 0
fi
if [[ -n $print ]]; then
  [[ $print == sass ]] && cat "$FIXTURES/cuda-fixed.sass.csv" || cat "$FIXTURES/cuda-fixed.source.csv"
  exit 0
fi
echo '"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream","gpu__time_duration.sum"'
echo '"","","","","","","","ns"'
for ((i = 0; i < $(cat "$import"); i++)); do
  echo "\"$i\",\"1\",\"raylab\",\"127.0.0.1\",\"$name\",\"1\",\"7\",\"90,000,000\""
done
"""


def test_the_script_runs_both_tools_on_the_frame_and_writes_the_report(tmp_path):
    """scripts/validate-source.sh with stand-ins for raylab and ncu: the frame's launch only
    (--launch-skip 1 --launch-count 1 after a warm-up and a frame), ncu's sampling interval
    from raylab's period, the report named after the GPU and the commit, exit 0."""
    import subprocess
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, text in (("raylab", FAKE_RAYLAB), ("ncu", FAKE_NCU)):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    out = tmp_path / "out"
    log = tmp_path / "calls.log"
    env = {**os.environ, "OUT": str(out), "RAYLAB_BIN": str(bin_dir / "raylab"),
           "NCU": str(bin_dir / "ncu"), "VARIANTS": VARIANT, "FIXTURES": FIXTURES,
           "FAKE_LOG": str(log), "PATH": f"{bin_dir}:/usr/bin:/bin"}
    result = subprocess.run(["bash", os.path.join(root, "scripts", "validate-source.sh")],
                            env=env, cwd=root, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    (report,) = out.glob("source-validation-*-92eaf7b.md")  # the GPU, "gpu" without one
    assert "**Verdict: PASS**" in report.read_text()
    calls = log.read_text().splitlines()
    profile = next(c for c in calls if "--section SourceCounters" in c)
    assert "--warp-sampling-interval 12 " in profile
    assert "--launch-skip 1 --launch-count 1 " in profile
    assert profile.endswith("--variant cuda-fixed --metrics none")
    assert any("--page source --csv --print-source cuda,sass" in c for c in calls)
    logs = out / "source-validation"
    assert (logs / "commands.txt").read_text().count("ncu") >= 5
    for f in ("raylab.json", "source.csv", "sass.csv", "ncu.log", "launches.csv"):
        assert (logs / f"{VARIANT}.{f}").exists(), f


def test_a_page_read_as_more_launches_than_ncu_profiled_is_bad_input(tmp_path):
    """With ncu's raw page of the profiled launches beside them, each page must show as many
    launches of each kernel."""
    work = tmp_path / "work"
    work.mkdir()
    name = "raylab::(anonymous namespace)::render_fixed(const raylab::SceneView *, " \
           "raylab::PixelJob)"
    (work / f"{VARIANT}.frame.csv").write_text(raw_csv([name]))
    status, report = run(tmp_path)
    assert status == 0, report
    source = fixture("source.csv")
    status, report = run(tmp_path, twice(raylab()), source=source + source,
                         sass=fixture("sass.csv") * 2)
    assert status == 2
    assert "read as 2 launch(es) of render_fixed, but ncu profiled 1" in report
