// Image comparison: a test render against a reference render of the same scene, the
// metric of the speed/accuracy trade (docs/model.md "The speed/accuracy trade", docs/trade.md).
//
// Both images have the same size. The compared channels (default the beauty R, G, B) give
// per pixel the values a_c (test) and r_c (reference), and the reference's luminance
//   Y = 0.2126 r_0 + 0.7152 r_1 + 0.0722 r_2   (Rec. 709, when exactly 3 channels are
//                                               compared, taken in the listed order)
//   Y = mean of the r_c                         (any other channel count).
// P = the 99.9th percentile of Y over the finite reference pixels (nearest rank: the
// ceil(0.999 n)-th smallest), a robust stand-in for "the brightest the image gets" that a
// few fireflies cannot move. The LIT REGION is the pixels with Y > lit_fraction · P and
// every compared value finite in both images; the metrics are taken over it only, so the
// black background cannot dilute the error:
//   rel_rmse = sqrt( Σ_lit Σ_c (a_c − r_c)² / Σ_lit Σ_c r_c² )
//   rel_bias = ( Σ_lit Σ_c a_c − Σ_lit Σ_c r_c ) / Σ_lit Σ_c r_c
//   max_err  = max_lit max_c |a_c − r_c| / P
// `nonfinite` counts the pixels with a NaN or Inf in a compared channel of either image;
// they are left out of every metric (and a correct shaft render has none).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "shaft/io/image_io.h"

namespace shaft {

struct CompareOptions {
  std::vector<std::string> channels{"R", "G", "B"};  ///< full EXR channel names, e.g. Io.R
  double lit_fraction = 0.01;  ///< lit region: reference luminance > lit_fraction · P (0 ≤ f < 1)
};

struct CompareResult {
  double rel_rmse = 0, rel_bias = 0, max_err = 0;
  uint64_t lit_pixels = 0, pixels = 0, nonfinite = 0;
  double reference_p999 = 0;  ///< P: the reference's 99.9th-percentile luminance
};

/// Compares two images already in memory; `test_name` and `reference_name` label the
/// messages. Throws InputError on different sizes (naming both and their sizes), a missing
/// channel (naming the image and the channels it has), bad options, or a reference with no
/// lit pixel (black: every relative metric would be 0/0).
CompareResult compare_images(const ExrImage& test, const ExrImage& reference, const CompareOptions& options,
                             const std::string& test_name = "test", const std::string& reference_name = "reference");

/// Reads both EXR files (read_exr) and compares them.
CompareResult compare_exr(const std::string& test_path, const std::string& reference_path,
                          const CompareOptions& options = {});

/// Parses a comma-separated channel list ("R,G,B", "Io.R,Io.G,Io.B"); throws InputError on
/// an empty list or an empty name.
std::vector<std::string> parse_channel_list(const std::string& text);

}  // namespace shaft
