#!/usr/bin/python3
"""Whether cuda-bvh's specialised kernel is a gain on every scene: the results of
experiments/specs/specialisation.json (cuda-bvh, which runs the kernel compiled for the smallest
feature set covering the scene, against cuda-bvh-general, which runs the all-features kernel on
the same tree and rays), scene by scene, by median kernel time.

A scene fails when the specialised kernel is slower than the general one beyond the noise: its
median above the general median by more than TOLERANCE or by more than twice the combined
standard error of the two medians, whichever is larger. The standard error of a median is
taken as 1.2533 stddev / sqrt(runs), its large-sample value for normal noise.

Usage: /usr/bin/python3 reports/specialisation.py RESULTS.json [--markdown OUT.md]
Exit status: 0 when no scene fails, 1 when one does, 2 on unusable input (named).
"""

import argparse
import json
import math
import sys

SPECIALISED, GENERAL = "cuda-bvh", "cuda-bvh-general"
TOLERANCE = 0.01  # 1%: below the run-to-run drift of a GPU's clocks between two points


class InputError(Exception):
    pass


def kernel_time(record):
    """(median, standard error of the median) of a record's kernel time in ms."""
    timing = record.get("timing") or {}
    stats = timing.get("kernel_ms_stats")
    runs = len(timing.get("kernel_ms") or [])
    if not stats or runs == 0:
        raise InputError(f"record {record.get('id')!r} has no kernel time")
    se = 1.2533 * float(stats.get("stddev", 0.0)) / math.sqrt(runs)
    return float(stats["median"]), se


def point_key(params):
    """Everything that identifies a point except its variant."""
    return tuple(sorted((k, json.dumps(v)) for k, v in params.items() if k != "variant"))


def compare(records):
    """One row per scene point with both variants: the two kernels and times, their ratio and
    verdict ('gain', 'even' or 'loss'). Failed records and unpaired points are listed apart."""
    by_point, skipped = {}, []
    for r in records:
        params = r.get("params") or {}
        variant = params.get("variant")
        if variant not in (SPECIALISED, GENERAL):
            continue
        if r.get("status") != "ok":
            skipped.append(f"{r.get('id')}: {r.get('status')} ({r.get('error')})")
            continue
        by_point.setdefault(point_key(params), {})[variant] = r
    rows = []
    for key, pair in sorted(by_point.items()):
        if len(pair) < 2:
            (only,) = pair.values()
            skipped.append(f"{only.get('id')}: no {GENERAL if SPECIALISED in pair else SPECIALISED}"
                           " record to compare with")
            continue
        s, g = pair[SPECIALISED], pair[GENERAL]
        ms_s, se_s = kernel_time(s)
        ms_g, se_g = kernel_time(g)
        if ms_g <= 0:
            raise InputError(f"record {g.get('id')!r} has a kernel time of {ms_g} ms")
        allowed = max(TOLERANCE * ms_g, 2 * math.hypot(se_s, se_g))
        verdict = "loss" if ms_s - ms_g > allowed else ("gain" if ms_g - ms_s > allowed else "even")
        rows.append({"scene": s["params"].get("scene"), "features": s.get("scene_features", ""),
                     "kernel": s.get("kernel", ""), "specialised_ms": ms_s, "general_ms": ms_g,
                     "ratio": ms_g / ms_s if ms_s > 0 else math.inf, "allowed_ms": allowed,
                     "verdict": verdict})
    return rows, skipped


def markdown(rows, skipped, gpu):
    losses = [r for r in rows if r["verdict"] == "loss"]
    gains = [r for r in rows if r["verdict"] == "gain"]
    lines = ["# Specialised kernel against the all-features kernel (cuda-bvh)", ""]
    if not rows:
        lines.append("**No scene had both variants: nothing was compared.**")
    elif losses:
        lines.append(f"**Specialising loses on {len(losses)} of {len(rows)} scenes** "
                     f"({', '.join(r['scene'] for r in losses)}); it gains on {len(gains)}.")
    else:
        best = max(rows, key=lambda r: r["ratio"])
        lines.append(f"**Specialising never loses: faster on {len(gains)} of {len(rows)} scenes, "
                     f"even on {len(rows) - len(gains)}**; the largest gain {best['ratio']:.2f}x "
                     f"({best['scene']}).")
    lines += ["", f"GPU: {gpu or 'unknown'}. Median kernel time; a loss is a specialised median "
              f"above the general one by more than {TOLERANCE:.0%} or twice the two medians' "
              "combined standard error.", "",
              "| scene | kernel chosen | specialised ms | general ms | general / specialised "
              "| verdict |", "|---|---|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['kernel']} | {r['specialised_ms']:.3f} | "
                     f"{r['general_ms']:.3f} | {r['ratio']:.3f}x | {r['verdict']} |")
    if skipped:
        lines += ["", "Not compared:", ""] + [f"- {s}" for s in skipped]
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--markdown", help="write the table here as well as to stdout")
    args = parser.parse_args(argv)
    try:
        with open(args.results) as f:
            doc = json.load(f)
        records = doc.get("records") if isinstance(doc, dict) else None
        if not isinstance(records, list):
            raise InputError("no 'records' list")
        rows, skipped = compare(records)
    except (OSError, ValueError, InputError, KeyError, TypeError) as e:
        print(f"specialisation: {args.results}: {e}", file=sys.stderr)
        return 2
    gpu = next((r.get("gpu") for r in records if r.get("gpu")), None)
    text = markdown(rows, skipped, gpu)
    sys.stdout.write(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text)
    return 1 if any(r["verdict"] == "loss" for r in rows) or not rows else 0


if __name__ == "__main__":
    sys.exit(main())
