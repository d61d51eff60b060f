#!/usr/bin/env -S /usr/bin/python3
"""Mean FLIP per image, from NVIDIA's own implementation (the `flip-evaluator` package).

  flip_errors.py RESULTS [--force]

The C++ runner measures RMSE, PSNR and the rest (`error_vs_same_seed`, `error_vs_converged`);
FLIP needs NVIDIA's code, which is Python, so it is computed after the run, here, from the
images the run kept (`"images": {"keep": true}` in the spec) and the references it cached in
RESULTS.refs/. The values go to a sidecar beside the results file, RESULTS.flip.json (the
results file itself stays as the runner wrote it), and every reader of results files
(`raylab_results.load`: report, compare, bench) merges them into the records' error objects as
`flip_mean`. `raylab report` runs this step itself; run it alone to add FLIP to a file without
writing a report. docs/results-schema.md describes the sidecar.

FLIP is HDR-FLIP on the linear radiance (the renders are HDR: area lights exceed 1), with the
package's defaults: 67 pixels per degree, ACES tone mapper, exposures chosen from the
reference. Entries are keyed by record id and remember the size and modification time of both
images, so a later report recomputes only what changed (a resumed run's new points).

Exit status: 0 written (or nothing to do), 2 bad input, 3 flip-evaluator is not installed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import images  # noqa: E402
import raylab_results  # noqa: E402

SIDECAR_SCHEMA = "raylab-flip"
SIDECAR_VERSION = 1
ERROR_FIELDS = ("error_vs_same_seed", "error_vs_converged")
PACKAGE = "flip-evaluator"
MODE = "HDR"
INSTALL_HINT = ("flip-evaluator is not installed: scripts/install-deps.sh puts it in the "
                "project's .venv, which raylab report uses")

_flip_module: Any = None
_flip_reason: str | None = None


def flip_module():
    """The `flip_evaluator` module, or None (then `missing_reason()` says why)."""
    global _flip_module, _flip_reason
    if _flip_module is None and _flip_reason is None:
        try:
            import flip_evaluator  # noqa: F401
            _flip_module = flip_evaluator
        except ImportError as e:
            _flip_reason = f"{INSTALL_HINT} (import flip_evaluator: {e})"
    return _flip_module


def missing_reason() -> str | None:
    flip_module()
    return _flip_reason


def package_version() -> str:
    try:
        from importlib.metadata import version
        return version(PACKAGE)
    except Exception:  # noqa: BLE001  (metadata missing: a source checkout on sys.path)
        return "unknown"


def _hdr_input(img: np.ndarray) -> np.ndarray:
    # HDR-FLIP wants nonnegative linear RGB; a NaN or a negative value (a broken variant) must
    # not poison the exposure range, so it counts as black here (RMSE still sees it).
    out = np.nan_to_num(img.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    return np.ascontiguousarray(np.maximum(out, 0.0))


def evaluate(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float, dict]:
    """HDR-FLIP of `test` against `reference` (float32 HxWx3, linear): the error map coloured
    with FLIP's magma map (HxWx3 in [0, 1]), the mean FLIP, and the parameters FLIP used."""
    flip = flip_module()
    if flip is None:
        raise RuntimeError(_flip_reason)
    if reference.shape != test.shape:
        raise ValueError(f"reference is {reference.shape[1]}x{reference.shape[0]}, test "
                         f"{test.shape[1]}x{test.shape[0]}")
    emap, mean, params = flip.evaluate(_hdr_input(reference), _hdr_input(test), MODE,
                                       applyMagma=True)
    return np.asarray(emap), float(mean), dict(params)


# ---------------------------------------------------------------------------------------------
# Where a record's references are

def _file_name_from_id(text: str) -> str:
    """experiments/references.cpp's file_name_from_id: '=' -> '-', ';' -> '_'."""
    out = []
    for ch in text:
        if ch == "=":
            out.append("-")
        elif ch == ";":
            out.append("_")
        else:
            out.append(ch if ch.isascii() and (ch.isalnum() or ch in "-_.") else "_")
    return "".join(out)


def results_stem(path: str) -> str:
    for ext in (".json.jsonl", ".jsonl", ".json"):
        if path.endswith(ext):
            return path[: -len(ext)]
    return path


def sidecar_path(results_path: str) -> str:
    return results_stem(results_path) + ".flip.json"


def _reference_spec(results: raylab_results.Results) -> dict[str, Any]:
    """The spec's references with experiments/spec.h's defaults filled in."""
    spec = (results.header.get("experiment") or {}).get("spec") or {}
    refs = spec.get("references") if isinstance(spec, dict) else None
    refs = refs if isinstance(refs, dict) else {}
    variant = refs.get("variant") if isinstance(refs.get("variant"), str) else "reference"
    conv = refs.get("converged")
    conv = conv if isinstance(conv, dict) else ({} if conv else None)
    out = {"variant": variant, "converged": None}
    if conv is not None:
        out["converged"] = {"variant": conv.get("variant") or variant,
                            "spp": conv.get("spp", 64), "seed": conv.get("seed", 987654321)}
    return out


def reference_paths(results: raylab_results.Results, rec: raylab_results.Record
                    ) -> dict[str, str | None]:
    """The cached reference image of each error field of `rec` (None where there is none).

    `raylab run` keeps its reference renders in RESULTS.refs/ (experiments/references.cpp),
    named from the reference variant, the scene key and the render settings; the same-seed one
    may also be a `reference` record of the file at the same point."""
    folder = results_stem(results.path) + ".refs"
    spec = _reference_spec(results)
    p = rec.params
    scene_keys = [f"scene={p.get('scene')}"]
    if "spheres" in p:
        scene_keys.insert(0, f"scene={p.get('scene')};spheres={p['spheres']}")

    def find(variant: str, spp: Any, seed: Any) -> str | None:
        settings = (f";width={p.get('width')};height={p.get('height')};spp={spp}"
                    f";depth={p.get('depth')};seed={seed}")
        for key in scene_keys:
            path = os.path.join(folder, _file_name_from_id(f"ref-{variant};{key}{settings}")
                                + ".pfm")
            if os.path.isfile(path):
                return path
        return None

    out: dict[str, str | None] = {f: None for f in ERROR_FIELDS}
    same = next((r for r in results.records if r.ok and r.variant == spec["variant"] and
                 r.raw.get("image") and r.point_key() == rec.point_key()), None)
    if same is not None and same is not rec:
        out["error_vs_same_seed"] = results.resolve(same.raw["image"])
    elif same is None:
        out["error_vs_same_seed"] = find(spec["variant"], p.get("spp"), p.get("seed"))
    if spec["converged"]:
        c = spec["converged"]
        out["error_vs_converged"] = find(c["variant"], c["spp"], c["seed"])
    return out


# ---------------------------------------------------------------------------------------------
# The sidecar

@dataclass
class FlipState:
    """What update() did: how many values it computed, kept, or could not compute, and the
    coloured FLIP maps it computed (for the report's gallery), keyed by (test, reference)."""
    available: bool
    reason: str | None = None
    computed: int = 0
    kept: int = 0
    problems: list[str] = field(default_factory=list)
    maps: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    path: str | None = None


def _stamp(path: str) -> list[int]:
    st = os.stat(path)
    return [st.st_size, st.st_mtime_ns]


def _read_sidecar(path: str) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, json.JSONDecodeError):
        return {}
    if not isinstance(doc, dict) or doc.get("schema") != SIDECAR_SCHEMA or \
            doc.get("schema_version") != SIDECAR_VERSION or \
            not isinstance(doc.get("records"), dict):
        return {}
    return doc


def _rel(results: raylab_results.Results, path: str) -> str:
    return os.path.relpath(path, results.base_dir).replace(os.sep, "/")


def update(results: raylab_results.Results, force: bool = False,
           keep_maps: bool = False) -> FlipState:
    """Computes the mean FLIP of every record with a kept image against each of its cached
    references, writes RESULTS.flip.json, and merges the values into `results`."""
    flip = flip_module()
    state = FlipState(available=flip is not None, reason=_flip_reason)
    path = sidecar_path(results.path)
    state.path = path
    old = {} if force else _read_sidecar(path).get("records", {})
    with_images = [r for r in results.records if r.ok and r.raw.get("image")]
    if not with_images:
        return state
    entries: dict[str, Any] = {}
    version = package_version() if flip else None
    params_seen: dict[str, Any] = {}
    for rec in with_images:
        test_path = results.resolve(rec.raw["image"])
        if not os.path.isfile(test_path):
            state.problems.append(f"{rec.id}: image {rec.raw['image']} is missing")
            continue
        refs = reference_paths(results, rec)
        entry: dict[str, Any] = {"image": rec.raw["image"], "image_stamp": _stamp(test_path)}
        prev = old.get(rec.id) if isinstance(old.get(rec.id), dict) else {}
        test_img = None
        for fld in ERROR_FIELDS:
            ref_path = refs.get(fld)
            if ref_path is None or not isinstance(rec.raw.get(fld), dict):
                continue  # no reference image kept, or the spec did not ask for this error
            ref_stamp = _stamp(ref_path)
            before = prev.get(fld) if isinstance(prev.get(fld), dict) else {}
            if (prev.get("image_stamp") == entry["image_stamp"] and
                    before.get("reference_stamp") == ref_stamp and
                    isinstance(before.get("flip_mean"), (int, float))):
                entry[fld] = before
                state.kept += 1
                continue
            if flip is None:
                continue
            try:
                if test_img is None:
                    test_img = images.read_pfm(test_path)
                ref_img = images.read_pfm(ref_path)
                emap, mean, params = evaluate(ref_img, test_img)
            except (OSError, ValueError, images.ImageError) as e:
                state.problems.append(f"{rec.id}: {fld}: {e}")
                continue
            params_seen = params
            entry[fld] = {"flip_mean": mean, "reference": _rel(results, ref_path),
                          "reference_stamp": ref_stamp,
                          "exposures": [params.get("startExposure"),
                                        params.get("stopExposure"),
                                        params.get("numExposures")]}
            state.computed += 1
            if keep_maps:
                state.maps[(test_path, ref_path)] = emap
        if any(f in entry for f in ERROR_FIELDS):
            entries[rec.id] = entry
    if state.computed or (entries and not os.path.exists(path)):
        doc = {"schema": SIDECAR_SCHEMA, "schema_version": SIDECAR_VERSION,
               "flip": {"package": PACKAGE, "version": version, "mode": MODE,
                        "ppd": params_seen.get("ppd"),
                        "tonemapper": params_seen.get("tonemapper")},
               "records": entries}
        prev_doc = _read_sidecar(path)
        if not params_seen and prev_doc.get("flip"):
            doc["flip"] = prev_doc["flip"]
        tmp = path + f".tmp{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
    raylab_results.merge_flip(results)
    return state


def run(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="flip_errors.py", description=__doc__.split("\n")[1])
    p.add_argument("results", help="results file (RESULTS.json or RESULTS.json.jsonl)")
    p.add_argument("--force", action="store_true", help="recompute every value")
    args = p.parse_args(argv)
    try:
        results = raylab_results.load(args.results)
    except raylab_results.ResultsError as e:
        print(f"flip_errors: error: {e}", file=sys.stderr)
        return 2
    if flip_module() is None:
        print(f"flip_errors: error: {_flip_reason}", file=sys.stderr)
        return 3
    state = update(results, force=args.force)
    for problem in state.problems:
        print(f"flip_errors: warning: {problem}", file=sys.stderr)
    print(f"flip_errors: {state.computed} computed, {state.kept} unchanged -> {state.path}")
    return 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
