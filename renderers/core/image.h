// Linear float RGB framebuffer. Every variant renders into one; writers (image_io.h) turn it
// into PNG (8-bit, clamped, sRGB-encoded), PFM (float) or PPM.
#pragma once

#include <cstdint>
#include <vector>

#include "vec.h"

namespace raylab {

struct Image {
  uint32_t width = 0, height = 0;
  std::vector<Vec3f> pixels;  // row 0 is the top of the image

  Image() = default;
  Image(uint32_t w, uint32_t h) : width(w), height(h), pixels(size_t(w) * h) {}
  void resize(uint32_t w, uint32_t h) {
    width = w;
    height = h;
    pixels.assign(size_t(w) * h, Vec3f{});
  }
  Vec3f& at(uint32_t x, uint32_t y) { return pixels[size_t(y) * width + x]; }
  const Vec3f& at(uint32_t x, uint32_t y) const { return pixels[size_t(y) * width + x]; }
};

}  // namespace raylab
