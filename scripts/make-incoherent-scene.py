#!/usr/bin/env python3
"""scenes/glossy-glass.json: the paper's benchmark scene (scenes/paper-benchmark.json: the same
1000 spheres, ground and two area lights) with materials whose rays lose coherence: every fifth
sphere a glossy mirror, every fifth after it glossy glass, the others diffuse with a Blinn-Phong
highlight, and a glossy ground. Reflected and refracted rays scatter, so their hit points, and the
shadow rays of those, are scattered too: the scene on which cpu-bvh's packets must fall back to
single rays without costing time (docs/fast-variants.md, experiments/specs/cpu-speed.json).
Deterministic: the materials depend on the sphere's index alone.

Usage: scripts/make-incoherent-scene.py [OUT] (default scenes/glossy-glass.json)"""
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def material(index, row):
    r, g, b = row[:3]
    # [r, g, b, reflectivity, transparency, ka, kd, ks, shininess, ior, glossiness,
    #  glossy_transparency]
    if index == 0:  # the ground: a glossy half mirror
        return [r, g, b, 0.3, 0, 0.2, 0.5, 0, 128, 1.1, 0.3, 0]
    if index % 5 == 1:
        return [r, g, b, 1, 0, 0.2, 0.5, 0, 128, 1.1, 0.15, 0]
    if index % 5 == 2:
        return [r, g, b, 0.1, 0.9, 0.2, 0.5, 0.5, 64, 1.5, 0, 0.05]
    return [r, g, b, 0, 0, 0.2, 0.5, 0.3, 32]


def main():
    out = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenes/glossy-glass.json"
    scene = json.loads((ROOT / "scenes/paper-benchmark.json").read_text())
    scene["name"] = "glossy-glass"
    scene["description"] = (
        "The paper's 1000 random spheres with glossy mirrors, glossy glass, highlights and a "
        "glossy ground (scripts/make-incoherent-scene.py): incoherent secondary rays."
    )
    scene["material_array"] = [material(i, row) for i, row in enumerate(scene["material_array"])]
    order = ["format", "version", "name", "description", "camera", "background", "ambient",
             "lights", "material_array", "sphere_array"]
    lines = ["{"]
    for key in order:
        value = scene[key]
        if key in ("material_array", "sphere_array"):
            rows = ",\n".join("    " + json.dumps(row, separators=(",", ":")) for row in value)
            lines.append(f'  "{key}": [\n{rows}\n  ],')
        else:
            lines.append(f'  "{key}": {json.dumps(value)},')
    lines[-1] = lines[-1].rstrip(",")
    lines.append("}")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
