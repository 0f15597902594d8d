// Where a pixel's samples go: sub-pixel position and the march's step jitter, a pure
// function of (pixel, sample, spp, seed) like every random number in shaft (docs/model.md).
#pragma once

#include <cmath>
#include <cstdint>

#include "shaft/core/hash.h"

namespace shaft {

/// One camera sample: position in the pixel (sx, sy in [0, 1)) and the march jitter.
struct PixelSample {
  double sx, sy, jitter;
};

/// A camera sample's point on the thin lens (lu, lv in [0, 1)²) and its time in the shutter
/// (time in [0, 1)).
struct LensSample {
  double lu, lv, time;
};

/// Draws the pixel's samples. One sample per pixel goes through the pixel centre with a
/// hashed jitter. More follow a rank-1 Kronecker sequence: Roberts' R2 over the pixel
/// (increments 1/p, 1/p² with p³ = p + 1, the plastic number) and the golden ratio for the
/// jitter (1/φ; irrational against both, so the three stay equidistributed together), under
/// a hashed per-pixel Cranley–Patterson shift. Each sample alone is uniform over the pixel
/// and the jitter, so the average is unbiased, and the spp samples are stratified, so the
/// pixel integral of a hard edge converges like ~1/spp instead of the 1/√spp of independent
/// samples (tests/render/test_sampler.cpp measures both).
class PixelSampler {
 public:
  PixelSampler(uint64_t pixel, int spp, uint64_t seed) : spp_(spp), pixel_(pixel), seed_(seed) {
    const uint64_t h = cell_hash(pixel, Channel::kPixelSample, seed);
    shift_[0] = unit_double(h);
    shift_[1] = unit_double(mix64(h));
    shift_[2] = unit_double(cell_hash(pixel, Channel::kPixelJitter, seed));
  }

  /// The lens point and shutter time of sample s: three independent uniform numbers from
  /// the hash of (pixel, sample, seed), drawn only by a camera with an aperture or an open
  /// shutter (the pinhole's samples above are unchanged).
  LensSample lens(int s) const {
    const uint64_t h = cell_hash(hash_words(pixel_, uint64_t(s)), Channel::kLensTime, seed_);
    const uint64_t h2 = mix64(h);
    return {unit_double(h), unit_double(h2), unit_double(mix64(h2))};
  }

  PixelSample operator()(int s) const {
    if (spp_ <= 1) return {0.5, 0.5, shift_[2]};
    const double k = double(s);
    return {wrap(shift_[0] + k * kAlpha[0]), wrap(shift_[1] + k * kAlpha[1]), wrap(shift_[2] + k * kAlpha[2])};
  }

 private:
  static constexpr double kPlastic = 1.3247179572447460259609088544780973407344040569017;
  static constexpr double kGolden = 1.6180339887498948482045868343656381177203091798058;
  static constexpr double kAlpha[3] = {1.0 / kPlastic, 1.0 / (kPlastic * kPlastic), 1.0 / kGolden};
  // x ≥ 0: its fractional part, never 1 after rounding.
  static double wrap(double x) {
    const double f = x - std::floor(x);
    return f < 1.0 ? f : 0.0;
  }
  int spp_;
  uint64_t pixel_, seed_;
  double shift_[3];
};

}  // namespace shaft
