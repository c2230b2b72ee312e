// Images for people: 16-bit depth PNGs (0.1 mm units), colour-mapped and shaded 8-bit
// views of depth images, grids of labelled images (contact sheets). OpenCV stays inside
// the .cpp files; this header only uses plain buffers.
// Owner: render engineer. Threading: pure functions; files are written atomically
// (core/atomic_file.h), so a crash never leaves a torn PNG.
// Units: depth in metres (float32), invalid pixels hold the camera's invalid_depth.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "render/camera.h"

namespace iwm::render {

// A depth image (layout of camera.h: row-major, row 0 at the top).
struct DepthImage {
  int width = 0, height = 0;
  float invalid_depth = 0.0f;
  std::vector<float> data;
  DepthImage() = default;
  DepthImage(int w, int h, float invalid = 0.0f)
      : width(w), height(h), invalid_depth(invalid), data(static_cast<size_t>(w) * h, invalid) {}
  size_t size() const { return data.size(); }
  float at(int r, int c) const { return data[static_cast<size_t>(r) * width + c]; }
};

// An 8-bit image, 1 (grey) or 3 (B, G, R) channels, row-major, interleaved.
struct Image8 {
  int width = 0, height = 0, channels = 3;
  std::vector<uint8_t> data;
};

// Depth statistics over the valid pixels.
struct DepthStats {
  size_t valid = 0;
  double min = 0, max = 0, mean = 0;
};
DepthStats ComputeStats(const DepthImage& img);

// 16-bit PNG, one unit = 0.1 mm: value = round(depth_m * 10000), saturating at 65535
// (6.5535 m); invalid pixels are written as 0. Throws naming the path on failure.
void SaveDepthPng16(const DepthImage& img, const std::string& path);
// Reads such a PNG back (0 becomes invalid_depth). Throws naming the path if it is missing,
// not a PNG or not 16-bit single-channel.
DepthImage LoadDepthPng16(const std::string& path, float invalid_depth = 0.0f);

// Colour map (OpenCV's Turbo): near is red, far is blue, invalid pixels black. The range
// is [min_m, max_m]; pass min_m >= max_m to use the image's own valid range.
Image8 ColorizeDepth(const DepthImage& img, double min_m = 0, double max_m = 0);
// Grey Lambertian shading from the surface normals of the back-projected depth (light from
// the camera, slightly above-left), tinted by depth; invalid pixels stay background_grey.
// Reads better than a colour map for shapes (contact sheets, the external view).
Image8 ShadeDepth(const DepthImage& img, const Intrinsics& k, uint8_t background_grey = 255);

// Nearest-neighbour upscale by an integer factor (>= 1), so 96x96 frames stay crisp.
Image8 Upscale(const Image8& img, int factor);
// Side by side, bottom-aligned, on a black background.
Image8 HStack(const Image8& a, const Image8& b);
// A grid of images (all resized to cell_w x cell_h keeping aspect) with a label under
// each; cols >= 1. White background, black text.
Image8 ComposeGrid(const std::vector<Image8>& images, const std::vector<std::string>& labels,
                   int cols, int cell_w, int cell_h, const std::string& title = "");
// Draws text at (x, y) (baseline, pixels) in the given BGR colour.
void PutText(Image8& img, const std::string& text, int x, int y, double scale = 0.4, uint8_t b = 0,
             uint8_t g = 0, uint8_t r = 0);

// PNG (any Image8). Throws naming the path on failure.
void SavePng(const Image8& img, const std::string& path);

}  // namespace iwm::render
