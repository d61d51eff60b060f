#!/usr/bin/python3
"""Writes the spawning hard cases of scenes/hard/ (docs/model.md, "Spawning rays"): coplanar
neighbours far from the origin, coincident and back-to-back faces, touching and overlapping
spheres, lights at zero distance from a surface. Run from anywhere; the files it writes are
committed, so this is only needed to change them. Every coordinate that matters is a small
integer (or a multiple of 1/2) offset by a power of ten, so the float data are the geometry
exactly: the quads are exactly planar, the tangent spheres exactly tangent, and what the tests
require of the images (tests/support/analytic_oracle.h) is true of the data, not only of the
numbers that were meant.

Usage: scripts/make-hard-scenes.py
"""

import json
import math
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HARD = os.path.join(ROOT, "scenes", "hard")
MESHES = os.path.join(ROOT, "scenes", "meshes")

WHITE = {"name": "white", "diffuse": [0.8, 0.8, 0.8], "ka": 0.1, "kd": 0.8}


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def add(a, b):
    return [a[i] + b[i] for i in range(3)]


def scale(a, s):
    return [a[i] * s for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def norm(a):
    n = math.sqrt(sum(x * x for x in a))
    return [x / n for x in a]


def rounded(v, digits=3):
    return [round(x, digits) for x in v]


def scene(name, description, camera, lights, materials, **objects):
    doc = {
        "format": "raylab-scene",
        "version": 1,
        "name": name,
        "description": description,
        "camera": camera,
        "background": [0, 0, 0],
        "ambient": {"color": [1, 1, 1], "intensity": 1},
        "lights": lights,
        "materials": materials,
    }
    doc.update(objects)
    return doc


def lattice(origin, u, v, n, material, vertices, faces, flip=False):
    """An n x n grid of parallelograms origin + i u + j v, two triangles each, vertices shared."""
    base = len(vertices)
    for j in range(n + 1):
        for i in range(n + 1):
            vertices.append(add(origin, add(scale(u, i), scale(v, j))))
    for j in range(n):
        for i in range(n):
            a = base + j * (n + 1) + i
            b, c, d = a + 1, a + n + 2, a + n + 1
            tris = [[a, b, c], [a, c, d]]
            for t in tris:
                faces.append((t[::-1] if flip else t) + [material])


def quad(p, u, v, material, vertices, faces, both_windings=False):
    lattice(p, u, v, 1, material, vertices, faces)
    if both_windings:  # the same quad again, wound the other way: a two-sided face
        lattice(p, u, v, 1, material, vertices, faces, flip=True)


def box(lo, hi, material, vertices, faces):
    """Six faces, outward winding, 12 triangles; its own 8-corner quads (no shared vertices)."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    quad([x0, y0, z0], [0, 0, z1 - z0], [0, y1 - y0, 0], material, vertices, faces)  # -x
    quad([x1, y0, z0], [0, y1 - y0, 0], [0, 0, z1 - z0], material, vertices, faces)  # +x
    quad([x0, y0, z0], [x1 - x0, 0, 0], [0, 0, z1 - z0], material, vertices, faces)  # -y
    quad([x0, y1, z0], [0, 0, z1 - z0], [x1 - x0, 0, 0], material, vertices, faces)  # +y
    quad([x0, y0, z0], [0, y1 - y0, 0], [x1 - x0, 0, 0], material, vertices, faces)  # -z
    quad([x0, y0, z1], [x1 - x0, 0, 0], [0, y1 - y0, 0], material, vertices, faces)  # +z


def coplanar(distance):
    # A tilted floor of 6 x 6 parallelograms at (D, D, D): integer vertices, so exactly planar
    # in float at every distance (below 2^24), with 60 interior shared edges and 25 vertices
    # shared by six triangles. Nothing can shadow it.
    d = distance
    origin = [d, d, d]
    u, v, n = [8, 2, 0], [0, 1, 8], 6
    vertices, faces = [], []
    lattice(origin, u, v, n, 0, vertices, faces)
    centre = add(origin, scale(add(u, v), n / 2))
    up = norm(scale(cross(u, v), -1))  # the side the camera and the lights are on
    uh, vh = norm(u), norm(v)
    eye = add(centre, add(scale(up, 30), scale(vh, -45)))
    grazing = scale(add(scale(up, math.sin(math.radians(2))), scale(uh, math.cos(math.radians(2)))),
                    -1)
    steep = scale(add(scale(up, math.sin(math.radians(60))), scale(vh, math.cos(math.radians(60)))),
                  -1)
    label = "1e%d" % round(math.log10(d))
    return scene(
        "coplanar-" + label,
        "A tilted floor of 72 coplanar triangles (6 x 6 integer parallelograms) with its corner at "
        "(%g, %g, %g), under a grazing red directional light (2 degrees above the plane) and a "
        "steep blue one (60 degrees). Nothing can shadow a flat floor: every floor pixel must show "
        "both lights. A hit point rounded below the plane sees the neighbouring triangle a "
        "rounding error away (black pixels along the shared edges)." % (d, d, d),
        {"position": rounded(eye), "look_at": rounded(centre), "up": rounded(up, 6), "fov": 50,
         "width": 160, "height": 90},
        [{"type": "directional", "direction": rounded(grazing, 6), "intensity": 4,
          "color": [1, 0, 0]},
         {"type": "directional", "direction": rounded(steep, 6), "intensity": 0.5,
          "color": [0, 0, 1]}],
        [WHITE],
        vertices=vertices, faces=faces)


def card_obj():
    # A two-sided card as many OBJ exporters write one: the quad twice, once per winding.
    return "\n".join([
        "# A two-sided unit card in the x-y plane, written as two coincident pairs of triangles of",
        "# opposite winding (what many exporters write for two-sided geometry). Made up for raylab.",
        "o card",
        "v -0.5 -0.5 0",
        "v 0.5 -0.5 0",
        "v 0.5 0.5 0",
        "v -0.5 0.5 0",
        "f 1 2 3",
        "f 1 3 4",
        "f 1 3 2",
        "f 1 4 3",
        ""])


def coincident_card():
    vertices, faces = [], []
    quad([-12, -3, -6], [24, 0, 0], [0, 0, 24], 1, vertices, faces)  # floor, y = -3
    return scene(
        "coincident-card",
        "Two-sided cards from an OBJ mesh of two coincident pairs of triangles with opposite "
        "winding, lit from the front by a directional and a point light; a point light behind "
        "the cards lights only their back. Every card pixel must show the front lights and none "
        "of the back one: a ray leaving one triangle must not stop on its coincident twin (11-18% "
        "black pixels before), and no light may pass through.",
        {"position": [0, 1, -10], "look_at": [0, 0, 0], "fov": 50, "width": 160, "height": 90},
        [{"type": "directional", "direction": [0.3, -0.4, 1], "intensity": 0.6},
         {"type": "point", "position": [-2, 2, -5], "intensity": 12, "color": [1, 0.8, 0.6]},
         {"type": "point", "position": [1, 0.5, 4], "intensity": 20, "color": [0.2, 0.4, 1]}],
        [dict(WHITE, name="card", diffuse=[0.9, 0.6, 0.3]), dict(WHITE, name="floor")],
        vertices=vertices, faces=faces,
        meshes=[
            {"obj": "../meshes/two-sided-card.obj", "material": "card",
             "transform": {"scale": 4, "translate": [-2.5, 0, 0]}},
            {"obj": "../meshes/two-sided-card.obj", "material": "card",
             "transform": {"scale": [3, 4, 1], "rotate_y": 30, "translate": [2.5, 0, 0.5]}},
        ])


def back_to_back():
    # Near (1000, 0, 1000): two boxes sharing a face (so that face is there twice, back to
    # back), a box on top of another, all resting on the floor (their bottoms coincide with
    # it), and a wall written as one quad with both windings.
    o = [1000, 0, 1000]
    vertices, faces = [], []
    quad(add(o, [-12, 0, -8]), [0, 0, 24], [24, 0, 0], 1, vertices, faces)  # floor, y = 0
    box(add(o, [-4, 0, 0]), add(o, [-1, 3, 3]), 0, vertices, faces)
    box(add(o, [-1, 0, 0]), add(o, [2, 2, 3]), 0, vertices, faces)  # shares x = -1 with the first
    box(add(o, [-1, 2, 0]), add(o, [1, 4, 2]), 0, vertices, faces)  # on top of the second
    quad(add(o, [4, 0, -1]), [0, 0, 4], [0, 3, 0], 0, vertices, faces, both_windings=True)
    eye = add(o, [-3, 9, -14])
    return scene(
        "back-to-back",
        "Near (1000, 0, 1000): boxes sharing faces (coincident back-to-back triangles), a box "
        "stacked on another, boxes resting on the floor (their bottoms coincident with it), and "
        "a two-sided wall, under a directional and a point light. Every face must be lit or "
        "shadowed as the geometry says: no black speckle on a face whose twin lies behind it, "
        "and contact shadows on the floor at the foot of each box (no light under them).",
        {"position": eye, "look_at": add(o, [0, 1, 1]), "fov": 50, "width": 160, "height": 90},
        [{"type": "directional", "direction": [0.5, -1, -0.5], "intensity": 0.7},
         {"type": "point", "position": add(o, [-7, 6, -4]), "intensity": 40,
          "color": [0.6, 0.8, 1]}],
        [dict(WHITE, name="box", diffuse=[0.4, 0.7, 0.4]), dict(WHITE, name="floor")],
        vertices=vertices, faces=faces)


def touching_spheres():
    vertices, faces = [], []
    quad([-10, 0, -6], [0, 0, 20], [20, 0, 0], 1, vertices, faces)  # floor, y = 0
    quad([-3, 0, -6], [0, 4, 0], [0, 0, 14], 1, vertices, faces)  # wall, x = -3
    spheres = [
        {"center": [0, 1, 0], "radius": 1, "material": 0},  # on the floor
        {"center": [2, 1, 0], "radius": 1, "material": 0},  # touching the first, on the floor
        {"center": [4, 1, 0], "radius": 1, "material": 0},
        {"center": [2, 2.5, 0], "radius": 0.5, "material": 0},  # on top of the middle one
        {"center": [-2, 1, 3], "radius": 1, "material": 0},  # against the wall and the floor
        {"center": [1, 0.5, -2.5], "radius": 0.5, "material": 0},
        {"center": [2, 0.5, -2.5], "radius": 0.5, "material": 0},
    ]
    return scene(
        "touching-spheres",
        "Spheres resting on a triangle floor, touching each other in a row, one on top of "
        "another and one against a triangle wall, under a directional and a point light. Lit "
        "where the light reaches, unlit in the contact shadows: no light leaking between "
        "surfaces that touch, no self-shadowing beside the contacts.",
        {"position": [1, 5, -9], "look_at": [1, 0.8, 0], "fov": 50, "width": 160, "height": 90},
        [{"type": "directional", "direction": [-0.3, -1, -0.6], "intensity": 0.7},
         {"type": "point", "position": [5, 6, -4], "intensity": 30, "color": [1, 0.9, 0.7]}],
        [dict(WHITE, name="ball", diffuse=[0.8, 0.3, 0.3]), dict(WHITE, name="floor")],
        spheres=spheres, vertices=vertices, faces=faces)


def overlapping_spheres():
    # Near (1000, 0, -1000): spheres overlapping spheres, one sunk into the floor, one cut by a
    # triangle through its centre, and two coincident spheres (the same sphere twice).
    o = [1000, 0, -1000]
    vertices, faces = [], []
    quad(add(o, [-10, 0, -6]), [0, 0, 20], [20, 0, 0], 1, vertices, faces)  # floor, y = 0
    quad(add(o, [3, 0, -0.5]), [0, 3, 0], [3, 0, 0], 1, vertices, faces)  # a card through a ball
    spheres = [
        {"center": add(o, [0, 1, 0]), "radius": 1, "material": 0},
        {"center": add(o, [1.25, 1.25, 0]), "radius": 1, "material": 0},  # overlaps the first
        {"center": add(o, [-3, 0.5, 0]), "radius": 1, "material": 0},  # sunk into the floor
        {"center": add(o, [4.5, 1.5, -0.5]), "radius": 1, "material": 0},  # cut by the card
        {"center": add(o, [-1, 0.5, -3]), "radius": 0.75, "material": 0},  # twice: coincident
        {"center": add(o, [-1, 0.5, -3]), "radius": 0.75, "material": 0},
    ]
    return scene(
        "overlapping-spheres",
        "Near (1000, 0, -1000): spheres overlapping spheres, a sphere sunk into the triangle "
        "floor, a sphere cut by a triangle card through it, and one sphere written twice "
        "(coincident), under a directional and a point light. Lit and unlit as the geometry "
        "says, with no speckle on the coincident pair.",
        {"position": add(o, [0.5, 6, -10]), "look_at": add(o, [0.5, 0.8, 0]), "fov": 50,
         "width": 160, "height": 90},
        [{"type": "directional", "direction": [0.4, -1, -0.6], "intensity": 0.7},
         {"type": "point", "position": add(o, [-4, 5, -5]), "intensity": 30,
          "color": [0.7, 0.9, 1]}],
        [dict(WHITE, name="ball", diffuse=[0.3, 0.5, 0.8]), dict(WHITE, name="floor")],
        spheres=spheres, vertices=vertices, faces=faces)


def light_on_surface():
    # Seen straight down from (0, 6, 0): at an odd resolution the centre pixel's ray is exactly
    # (0, -1, 0) and meets the floor exactly at the origin, a vertex of the floor grid, where a
    # point light lies. A spot light lies on a sphere's top, a point light at another sphere's
    # centre (inside it), and one at the corner of a tilted card, in its plane.
    vertices, faces = [], []
    lattice([-8, 0, -8], [4, 0, 0], [0, 0, 4], 4, 1, vertices, faces)  # floor, y = 0
    # A tilted card whose corner (0.5 above the floor) holds a point light in its plane.
    quad([2, 0.5, 2], [3, 1, 0], [0, 1, 3], 1, vertices, faces)
    return scene(
        "light-on-surface",
        "Lights at zero distance from the surface they light: a point light on the floor at the "
        "exact point the centre pixel's ray meets (at the scene's own odd resolution), a spot "
        "light on a sphere's top, a point light at another sphere's centre and one in the plane "
        "of a tilted card. A light in the tangent plane of a point gives it nothing (N.L = 0), a "
        "light at the point itself too (docs/model.md): every pixel finite, the floor lit only "
        "by the directional light.",
        {"position": [0, 6, 0], "basis": {"forward": [0, -1, 0], "up": [0, 0, 1],
                                           "right": [1, 0, 0]},
         "fov": 90, "width": 161, "height": 91},
        [{"type": "directional", "direction": [0.3, -1, 0.2], "intensity": 0.5},
         {"type": "point", "position": [0, 0, 0], "intensity": 5},
         {"type": "spot", "position": [-3, 2, 3], "direction": [0, 1, 0], "angle": 60,
          "intensity": 5},
         {"type": "point", "position": [3, 1, -3], "intensity": 5},
         {"type": "point", "position": [2, 0.5, 2], "intensity": 5, "color": [1, 0.5, 0.5]}],
        [dict(WHITE, name="ball", diffuse=[0.8, 0.8, 0.3]), dict(WHITE, name="floor")],
        spheres=[{"center": [-3, 1, 3], "radius": 1, "material": 0},
                 {"center": [3, 1, -3], "radius": 1, "material": 0}],
        vertices=vertices, faces=faces)


def write_json(path, doc):
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


def main():
    for d in (1000, 10000, 100000):
        doc = coplanar(d)
        write_json(os.path.join(HARD, doc["name"] + ".json"), doc)
    for make in (coincident_card, back_to_back, touching_spheres, overlapping_spheres,
                 light_on_surface):
        doc = make()
        write_json(os.path.join(HARD, doc["name"] + ".json"), doc)
    with open(os.path.join(MESHES, "two-sided-card.obj"), "w") as f:
        f.write(card_obj())


if __name__ == "__main__":
    main()
