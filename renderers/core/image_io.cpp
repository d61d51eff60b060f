#include "renderers/core/image_io.h"

#include <png.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace raylab {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& why) {
  throw std::runtime_error(path + ": " + why);
}

std::string extension(const std::string& path) {
  auto dot = path.rfind('.');
  if (dot == std::string::npos) return "";
  std::string ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext;
}

uint8_t to_byte(float linear) {
  if (!(linear == linear)) return 0;  // NaN shows as black, never as garbage
  return uint8_t(std::lround(srgb_encode(std::clamp(linear, 0.0f, 1.0f)) * 255.0f));
}

std::vector<uint8_t> to_rgb8(const Image& image) {
  std::vector<uint8_t> out(image.pixels.size() * 3);
  for (size_t i = 0; i < image.pixels.size(); ++i) {
    out[3 * i + 0] = to_byte(image.pixels[i].x);
    out[3 * i + 1] = to_byte(image.pixels[i].y);
    out[3 * i + 2] = to_byte(image.pixels[i].z);
  }
  return out;
}

struct FileCloser {
  void operator()(FILE* f) const {
    if (f) std::fclose(f);
  }
};
using File = std::unique_ptr<FILE, FileCloser>;

File open_file(const std::string& path, const char* mode) {
  File f(std::fopen(path.c_str(), mode));
  if (!f) fail(path, std::string("cannot open: ") + std::strerror(errno));
  return f;
}

}  // namespace

// sRGB transfer function (IEC 61966-2-1): the PNG shows what a monitor would, without a tone
// curve, so PNGs of different variants compare by eye the way their floats compare by number.
float srgb_encode(float x) {
  return x <= 0.0031308f ? 12.92f * x : 1.055f * std::pow(x, 1.0f / 2.4f) - 0.055f;
}
float srgb_decode(float x) {
  return x <= 0.04045f ? x / 12.92f : std::pow((x + 0.055f) / 1.055f, 2.4f);
}

void write_png(const Image& image, const std::string& path) {
  File f = open_file(path, "wb");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) fail(path, "libpng could not start");
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    fail(path, "libpng failed while writing");
  }
  png_init_io(png, f.get());
  png_set_IHDR(png, info, image.width, image.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  std::vector<uint8_t> rgb = to_rgb8(image);
  for (uint32_t y = 0; y < image.height; ++y)
    png_write_row(png, rgb.data() + size_t(y) * image.width * 3);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
}

Image read_png(const std::string& path) {
  File f = open_file(path, "rb");
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) fail(path, "libpng could not start");
  Image image;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    fail(path, "not a readable PNG");
  }
  png_init_io(png, f.get());
  png_read_info(png, info);
  png_set_strip_16(png);
  png_set_palette_to_rgb(png);
  png_set_gray_to_rgb(png);
  png_set_strip_alpha(png);
  png_read_update_info(png, info);
  const uint32_t w = png_get_image_width(png, info), h = png_get_image_height(png, info);
  if (png_get_rowbytes(png, info) != size_t(w) * 3) {
    png_destroy_read_struct(&png, &info, nullptr);
    fail(path, "unsupported PNG layout");
  }
  std::vector<uint8_t> row(size_t(w) * 3);
  image.resize(w, h);
  for (uint32_t y = 0; y < h; ++y) {
    png_read_row(png, row.data(), nullptr);
    for (uint32_t x = 0; x < w; ++x)
      image.at(x, y) = {srgb_decode(row[3 * x] / 255.0f), srgb_decode(row[3 * x + 1] / 255.0f),
                        srgb_decode(row[3 * x + 2] / 255.0f)};
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return image;
}

// PFM: "PF\n<w> <h>\n<scale>\n" then bottom-to-top rows of float RGB; negative scale means
// little-endian.
void write_pfm(const Image& image, const std::string& path) {
  File f = open_file(path, "wb");
  std::fprintf(f.get(), "PF\n%u %u\n-1.0\n", image.width, image.height);
  for (uint32_t y = image.height; y-- > 0;) {
    const Vec3f* row = &image.pixels[size_t(y) * image.width];
    if (std::fwrite(row, sizeof(Vec3f), image.width, f.get()) != image.width)
      fail(path, "short write");
  }
  if (std::fflush(f.get()) != 0) fail(path, "write failed");
}

Image read_pfm(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  std::string magic;
  long w = 0, h = 0;
  double scale = 0;
  in >> magic >> w >> h >> scale;
  if (!in || magic != "PF") fail(path, "not a colour PFM (expected 'PF' header)");
  if (w <= 0 || h <= 0 || w > 65536 || h > 65536) fail(path, "bad PFM size");
  if (scale >= 0) fail(path, "big-endian PFM is not supported");
  in.get();  // the single whitespace after the scale
  Image image{uint32_t(w), uint32_t(h)};
  for (long y = h; y-- > 0;) {
    in.read(reinterpret_cast<char*>(&image.pixels[size_t(y) * w]),
            std::streamsize(w * sizeof(Vec3f)));
    if (!in) fail(path, "truncated PFM data");
  }
  return image;
}

void write_ppm(const Image& image, const std::string& path) {
  File f = open_file(path, "wb");
  std::fprintf(f.get(), "P6\n%u %u\n255\n", image.width, image.height);
  std::vector<uint8_t> rgb = to_rgb8(image);
  if (std::fwrite(rgb.data(), 1, rgb.size(), f.get()) != rgb.size()) fail(path, "short write");
}

void write_image(const Image& image, const std::string& path) {
  const std::string ext = extension(path);
  if (ext == "png") return write_png(image, path);
  if (ext == "pfm") return write_pfm(image, path);
  if (ext == "ppm") return write_ppm(image, path);
  fail(path, "unknown image extension (use .png, .pfm or .ppm)");
}

Image read_image(const std::string& path) {
  const std::string ext = extension(path);
  if (ext == "png") return read_png(path);
  if (ext == "pfm") return read_pfm(path);
  fail(path, "unknown image extension (use .png or .pfm)");
}

}  // namespace raylab
