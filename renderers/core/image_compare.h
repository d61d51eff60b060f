// Error of an image against a reference, over all channels of all pixels.
#pragma once

#include <cstdint>

#include "image.h"

namespace raylab {

struct ImageError {
  double rmse = 0;          // sqrt(mean((a - b)^2))
  double psnr_db = 0;       // 10 log10(1 / mse), peak 1; +inf when identical
  double relative_mse = 0;  // mean((a - b)^2 / (b^2 + 1e-2)), the usual rendering metric
  double max_abs = 0;       // largest |a - b| over channels
  double mean_abs = 0;
  uint64_t nan_or_inf = 0;        // pixels of `test` with a NaN or Inf channel
  uint64_t differing_pixels = 0;  // pixels with any channel differing by more than `threshold`
  double differing_fraction = 0;
};

// Throws std::invalid_argument when the sizes differ. Non-finite pixels are counted and
// left out of the other statistics.
ImageError compare_images(const Image& test, const Image& reference, double threshold = 1.0 / 255);

}  // namespace raylab
