// Image output: a multi-layer float EXR (beauty R,G,B,A; AOVs Io.*, Is.*, depth.Z,
// steps.Y; header attributes) and an exposed, tone-mapped sRGB 8-bit PNG or JPEG preview. Both are written
// through AtomicOutput: a temporary file renamed onto the target on success.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "shaft/io/frame.h"

namespace shaft {

/// Writes `frame` to `path`; `attributes` become string attributes of the header
/// (e.g. "shaft:scene" → the resolved scene JSON). Throws RuntimeFailure on I/O errors.
/// `matrices` become M44f attributes (row-major, row-vector convention as Imath), e.g.
/// OpenEXR's standard "worldToCamera" and "worldToNDC". `pixel_aspect` (pixel width /
/// height, the camera's) is the header's standard pixelAspectRatio, which compositors read.
void write_exr(const std::string& path, const Frame& frame, const std::map<std::string, std::string>& attributes,
               const std::map<std::string, std::array<double, 16>>& matrices = {}, double pixel_aspect = 1.0);

/// An EXR written band by band as a render finishes them (render_bands), holding no frame:
/// the bands go to a temporary EXR beside `path` (hidden, locked, removed with the writer)
/// as they arrive, in increasing y; finish() then writes `path` through AtomicOutput with
/// the header's attributes, known only after the render, and the temporary's compressed
/// blocks copied unchanged: the file write_exr() writes of the whole frame, byte for byte.
/// `shape` gives the data and display windows (its buffers are not read). Throws
/// RuntimeFailure on I/O errors or bands out of order; destroyed without finish(), nothing
/// is written at `path`.
class ExrBandWriter {
 public:
  ExrBandWriter(const std::string& path, const Frame& shape, double pixel_aspect = 1.0);
  ~ExrBandWriter();
  ExrBandWriter(const ExrBandWriter&) = delete;
  ExrBandWriter& operator=(const ExrBandWriter&) = delete;
  /// The next rows: band.y0 the row after the last band's, band.x0 and width the shape's.
  void write(const Frame& band);
  void finish(const std::map<std::string, std::string>& attributes,
              const std::map<std::string, std::array<double, 16>>& matrices = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The preview's tone curve, per channel of the exposed linear value v: the identity up to
/// the knee 0.7, then a soft shoulder 0.7 + 0.3·(1 − e^{−(v − 0.7)/0.3}) that is continuous
/// with slope 1 at the knee and approaches 1 without reaching it (no hard clip).
constexpr double kToneKnee = 0.7;
double tone_curve(double v);

/// Rec. 709 luminance of the beauty over all pixels (nearest-rank percentiles).
struct LuminanceStats {
  double p50 = 0, p90 = 0, p99 = 0, p999 = 0, max = 0;
  double zero_fraction = 0;  ///< pixels whose luminance is exactly 0
};
LuminanceStats luminance_stats(const Frame& frame);

/// luminance_stats() of a frame that arrives in parts (the bands of a render): add() each
/// part, then stats() once. Holds 8 bytes a pixel; the statistics are luminance_stats()'s
/// of the whole frame, bit for bit, in any order of the parts.
class LuminanceAccumulator {
 public:
  /// `pixels`: how many will be added (room taken once).
  explicit LuminanceAccumulator(size_t pixels = 0) { values_.reserve(pixels); }
  void add(const Frame& part);
  LuminanceStats stats();  ///< reorders the values held; call once

 private:
  std::vector<double> values_;
  size_t zeros_ = 0;
};

/// `render.exposure: "auto"`: the stops that put the 99th percentile of the luminance at
/// the tone curve's knee (0.7): log2(0.7 / p99), using the maximum when p99 is 0, and 0 for
/// an all-black image; clamped to [−64, 64].
double auto_exposure(const Frame& frame);
double auto_exposure(const LuminanceStats& stats);  ///< the same rule from stats already taken

/// Fraction of pixels of which a channel, after exposure and the tone curve, encodes to
/// 255 (what the preview loses at the top).
double preview_saturated_fraction(const Frame& frame, double exposure_stops);

/// The preview formats, chosen by the file name's extension (case-insensitive).
enum class PreviewFormat { kPng, kJpeg, kUnknown };
PreviewFormat preview_format(const std::string& path);

/// Writes the beauty as 8-bit sRGB: value · 2^exposure through tone_curve(), sRGB-encoded,
/// as PNG or JPEG (quality 92) by the extension; any other extension is an InputError.
void write_preview(const std::string& path, const Frame& frame, double exposure_stops);
/// write_preview() of the beauty of the EXR at `exr_path` (written by write_exr or
/// ExrBandWriter), read back one row at a time: the same file as write_preview() of the
/// frame, holding a row. Returns preview_saturated_fraction() of it. RuntimeFailure when
/// the EXR cannot be read back.
double write_preview_of_exr(const std::string& path, const std::string& exr_path, double exposure_stops);
/// The same, always PNG.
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
  std::map<std::string, std::array<double, 16>> matrices;  ///< M44f attributes, row-major
  double pixel_aspect = 1.0;  ///< the header's pixelAspectRatio
};
/// With `pixels` false no channel is returned (windows, attributes, matrices), but every
/// block is still decoded, one row at a time: a damaged file throws all the same.
ExrImage read_exr(const std::string& path, bool pixels = true);

}  // namespace shaft
