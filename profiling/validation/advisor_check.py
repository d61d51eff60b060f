#!/usr/bin/env -S /usr/bin/python3
"""The advisor's checks on recorded device profiles (issue 33, docs/advisor.md): each pair's
predicted gain against the measured one, and the paper's three fixes among cuda-baseline's top
findings, on the right lines. Writes the Markdown record and exits 1 when a check fails.

  profiling/validation/advisor_check.py DIR [--raylab BIN] [--sass LISTING|BINARY ...]
                                            [-o advisor-<gpu>-<commit>.md]

DIR holds the source profiles `source-<variant>.json` of cuda-baseline, cuda-fixed,
cuda-iterative, cuda-shared, cuda-bvh and cuda-bvh-general (scripts/device-session.sh steps
source-profiles and advisor-profiles; cuda-bvh-general's is `source-cuda-bvh.cuda-bvh-general
.json`) and `advisor-pairs.json` (experiments/specs/advisor-pairs.json's results). Each pair is
judged by `raylab advise BEFORE --fixed-by AFTER --times advisor-pairs.json`.

Exit status: 0 every check passed, 1 a check failed, 2 bad input (a file missing or malformed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

# (before, after): the variant whose findings are judged, the one that fixes some of them.
PAIRS = [("cuda-baseline", "cuda-fixed"), ("cuda-fixed", "cuda-iterative"),
         ("cuda-iterative", "cuda-shared"), ("cuda-bvh-general", "cuda-bvh")]
RATIO_RANGE = (0.7, 1.4)
# The band is widened by this many of the measured gain's standard uncertainties, so that a gain
# within the timing noise (cuda-fixed against cuda-baseline: 0.3% on an H100) is judged by the
# noise, not by a ratio of two numbers near zero.
NOISE_SIGMAS = 2.0
# Gains this small are no gain to resolve: a prediction and a measurement both within it of zero
# agree (cuda-fixed against cuda-baseline on an H100: predicted 0.0%, measured -0.7%), where a
# ratio of two numbers near zero would say nothing.
NO_GAIN = 0.01
TOP = 5
# The paper's three fixes and where cuda-baseline has them (docs/paper-scenes.md): the fp64
# leftovers on the lines whose fp64 cuda-fixed removed, the framebuffer's read-modify-write in
# cuda_baseline.cu, the recursion's local memory.
PAPER_FIXES = ["fp64-leftovers", "global-rmw-loop", "local-memory"]


class InputError(Exception):
    pass


def profile_path(folder: str, variant: str) -> str:
    names = [f"source-{variant}.json"]
    if variant == "cuda-bvh-general":
        names.append("source-cuda-bvh.cuda-bvh-general.json")
    for n in names:
        p = os.path.join(folder, n)
        if os.path.isfile(p):
            return p
    raise InputError(f"{folder}: no source profile of {variant} ({' or '.join(names)})")


# The checkout this script is in: raylab advise runs there, so that a profile's scene path
# (relative, as the device recorded it) names the scene whose features it reads.
CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def advise(raylab: str, args: list[str], sass: list[str] | None = None) -> dict:
    for listing in sass or []:
        args = [*args, "--sass", listing]
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "advice.json")
        p = subprocess.run([raylab, "advise", *args, "--top", "20", "--json", out],
                           capture_output=True, text=True, timeout=300, cwd=CHECKOUT)
        if p.returncode != 0:
            raise InputError(f"raylab advise {' '.join(args)}: {p.stderr.strip()}")
        with open(out, encoding="utf-8") as f:
            return json.load(f)


def pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def fp64_lines_fixed(baseline: dict, fixed: dict) -> tuple[bool, str]:
    """Whether the fp64 finding's lines are lines where cuda-fixed runs no fp64."""
    k = baseline["kernels"][0]
    f = next((x for x in k["findings"] if x["cause"] == "fp64-leftovers"), None)
    if f is None:
        return False, "no fp64 finding"
    dfma = ("smsp__sass_thread_inst_executed_op_dadd_pred_on",
            "smsp__sass_thread_inst_executed_op_dmul_pred_on",
            "smsp__sass_thread_inst_executed_op_dfma_pred_on",
            # read off the SASS listing where the chip counts no fp64 (raylab advise --sass)
            "raylab__sass_thread_inst_executed_op_fp64")
    fixed_fp64 = {(ln["file"], ln["line"]): sum(ln["counters"].get(c, 0) for c in dfma)
                  for ln in fixed["kernels"][0]["lines"]}
    wrong = [ln for ln in f["lines"] if fixed_fp64.get((ln["file"], ln["line"]), 0) > 0]
    return not wrong, (f"{len(f['lines'])} lines, none with fp64 in cuda-fixed" if not wrong
                       else f"{len(wrong)} of its lines still run fp64 in cuda-fixed")


def gain_uncertainty(results: dict, before: str, after: str) -> float:
    """The standard uncertainty of 1 - t_after / t_before from the two records' kernel-time
    noise: each median's relative uncertainty taken as rel_noise / sqrt(runs) x 1.25 (the
    median's efficiency against the mean), added in quadrature."""
    def rel(variant):
        for r in results.get("records", []):
            if r.get("status") == "ok" and (r.get("params") or {}).get("variant") == variant:
                st = (r.get("timing") or {}).get("kernel_ms_stats") or {}
                runs = (r.get("timing") or {}).get("runs") or len(
                    (r.get("timing") or {}).get("kernel_ms") or []) or 1
                return 1.25 * float(st.get("rel_noise") or 0.0) / max(runs, 1) ** 0.5
        return 0.0
    return (rel(before) ** 2 + rel(after) ** 2) ** 0.5


def judged(predicted: float, measured: float | None, u: float) -> bool:
    """Within RATIO_RANGE of the measured gain, the band widened by NOISE_SIGMAS x u; or both
    within NO_GAIN of zero."""
    if measured is None:
        return False
    if abs(predicted) <= NO_GAIN and abs(measured) <= NO_GAIN:
        return True
    lo, hi = sorted((RATIO_RANGE[0] * measured, RATIO_RANGE[1] * measured))
    return lo - NOISE_SIGMAS * u <= predicted <= hi + NOISE_SIGMAS * u


def run(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="advisor_check.py", description=__doc__.split("\n")[0])
    ap.add_argument("folder")
    ap.add_argument("--raylab", default=os.environ.get("RAYLAB_BIN", "raylab"))
    ap.add_argument("-o", "--output")
    ap.add_argument("--sass", action="append",
                    help="the kernels' SASS, repeatable (a cuobjdump -sass or nvdisasm -g listing, "
                    "or the raylab binary the profiles were taken with): fp64 counters where the "
                    "chip has none, and the specialised kernel's lines (unneeded-features)")
    a = ap.parse_args(argv)
    shown_folder = a.folder  # as given, for the record; the runs get absolute paths (CHECKOUT)
    a.folder = os.path.abspath(a.folder)
    a.sass = [os.path.abspath(x) for x in a.sass or []]
    if os.sep in a.raylab:
        a.raylab = os.path.abspath(a.raylab)
    try:
        times = os.path.join(a.folder, "advisor-pairs.json")
        if not os.path.isfile(times):
            raise InputError(f"{a.folder}: no advisor-pairs.json")
        pairs = [advise(a.raylab, [profile_path(a.folder, b), "--fixed-by",
                                   profile_path(a.folder, f), "--times", times], a.sass)
                 for b, f in PAIRS]
        with tempfile.TemporaryDirectory() as tmp:
            fixed_file = profile_path(a.folder, "cuda-fixed")
            if a.sass:  # cuda-fixed's lines with the listing's fp64 counters
                annotated = os.path.join(tmp, "fixed.json")
                advise(a.raylab, [fixed_file, "--annotated-profile", annotated], a.sass)
                fixed_file = annotated
            with open(fixed_file, encoding="utf-8") as f:
                fixed_profile = json.load(f)
        with open(times, encoding="utf-8") as f:
            results = json.load(f)
    except (InputError, OSError, json.JSONDecodeError) as e:
        print(f"advisor_check: error: {e}", file=sys.stderr)
        return 2
    base = pairs[0]
    gpu, commit = base.get("gpu", "?"), base.get("git_commit", "?")
    out = [f"# raylab advise against measured fixes ({gpu}, {commit})", "",
           f"Profiles and times: `{shown_folder}` (the paper's workload, "
           f"{base.get('settings_summary', '?')}). Check: the predicted gain within "
           f"{RATIO_RANGE[0]} to {RATIO_RANGE[1]} of the measured one for every pair, the band "
           f"widened by {NOISE_SIGMAS:g} standard uncertainties (u) of the measured gain (both "
           f"within {100 * NO_GAIN:g}% of zero: no gain, they agree); on "
           "cuda-baseline, the paper's three fixes among the top five findings, the fp64 one on "
           "lines where cuda-fixed runs no fp64.", "",
           "| pair | fixed findings | introduced | predicted gain | measured gain | u | ratio | ok |",
           "|---|---|---|---|---|---|---|---|"]
    failed = 0
    for (b, f), doc in zip(PAIRS, pairs):
        p = doc["pair"]
        ratio = p.get("estimate_over_measured")
        u = gain_uncertainty(results, b, f)
        ok = judged(p["predicted_gain"], p.get("measured_gain"), u)
        failed += not ok
        fixed = "; ".join(f"{x['title']} {pct(x['estimate']['gain'])}" for x in p["fixed"]
                          if not (p.get("occupancy_change") and x["cause"] == "occupancy-limit"))
        occ = p.get("occupancy_change")
        if occ:
            fixed = "; ".join(filter(None, [fixed, f"occupancy {pct(occ['before'])} -> "
                                               f"{pct(occ['after'])} {pct(occ['gain'])}"]))
        fixed = fixed or "none"
        intro = "; ".join(f"{x['title']} {pct(x['estimate']['gain'])}"
                          for x in p["introduced"]) or "none"
        out.append(f"| {f} against {b} | {fixed} | {intro} | {pct(p['predicted_gain'])}"
                   f"{' (bounds)' if p['includes_bounds'] else ''} | {pct(p['measured_gain'])} "
                   f"({p['before_ms']:.3g} -> {p['after_ms']:.3g} ms) | {pct(u)} | "
                   f"{'-' if ratio is None else f'{ratio:.2f}'} | {'yes' if ok else 'NO'} |")
    top = base["kernels"][0]["findings"][:TOP]
    causes = [x["cause"] for x in top]
    out += ["", f"cuda-baseline's top {TOP} findings (kernel {base['kernels'][0]['name']}):", ""]
    out += [f"{x['rank']}. {x['title']}: {pct(x['estimate']['gain'])}"
            f"{' (bound)' if x['estimate']['bound'] else ''}, "
            + ", ".join(f"`{ln['file']}:{ln['line']}`" for ln in x["lines"][:3]) for x in top]
    out.append("")
    for cause in PAPER_FIXES:
        ok = cause in causes
        note = ""
        if ok and cause == "fp64-leftovers":
            ok, note = fp64_lines_fixed(base, fixed_profile)
        if ok and cause == "global-rmw-loop":
            rmw = next(x for x in top if x["cause"] == cause)
            ok = all(ln["file"].endswith("cuda_baseline.cu") for ln in rmw["lines"])
            note = "lines in cuda_baseline.cu" if ok else "lines outside cuda_baseline.cu"
        failed += not ok
        out.append(f"- {cause}: {'among the top five' if cause in causes else 'NOT in the top five'}"
                   f"{': ' + note if note else ''} ({'ok' if ok else 'FAILED'})")
    text = "\n".join(out) + "\n"
    if a.output:
        with open(a.output, "w", encoding="utf-8") as f:
            f.write(text)
    sys.stdout.write(text)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
