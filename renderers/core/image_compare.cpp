#include "renderers/core/image_compare.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace raylab {

ImageError compare_images(const Image& test, const Image& reference, double threshold) {
  if (test.width != reference.width || test.height != reference.height)
    throw std::invalid_argument(
        "image sizes differ: " + std::to_string(test.width) + "x" + std::to_string(test.height) +
        " against " + std::to_string(reference.width) + "x" + std::to_string(reference.height));
  ImageError e;
  double sum_sq = 0, sum_rel = 0, sum_abs = 0;
  uint64_t finite_pixels = 0;
  for (size_t i = 0; i < test.pixels.size(); ++i) {
    const Vec3f a = test.pixels[i], b = reference.pixels[i];
    if (!std::isfinite(a.x) || !std::isfinite(a.y) || !std::isfinite(a.z)) {
      ++e.nan_or_inf;
      continue;
    }
    ++finite_pixels;
    bool differs = false;
    for (int c = 0; c < 3; ++c) {
      const double d = double(a[c]) - double(b[c]);
      const double ad = std::fabs(d);
      sum_sq += d * d;
      sum_abs += ad;
      sum_rel += d * d / (double(b[c]) * double(b[c]) + 1e-2);
      if (ad > e.max_abs) e.max_abs = ad;
      if (ad > threshold) differs = true;
    }
    if (differs) ++e.differing_pixels;
  }
  const double n = double(finite_pixels) * 3;
  if (n > 0) {
    const double mse = sum_sq / n;
    e.rmse = std::sqrt(mse);
    e.relative_mse = sum_rel / n;
    e.mean_abs = sum_abs / n;
    e.psnr_db = mse > 0 ? 10.0 * std::log10(1.0 / mse) : std::numeric_limits<double>::infinity();
  }
  e.differing_fraction =
      test.pixels.empty() ? 0 : double(e.differing_pixels) / double(test.pixels.size());
  return e;
}

}  // namespace raylab
