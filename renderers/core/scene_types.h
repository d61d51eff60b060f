// The records every renderer reads, on host and device. Plain structs, no virtual functions, no
// pointers between objects: a scene is a handful of flat arrays (see scene_view.h), so uploading
// it is one copy per array and a warp reading neighbouring objects reads neighbouring bytes.
//
// Record sizes (checked by static_assert below; the paper's spheres were 24 B plus a vtable
// pointer, its triangles 60 B, section 6.1):
//   sphere     16 B  centre + radius in one Vec4f: one 128-bit load per intersection test
//   sphere mat  4 B  material index, in its own array: intersection loops never load it
//   triangle   12 B  three uint32 vertex indices into a shared 12 B-per-vertex array
//   tri mat     4 B  per-face material index, own array for the same reason
//   material   64 B  read once per hit, not per test; padded to a 64 B line
//   light      80 B  read once per shading point per light
#pragma once

#include <cstdint>

#include "vec.h"

namespace raylab {

struct Material {
  Vec3f diffuse{0.5f, 0.5f, 0.5f};  // linear RGB in [0, 1] (the paper's 0-255 divided by 255)
  Vec3f specular{1.0f, 1.0f, 1.0f};
  float ka = 0.2f;                   // ambient coefficient
  float kd = 0.5f;                   // diffuse coefficient
  float ks = 0.0f;                   // specular coefficient
  float shininess = 128.0f;          // Blinn-Phong exponent
  float reflectivity = 0.0f;         // weight of the reflected ray
  float transparency = 0.0f;         // weight of the refracted ray
  float ior = 1.1f;                  // the paper hard-codes 1.1 (from 1.0)
  float glossiness = 0.0f;           // perturbation of the reflected direction
  float glossy_transparency = 0.0f;  // perturbation of the refracted direction
  float padding_ = 0.0f;
};
static_assert(sizeof(Material) == 64, "Material is one 64 B record");

enum class LightKind : uint32_t { Point = 0, Directional = 1, Spot = 2, Area = 3 };

struct Light {
  Vec3f position{0, 0, 0};  // point, spot: position; area: centre of the rectangle
  LightKind kind = LightKind::Point;
  Vec3f direction{0, 0, 1};  // directional, spot: the direction light travels (unit)
  float intensity = 1.0f;
  Vec3f color{1, 1, 1};
  float cos_inner = 1.0f;  // spot: full intensity inside this cone (cosine of the half angle)
  Vec3f u_axis{1, 0, 0};   // area: edge vectors of the rectangle, lengths = width and height
  float cos_outer = 0.0f;  // spot: no light outside this cone; smooth falloff in between
  Vec3f v_axis{0, 1, 0};
  uint32_t samples = 1;  // area: n, for n x n stratified samples
};
static_assert(sizeof(Light) == 80, "Light is one 80 B record");

// Resolved camera: an orthonormal basis, so the kernels never see Euler angles or look-at.
struct Camera {
  Vec3f position{0, 0, 0};
  Vec3f forward{0, 0, 1};
  Vec3f up{0, 1, 0};
  Vec3f right{1, 0, 0};
  float vfov_degrees = 30.0f;
  // tan(vfov / 2), filled in by Scene::view(): computed once on the host, so no kernel calls
  // tanf (whose slow path for huge arguments uses double instructions).
  float tan_half_fov = 0.0f;
  uint32_t width = 1280;
  uint32_t height = 720;
};

// What a scene uses. Renderers specialise on it (no refraction code without transparent
// materials) and refuse what they cannot draw.
enum Feature : uint32_t {
  kFeatureSpheres = 1u << 0,
  kFeatureTriangles = 1u << 1,
  kFeatureReflection = 1u << 2,
  kFeatureRefraction = 1u << 3,
  kFeatureGlossy = 1u << 4,
  kFeaturePointLight = 1u << 5,
  kFeatureDirectionalLight = 1u << 6,
  kFeatureSpotLight = 1u << 7,
  kFeatureAreaLight = 1u << 8,
};

}  // namespace raylab
