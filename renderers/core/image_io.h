// Image files. PNG: 8-bit, values clamped to [0,1] then sRGB-encoded (docs/model.md says why);
// PFM: linear float, lossless, what error measurements read; PPM: the paper's habit (8-bit,
// same encoding as PNG). Errors throw std::runtime_error naming the file.
#pragma once

#include <string>

#include "image.h"

namespace raylab {

void write_png(const Image& image, const std::string& path);
void write_pfm(const Image& image, const std::string& path);
void write_ppm(const Image& image, const std::string& path);
// Picks the format from the extension (.png, .pfm, .ppm).
void write_image(const Image& image, const std::string& path);

Image read_pfm(const std::string& path);
// Decodes sRGB back to linear.
Image read_png(const std::string& path);
Image read_image(const std::string& path);

float srgb_encode(float linear);
float srgb_decode(float encoded);

}  // namespace raylab
