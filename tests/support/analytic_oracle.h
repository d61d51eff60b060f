// What a direct-lighting image of a scene must show, worked out without the renderer: camera
// and shadow rays against the scene's spheres and triangles in long double, from the scene's
// float data, every decision kept only where it holds with a margin far above float rounding of
// the data (silhouettes, shadow edges, creases and surfaces near a ray's ends are left out).
// For scenes of diffuse, opaque materials (ka, kd; no ks, reflection or transparency: checked)
// the expected colour of a kept pixel is exact:
//     ka * diffuse * ambient + sum over the lights that reach the point: kd * diffuse * N.L * E
// with docs/model.md's E for directional, point and spot lights, and nothing from a light in
// the point's tangent plane or at the point itself (the model's rule for lights at zero
// distance). The spawning hard cases (scenes/hard/) hold every variant to it: a black pixel
// where nothing can block the light, or a lit one under an object resting on another, fails it,
// whatever the reference draws.
//
// Coplanar triangles of one material form one surface (the tilted floors, the cards), so a ray
// through an edge they share is inside the surface, not on a silhouette: only the surface's
// open edges (those not shared by two of its triangles lying on opposite sides) bound it. A
// sphere written twice, or a triangle written twice, is one surface too.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "renderers/core/camera.h"
#include "renderers/core/image.h"
#include "renderers/scene/scene.h"

namespace raylab::testing {

struct OracleOptions {
  // Margins, as a fraction of the scene's extent (its bounding box's diagonal), plus a number
  // of float rounding steps of its largest coordinate: far from the origin the float data are
  // coarse (1/128 at 1e5) and a float variant's points are only that good.
  long double relative_margin = 2e-3L;
  long double float_steps = 64;
  long double cos_margin = 2e-3L;  // |N.L| below this: the light's side is not decided
};

struct OraclePixel {
  bool robust = false;
  Vec3d expected{};
  uint8_t lit = 0, shadowed = 0;  // decided pixels: light samples reaching it, blocked before it
};

struct OracleImage {
  uint32_t width = 0, height = 0;
  std::vector<OraclePixel> pixels;
  uint64_t robust = 0;      // pixels whose expected colour is decided
  uint64_t on_surface = 0;  // of those, pixels showing a surface (not the background)
  uint64_t lit = 0;         // light samples that reach a decided surface point
  uint64_t shadowed = 0;    // light samples blocked on their way to one (N.L > 0)
};

namespace oracle_detail {

using LD = long double;

struct V {
  LD x = 0, y = 0, z = 0;
};
inline V operator+(V a, V b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
inline V operator-(V a, V b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
inline V operator*(V a, LD s) {
  return {a.x * s, a.y * s, a.z * s};
}
inline LD dot(V a, V b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
inline V cross(V a, V b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline LD len(V a) {
  return std::sqrt(dot(a, a));
}
inline V unit(V a) {
  return a * (1 / len(a));
}
inline V of(const Vec3f& v) {
  return {v.x, v.y, v.z};
}
inline bool same(V a, V b) {
  return a.x == b.x && a.y == b.y && a.z == b.z;
}

// Triangles that are coplanar (exactly, as the data are) and of one material: one surface.
struct Surface {
  bool sphere = false;
  uint32_t material = 0;
  // Sphere.
  V centre;
  LD radius = 0;
  // Plane: unit normal and offset; the triangles and the union's open edges.
  V normal;
  LD offset = 0;
  std::vector<std::array<V, 3>> triangles;
  std::vector<std::array<V, 2>> open_edges;
};

enum class Answer { Yes, No, Maybe };

// Distance from q to the segment [a, b].
inline LD segment_distance(V q, V a, V b) {
  const V ab = b - a;
  LD s = dot(q - a, ab) / dot(ab, ab);
  s = s < 0 ? 0 : (s > 1 ? 1 : s);
  return len(q - (a + ab * s));
}

// Either winding.
inline bool in_triangle(V q, const std::array<V, 3>& t, V n) {
  bool negative = false, positive = false;
  for (int i = 0; i < 3; ++i) {
    const LD e = dot(cross(t[(i + 1) % 3] - t[i], q - t[i]), n);
    negative = negative || e < 0;
    positive = positive || e > 0;
  }
  return !(negative && positive);
}

// Whether the point q of the surface's plane is inside the surface: Maybe within `margin` of
// an open edge.
inline Answer inside(const Surface& s, V q, LD margin) {
  for (const auto& e : s.open_edges)
    if (segment_distance(q, e[0], e[1]) <= margin) return Answer::Maybe;
  for (const auto& t : s.triangles)
    if (in_triangle(q, t, s.normal)) return Answer::Yes;
  return Answer::No;
}

// The scene's surfaces.
inline std::vector<Surface> surfaces_of(const Scene& scene) {
  std::vector<Surface> out;
  for (size_t i = 0; i < scene.spheres.size(); ++i) {
    const Vec4f& s = scene.spheres[i];
    const V c{s.x, s.y, s.z};
    bool merged = false;
    for (Surface& o : out)
      if (o.sphere && same(o.centre, c) && o.radius == s.w &&
          o.material == scene.sphere_material[i])
        merged = true;
    if (merged) continue;
    Surface sf;
    sf.sphere = true;
    sf.material = scene.sphere_material[i];
    sf.centre = c;
    sf.radius = s.w;
    out.push_back(sf);
  }
  const size_t first_plane = out.size();
  for (size_t i = 0; i < scene.triangles.size(); ++i) {
    const Vec3u t = scene.triangles[i];
    const std::array<V, 3> tri{of(scene.vertices[t.x]), of(scene.vertices[t.y]),
                               of(scene.vertices[t.z])};
    const V n = unit(cross(tri[1] - tri[0], tri[2] - tri[0]));
    Surface* into = nullptr;
    for (size_t k = first_plane; k < out.size() && !into; ++k) {
      Surface& o = out[k];
      if (o.material != scene.triangle_material[i]) continue;
      // Coplanar: every vertex on the other's plane, to rounding of the long double normal.
      const LD scale = 1e-12L * (1 + len(tri[0]));
      bool coplanar = true;
      for (const V& v : tri)
        if (std::fabs(dot(o.normal, v) - o.offset) > scale) coplanar = false;
      if (coplanar) into = &o;
    }
    if (!into) {
      out.push_back({});
      into = &out.back();
      into->material = scene.triangle_material[i];
      into->normal = n;
      into->offset = dot(n, tri[0]);
    }
    into->triangles.push_back(tri);
  }
  // Open edges: an edge is inside the surface when two of its triangles lie on opposite sides.
  for (size_t k = first_plane; k < out.size(); ++k) {
    Surface& s = out[k];
    for (size_t a = 0; a < s.triangles.size(); ++a) {
      for (int e = 0; e < 3; ++e) {
        const V p = s.triangles[a][e], q = s.triangles[a][(e + 1) % 3];
        const V third = s.triangles[a][(e + 2) % 3];
        const LD side = dot(cross(q - p, third - p), s.normal);
        bool across = false;
        for (size_t b = 0; b < s.triangles.size() && !across; ++b) {
          if (b == a) continue;
          for (int f = 0; f < 3 && !across; ++f) {
            const V r = s.triangles[b][f], w = s.triangles[b][(f + 1) % 3];
            if (!((same(r, p) && same(w, q)) || (same(r, q) && same(w, p)))) continue;
            const V other = s.triangles[b][(f + 2) % 3];
            across = dot(cross(q - p, other - p), s.normal) * side < 0;
          }
        }
        if (!across) s.open_edges.push_back({p, q});
      }
    }
  }
  return out;
}

// A ray's meeting with a surface: Yes at t, No, or Maybe at t (too close to an edge or a
// tangent to tell). A sphere gives its interval [t, t_far] (a shadow ray is blocked by any of
// it); a plane gives t_far = t.
struct Meeting {
  Answer answer = Answer::No;
  LD t = 0, t_far = 0;
};

inline Meeting meet(const Surface& s, V o, V d, LD margin) {
  Meeting m;
  if (s.sphere) {
    const V f = o - s.centre;
    const LD b = dot(f, d);
    const LD closest2 = dot(f, f) - b * b;  // squared distance of the line from the centre
    const LD clearance = s.radius - std::sqrt(closest2 > 0 ? closest2 : 0);
    if (clearance < -margin) return m;
    const LD disc = s.radius * s.radius - closest2;
    const LD root = std::sqrt(disc > 0 ? disc : 0);
    m.t = -b - root;
    m.t_far = -b + root;
    m.answer = clearance > margin ? Answer::Yes : Answer::Maybe;
    return m;
  }
  const LD den = dot(s.normal, d);
  if (den == 0) return m;  // parallel: not met (a ray in the plane is a Maybe below)
  m.t = m.t_far = (s.offset - dot(s.normal, o)) / den;
  m.answer = inside(s, o + d * m.t, margin);
  return m;
}

}  // namespace oracle_detail

// The oracle's image of `scene` at width x height, one ray per pixel through its centre.
inline OracleImage direct_lighting_oracle(const Scene& scene, uint32_t width, uint32_t height,
                                          const OracleOptions& options = {}) {
  using namespace oracle_detail;
  for (const Material& m : scene.materials) {
    EXPECT_EQ(m.ks, 0.0f) << "the oracle draws diffuse materials only";
    EXPECT_EQ(m.reflectivity, 0.0f) << "the oracle draws direct light only";
    EXPECT_EQ(m.transparency, 0.0f) << "the oracle draws opaque materials only";
  }
  const std::vector<Surface> surfaces = surfaces_of(scene);

  // Margins from the scene's extent and magnitude.
  V lo{1e30L, 1e30L, 1e30L}, hi{-1e30L, -1e30L, -1e30L};
  auto grow = [&](V p, LD r) {
    lo = {std::min(lo.x, p.x - r), std::min(lo.y, p.y - r), std::min(lo.z, p.z - r)};
    hi = {std::max(hi.x, p.x + r), std::max(hi.y, p.y + r), std::max(hi.z, p.z + r)};
  };
  for (const Surface& s : surfaces) {
    if (s.sphere) grow(s.centre, s.radius);
    for (const auto& t : s.triangles)
      for (const V& v : t) grow(v, 0);
  }
  grow(of(scene.camera.position), 0);
  const LD magnitude = std::max({std::fabs(lo.x), std::fabs(lo.y), std::fabs(lo.z), std::fabs(hi.x),
                                 std::fabs(hi.y), std::fabs(hi.z)});
  const LD margin = options.relative_margin * len(hi - lo) +
                    options.float_steps * std::ldexp(1.0L, -24) * magnitude;

  OracleImage out;
  out.width = width;
  out.height = height;
  out.pixels.resize(size_t(width) * height);
  Camera cam = scene.camera;
  const SceneView view = scene.view();  // fills tan_half_fov
  cam.tan_half_fov = view.camera.tan_half_fov;
  for (uint32_t y = 0; y < height; ++y) {
    for (uint32_t x = 0; x < width; ++x) {
      const Ray<double> ray = camera_ray<Fp64>(cam, width, height, x, y, 1, RngKey{0, 0, 0});
      const V o{ray.origin.x, ray.origin.y, ray.origin.z};
      const V d = unit(V{ray.dir.x, ray.dir.y, ray.dir.z});
      // The nearest surface met for sure, decided only if nothing else (met for sure or
      // perhaps) lies before it or within the margin of it: a silhouette, a crease.
      const Surface* hit = nullptr;
      LD t_hit = 1e30L;
      std::vector<std::pair<const Surface*, LD>> met;
      bool undecided = false;
      for (const Surface& s : surfaces) {
        const Meeting m = meet(s, o, d, margin);
        if (m.answer == Answer::No) continue;
        if (std::fabs(m.t) <= margin) undecided = true;  // the camera on a surface
        const LD t = m.t > margin ? m.t : m.t_far;  // a camera inside a sphere sees its far side
        if (t <= margin) continue;
        met.push_back({&s, t});
        if (m.answer == Answer::Yes && t < t_hit) {
          hit = &s;
          t_hit = t;
        }
      }
      for (const auto& [s, t] : met)
        if (s != hit && t < t_hit + margin) undecided = true;
      if (undecided) continue;
      OraclePixel& px = out.pixels[size_t(y) * width + x];
      if (!hit) {
        px.robust = true;
        px.expected = Vec3d(scene.background);
        ++out.robust;
        continue;
      }
      const V p = o + d * t_hit;
      V n = hit->sphere ? unit(p - hit->centre) : hit->normal;
      if (dot(n, d) > 0) n = n * -1;
      const Material& m = scene.materials[hit->material];
      const V diffuse = of(m.diffuse);
      V c{diffuse.x * LD(scene.ambient.x) * m.ka, diffuse.y * LD(scene.ambient.y) * m.ka,
          diffuse.z * LD(scene.ambient.z) * m.ka};
      uint64_t lit = 0, shadowed = 0;
      for (const Light& light : scene.lights) {
        if (light.kind == LightKind::Area) {
          undecided = true;  // sampled: not drawn by the oracle
          break;
        }
        V to_light;
        LD dist = 1e30L, height_above = 0;
        V radiance = of(light.color) * LD(light.intensity);
        if (light.kind == LightKind::Directional) {
          to_light = unit(of(light.direction) * -1);
          height_above = dot(n, to_light);
          if (std::fabs(height_above) <= options.cos_margin) {
            undecided = true;
            break;
          }
        } else {
          const V dl = of(light.position) - p;
          height_above = dot(n, dl);
          // The model's rule: a light in the tangent plane (or at the point) gives nothing. The
          // scenes put such lights exactly on their surfaces; one merely near is undecided.
          if (height_above == 0) continue;
          if (std::fabs(height_above) <= margin) {
            undecided = true;
            break;
          }
          dist = len(dl);
          to_light = dl * (1 / dist);
          radiance = radiance * (1 / (dist * dist));
          if (light.kind == LightKind::Spot) {
            const LD cos_a = -dot(to_light, unit(of(light.direction)));
            const LD lo_c = light.cos_outer, hi_c = light.cos_inner;
            LD s = hi_c > lo_c ? (cos_a - lo_c) / (hi_c - lo_c) : (cos_a >= hi_c ? 1 : 0);
            s = s < 0 ? 0 : (s > 1 ? 1 : s);
            radiance = radiance * (s * s * (3 - 2 * s));
          }
        }
        if (height_above <= 0) continue;  // the light is behind the surface
        // Shadow ray from p: blocked for sure, clear for sure, or undecided.
        Answer blocked = Answer::No;
        for (const Surface& s : surfaces) {
          if (&s == hit) continue;  // a plane or a sphere does not shadow its own lit side
          const Meeting mt = meet(s, p, to_light, margin);
          if (mt.answer == Answer::No) continue;
          if (mt.t_far < -margin || mt.t > dist + margin) continue;  // behind p or the light
          if (!s.sphere && std::fabs(mt.t - dist) <= margin) {
            // A plane through the light: exactly through it does not block (the model's rule).
            if (dot(s.normal, of(light.position)) - s.offset == 0) continue;
            blocked = Answer::Maybe;
            continue;
          }
          if (mt.answer == Answer::Yes && mt.t_far > margin && mt.t < dist - margin) {
            blocked = Answer::Yes;
            break;
          }
          blocked = Answer::Maybe;
        }
        if (blocked == Answer::Maybe) {
          undecided = true;
          break;
        }
        if (blocked == Answer::Yes) {
          ++shadowed;
          continue;
        }
        ++lit;
        const LD k = LD(m.kd) * dot(n, to_light);
        c = c + V{diffuse.x * radiance.x, diffuse.y * radiance.y, diffuse.z * radiance.z} * k;
      }
      if (undecided) continue;
      px.robust = true;
      px.expected = Vec3d(double(c.x), double(c.y), double(c.z));
      px.lit = uint8_t(lit);
      px.shadowed = uint8_t(shadowed);
      ++out.robust;
      ++out.on_surface;
      out.lit += lit;
      out.shadowed += shadowed;
    }
  }
  return out;
}

// Every decided pixel of `image` is the oracle's colour: within `relative` of it per channel,
// plus `absolute` (float shading and the float normal's rounding; a missing light or a wrong
// shadow is far larger in these scenes).
inline ::testing::AssertionResult matches_oracle(const Image& image, const OracleImage& oracle,
                                                 double relative = 1e-2, double absolute = 2e-3) {
  if (image.width != oracle.width || image.height != oracle.height)
    return ::testing::AssertionFailure() << "image size differs from the oracle's";
  uint64_t wrong = 0, dark = 0;
  std::string first;
  for (size_t i = 0; i < image.pixels.size(); ++i) {
    const OraclePixel& o = oracle.pixels[i];
    const Vec3f& p = image.pixels[i];
    const bool finite = std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
    if (!o.robust && finite) continue;
    const double got[3] = {p.x, p.y, p.z}, want[3] = {o.expected.x, o.expected.y, o.expected.z};
    bool bad = !finite;
    for (int c = 0; c < 3 && !bad; ++c)
      bad = std::fabs(got[c] - want[c]) > relative * std::fabs(want[c]) + absolute;
    if (!bad) continue;
    ++wrong;
    if (finite && got[0] + got[1] + got[2] < want[0] + want[1] + want[2]) ++dark;
    if (first.empty())
      first = "pixel (" + std::to_string(i % image.width) + ", " + std::to_string(i / image.width) +
              ") is (" + std::to_string(got[0]) + ", " + std::to_string(got[1]) + ", " +
              std::to_string(got[2]) + "), must be (" + std::to_string(want[0]) + ", " +
              std::to_string(want[1]) + ", " + std::to_string(want[2]) + ")";
  }
  if (wrong == 0) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << wrong << " of " << oracle.robust << " decided pixels differ from the oracle (" << dark
         << " darker: light lost, " << wrong - dark << " brighter or not finite); first: " << first;
}

}  // namespace raylab::testing
