// Image output: a multi-layer float EXR (beauty R,G,B,A; AOVs Io.*, Is.*, depth.Z,
// steps.Y; header attributes) and an exposed sRGB 8-bit PNG preview. Both are written
// through AtomicOutput: a temporary file renamed onto the target on success.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "shaft/io/frame.h"

namespace shaft {

/// Writes `frame` to `path`; `attributes` become string attributes of the header
/// (e.g. "shaft:scene" → the resolved scene JSON). Throws RuntimeFailure on I/O errors.
void write_exr(const std::string& path, const Frame& frame, const std::map<std::string, std::string>& attributes);

/// Writes the beauty as 8-bit sRGB: value · 2^exposure, clamped, sRGB-encoded.
void write_png_preview(const std::string& path, const Frame& frame, double exposure_stops);

/// An EXR read back (tests, tools): channels by full name, string attributes. The
/// channels hold the data window (width × height from pixel (x0, y0)); the display window
/// is the full frame a tile belongs to.
struct ExrImage {
  int width = 0, height = 0;
  int x0 = 0, y0 = 0;
  int display_x0 = 0, display_y0 = 0, display_width = 0, display_height = 0;
  std::map<std::string, std::vector<float>> channels;
  std::map<std::string, std::string> attributes;
};
ExrImage read_exr(const std::string& path);

}  // namespace shaft
