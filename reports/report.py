#!/usr/bin/env -S /usr/bin/python3
"""raylab report: the paper's tables, charts and an HTML report from one results file.

  report.py RESULTS [-o DIR] [--format md,csv,latex,html] [--baseline-variant NAME]
            [--stat median|mean] [--time wall|kernel] [--error-metric auto|flip|rmse|relative_mse]
            [--against BASELINE.json|auto|none] [--budget FILE] [--no-flip] [--no-charts]
            [--per-point]

First adds the mean FLIP of every kept image to RESULTS.flip.json (flip_errors.py; skipped with
a note when flip-evaluator is not installed, or with --no-flip). Writes into DIR (default:
RESULTS without its extension, plus "-report"): tables.md, tables.tex, csv/<table>.csv (the
summaries first), charts/<chart>.png|.svg + charts/charts.json, report.html (one file that
leads with the summary; see html_report.py), images/ (the gallery's full-size images), and for
records with a source_profile source/<profile stem>/ (source_report.py's pages and charts,
linked from report.html).
Exit status: 0 written, 2 bad input (unreadable or invalid results file, bad option), 1 other.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import compare  # noqa: E402
import flip_errors  # noqa: E402
import raylab_results  # noqa: E402
import source_report  # noqa: E402  (no matplotlib until it draws)
import tables  # noqa: E402

CHECKOUT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASELINES = os.path.join(CHECKOUT, "reports", "baselines")

FORMATS = ("md", "csv", "latex", "html")


def default_output_dir(results_path: str) -> str:
    base = results_path
    for ext in (".jsonl", ".json"):
        if base.endswith(ext):
            base = base[: -len(ext)]
    return base + "-report"


def parse_formats(text: str) -> list[str]:
    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ValueError(f"--format: unknown {', '.join(bad) or '(empty)'}; choose from "
                         f"{','.join(FORMATS)}")
    return formats


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="raylab report", description=__doc__.split("\n")[1])
    p.add_argument("results", help="results file (RESULTS.json or RESULTS.json.jsonl)")
    p.add_argument("-o", "--output-dir", help="where to write (default: RESULTS-report/)")
    p.add_argument("--format", default=",".join(FORMATS),
                   help="comma-separated: md, csv, latex, html (default: all)")
    p.add_argument("--baseline-variant", help="speed-ups and relative times against this "
                                              "variant (default: the spec's \"baseline\", "
                                              "else cpu-baseline, else cuda-baseline, else the "
                                              "first in the file)")
    p.add_argument("--stat", choices=("median", "mean"), default="median",
                   help="central value of the timed runs (default: median)")
    p.add_argument("--time", choices=("wall", "kernel"), default="wall",
                   help="wall time, or kernel time where measured (default: wall)")
    p.add_argument("--error-metric", choices=("auto", "flip", "rmse", "relative_mse"),
                   default="auto", help="the error the summary and the speed-vs-error chart "
                                        "show (default: mean FLIP where computed, else RMSE)")
    p.add_argument("--against", default="auto",
                   help="a baseline results file whose budget the anomalies check (raylab "
                        "compare's); 'auto' (default): the file in reports/baselines/ of the "
                        "same experiment on the same CPU or GPU, if any; 'none': no check")
    p.add_argument("--budget", help="budget file for --against (raylab compare's format)")
    p.add_argument("--no-flip", action="store_true",
                   help="do not compute FLIP (values already in RESULTS.flip.json are shown)")
    p.add_argument("--no-charts", action="store_true", help="skip the charts")
    p.add_argument("--per-point", action="store_true",
                   help="a Table 2 for every point, also those a sweep table covers")
    return p


def _hardware(res: raylab_results.Results) -> tuple:
    host = res.environment.get("host") or {}
    gpus = tuple(sorted(res.gpu_names()))
    return gpus if gpus else (host.get("cpu_model"), host.get("logical_cores"))


def find_baseline(results: raylab_results.Results, folder: str = BASELINES) -> str | None:
    """The results file in reports/baselines/ of the same experiment, measured on the same
    GPU (or, without one, the same CPU model and core count): what --against auto uses. Of
    several (one per measured commit, say), the last measured (`environment.date`), not the
    first by name: a commit hash in the name says nothing about which is newer."""
    if not os.path.isdir(folder) or os.path.abspath(results.path).startswith(
            os.path.abspath(folder)):
        return None
    found: list[tuple[str, str]] = []
    for name in sorted(os.listdir(folder)):
        if not name.endswith(".json"):
            continue
        path = os.path.join(folder, name)
        try:
            base = raylab_results.load(path)
        except raylab_results.ResultsError:
            continue
        if base.experiment_name == results.experiment_name and \
                _hardware(base) == _hardware(results):
            found.append((str(base.environment.get("date") or ""), path))
    # max keeps the first of equal dates: the name order decides a tie.
    return max(found, key=lambda f: f[0])[1] if found else None


def check_against(results, args, opts) -> tuple[object, str | None]:
    """raylab compare of the baseline file against these results: the anomalies' regressions."""
    if args.against == "none":
        return None, None
    path = find_baseline(results) if args.against == "auto" else args.against
    if path is None:
        return None, None
    base = raylab_results.load(path)
    budget = compare.load_budget(args.budget)
    comp = compare.compare(base, results, budget, which=opts.time)
    if not comp.times:
        return None, None
    shown = os.path.relpath(path, CHECKOUT) if os.path.abspath(path).startswith(CHECKOUT) \
        else path
    return comp, shown


def run(argv: list[str]) -> int:
    args = make_parser().parse_args(argv)
    try:
        formats = parse_formats(args.format)
        results = raylab_results.load(args.results)
        opts = tables.Options(stat=args.stat, time=args.time,
                              baseline_variant=args.baseline_variant, per_point=args.per_point)
        tables.check_options(results, opts)
    except (raylab_results.ResultsError, ValueError) as e:
        print(f"raylab report: error: {e}", file=sys.stderr)
        return 2
    flip_state = None
    if not args.no_flip and any(r.ok and r.raw.get("image") for r in results.records):
        if flip_errors.flip_module() is None:
            print(f"raylab report: note: FLIP missing: {flip_errors.INSTALL_HINT}",
                  file=sys.stderr)
        else:
            flip_state = flip_errors.update(results, keep_maps="html" in formats)
            for problem in flip_state.problems:
                print(f"raylab report: warning: FLIP: {problem}", file=sys.stderr)
    metric = {"auto": None, "flip": "flip_mean"}.get(args.error_metric, args.error_metric)
    try:
        table_list = tables.build_tables(results, opts, metric=metric, summaries=True)
        comparison, against = check_against(results, args, opts)
    except (raylab_results.ResultsError, compare.InputError, ValueError) as e:
        print(f"raylab report: error: {e}", file=sys.stderr)
        return 2
    for w in results.warnings:
        print(f"raylab report: warning: {w}", file=sys.stderr)
    if not results.records:
        print("raylab report: warning: the results file has no records", file=sys.stderr)
    out = args.output_dir or default_output_dir(args.results)
    os.makedirs(out, exist_ok=True)
    written = []
    heading = f"raylab report: {results.experiment_name}"
    if "md" in formats:
        import html_report

        items = html_report.anomalies(results, opts, None if flip_errors.flip_module() else
                                      (f"FLIP not computed: {flip_errors.INSTALL_HINT}"
                                       if any(r.raw.get("image") for r in results.records)
                                       else None), comparison, against)
        items += source_report.finding_anomalies(results)
        preamble = ["## Anomalies", ""] + ([f"- **{k}**: {t}" for k, t in items] or ["- none"])
        path = os.path.join(out, "tables.md")
        with open(path, "w", encoding="utf-8") as f:
            f.write(tables.to_markdown(table_list, heading, preamble))
        written.append(path)
    if "csv" in formats:
        os.makedirs(os.path.join(out, "csv"), exist_ok=True)
        for t in table_list:
            path = os.path.join(out, "csv", f"{t.key}.csv")
            with open(path, "w", encoding="utf-8", newline="") as f:
                f.write(tables.to_csv(t))
            written.append(path)
    if "latex" in formats:
        path = os.path.join(out, "tables.tex")
        with open(path, "w", encoding="utf-8") as f:
            f.write(tables.to_latex(table_list))
        written.append(path)
    charts = []
    if not args.no_charts:
        import charts as charts_mod  # matplotlib is slow to import; only when drawing

        charts = charts_mod.draw_charts(results, os.path.join(out, "charts"), opts,
                                        args.error_metric)
        written += [f for c in charts for f in c["files"]]
    sources = []
    if any(source_report.has_source(r) for r in results.records):
        # Each record's source profile (docs/results-schema.md): its pages and charts under
        # source/<the profile's file stem>/. A missing or malformed profile is a note in the
        # report and a warning here, not a failed report.
        sources = source_report.write_for_results(results, os.path.join(out, "source"),
                                                  draw=not args.no_charts)
        for s in sources:
            if s.error:
                print(f"raylab report: warning: {s.record.id}: source profile {s.error}",
                      file=sys.stderr)
            if s.output:
                written += s.output.files
    if "html" in formats:
        import html_report

        written.append(html_report.write_html(results, table_list, charts,
                                              os.path.join(out, "report.html"), sources, opts,
                                              flip_state, comparison, against, metric))
    print(f"raylab report: {len(table_list)} tables, {len(charts)} charts from "
          f"{len(results.records)} records -> {out}/")
    for path in written:
        print(f"  {os.path.relpath(path, out)}")
    return 0


def main() -> int:
    try:
        return run(sys.argv[1:])
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
