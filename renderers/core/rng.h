// Counter-based random numbers (Philox4x32-10, Salmon et al., SC'11), identical on host and
// device. A draw is a pure function of (seed, pixel, sample, node, purpose): every variant, in
// any order and on any thread, gets the same numbers for the same decision, so images match
// across variants up to float rounding.
#pragma once

#include <cstdint>

#include "hd.h"

namespace raylab {

// What a random number decides. Part of the counter, so decisions never share a stream.
enum class Purpose : uint32_t {
  PixelJitter = 1,
  AreaLightSample = 2,  // combined with the light index and the sample index, see rng_counter
  GlossyReflection = 3,
  GlossyRefraction = 4,
};

struct Random4 {
  uint32_t v[4];
};

RAYLAB_HD RAYLAB_INLINE uint32_t mulhilo32(uint32_t a, uint32_t b, uint32_t* hi) {
  uint64_t product = uint64_t(a) * uint64_t(b);
  *hi = uint32_t(product >> 32);
  return uint32_t(product);
}

RAYLAB_HD RAYLAB_INLINE Random4 philox4x32_10(uint32_t c0, uint32_t c1, uint32_t c2, uint32_t c3,
                                              uint32_t k0, uint32_t k1) {
  constexpr uint32_t kMul0 = 0xD2511F53u, kMul1 = 0xCD9E8D57u;
  constexpr uint32_t kWeyl0 = 0x9E3779B9u, kWeyl1 = 0xBB67AE85u;
  for (int round = 0; round < 10; ++round) {
    uint32_t hi0, hi1;
    uint32_t lo0 = mulhilo32(kMul0, c0, &hi0);
    uint32_t lo1 = mulhilo32(kMul1, c2, &hi1);
    uint32_t n0 = hi1 ^ c1 ^ k0;
    uint32_t n2 = hi0 ^ c3 ^ k1;
    c0 = n0;
    c1 = lo1;
    c2 = n2;
    c3 = lo0;
    k0 += kWeyl0;
    k1 += kWeyl1;
  }
  return {{c0, c1, c2, c3}};
}

// 24 random bits scaled by 2^-24: exact in float and in double, so the reference (double) and
// the float variants see bit-identical samples in [0, 1).
RAYLAB_HD RAYLAB_INLINE float to_unit_float(uint32_t bits) {
  return float(bits >> 8) * (1.0f / 16777216.0f);
}

struct RngKey {
  uint64_t seed;
  uint32_t pixel;
  uint32_t sample;
};

// Four uniform numbers in [0, 1) for one decision. `node` is the ray's place in the ray tree
// (1 = camera ray, 2n = reflection of n, 2n+1 = refraction of n), so sibling rays at the same
// depth draw different numbers and recursive and iterative variants agree.
RAYLAB_HD RAYLAB_INLINE Random4 draw(const RngKey& key, uint32_t node, Purpose purpose,
                                     uint32_t sub = 0) {
  return philox4x32_10(key.pixel, key.sample, node, uint32_t(purpose) | (sub << 8),
                       uint32_t(key.seed), uint32_t(key.seed >> 32));
}

}  // namespace raylab
