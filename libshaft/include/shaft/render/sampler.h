// Where a pixel's samples go: sub-pixel position and the march's step jitter, a pure
// function of (pixel, sample, spp, seed) like every random number in shaft (docs/model.md).
#pragma once

#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "shaft/core/hash.h"

namespace shaft {

/// One camera sample: position in the pixel (sx, sy in [0, 1)) and the march jitter.
struct PixelSample {
  double sx, sy, jitter;
};

/// A camera sample's point on the thin lens (lu, lv in [0, 1)²), its time in the shutter
/// (time in [0, 1)) and the time's stratum (time ∈ [stratum, stratum + 1)/spp).
struct LensSample {
  double lu, lv, time;
  int stratum;
};

/// The point of the unit disc for a lens sample (lu, lv) ∈ [0, 1)²: Shirley and Chiu's
/// concentric map, which takes the square's concentric squares to the disc's concentric
/// circles preserving area (so a uniform point stays uniform), and distorts the square's
/// strata less than the polar map r = √lu, φ = 2π·lv (so stratified points stay better
/// stratified: tests/render/test_sampler.cpp).
inline void lens_disc(double lu, double lv, double& x, double& y) {
  const double a = 2.0 * lu - 1.0, b = 2.0 * lv - 1.0;
  constexpr double kQuarterPi = 0.78539816339744830961566084581987572;
  double r, phi;
  if (a == 0.0 && b == 0.0) {
    x = y = 0.0;
    return;
  }
  if (std::fabs(a) > std::fabs(b)) {
    r = a;
    phi = kQuarterPi * (b / a);
  } else {
    r = b;
    phi = 2.0 * kQuarterPi - kQuarterPi * (a / b);
  }
  x = r * std::cos(phi);
  y = r * std::sin(phi);
}

/// The lens points and shutter times of a pixel's samples, drawn only by a camera with an
/// aperture or an open shutter (the pinhole's samples are PixelSampler's alone). Both are
/// stratified over the pixel's spp samples, and decorrelated from each other and from the
/// pixel position by per-pixel shuffles of the sample index:
///   lens  the point of index π_l(s) of the (0,2)-sequence (van der Corput, Sobol's second
///         dimension), Owen-scrambled per pixel: any 2^k of its first 2^m points are one
///         per elementary interval of area 2^−k, and each point alone is uniform;
///   time  (π_t(s) + ξ)/spp: one sample in each of the spp equal strata of the shutter
///         (`stratum` = π_t(s)), uniform within it.
/// π_l, π_t are Fisher–Yates shuffles of [0, spp) under their own hashed keys. A pure
/// function of (pixel, sample, spp, seed), like PixelSampler.
class LensSampler {
 public:
  LensSampler(uint64_t pixel, int spp, uint64_t seed)
      : n_(uint32_t(spp < 1 ? 1 : spp)),
        m_(log2_ceil(n_)),
        key_(cell_hash(pixel, Channel::kLensTime, seed)),
        lens_order_(shuffled(n_, hash_words(key_, 1))),
        time_order_(shuffled(n_, hash_words(key_, 2))) {}

  LensSample operator()(int s) const {
    const uint32_t i = uint32_t(s) % n_, li = lens_order_[i], ti = time_order_[i];
    const double lu = owen_scramble(reverse_bits(li), m_, hash_words(key_, 3));
    const double lv = owen_scramble(sobol2(li), m_, hash_words(key_, 4));
    const double xi = unit_double(hash_words(key_, 5, i));
    double time = (double(ti) + xi) / double(n_);
    if (!(time < 1.0)) time = std::nextafter(1.0, 0.0);
    return {lu, lv, time, int(ti)};
  }

  /// A uniformly random permutation of [0, n) (Fisher–Yates, the swaps drawn from hashes
  /// of `key`).
  static std::vector<uint32_t> shuffled(uint32_t n, uint64_t key) {
    std::vector<uint32_t> p(n);
    for (uint32_t i = 0; i < n; ++i) p[i] = i;
    for (uint32_t i = n; i > 1; --i) {
      const uint32_t j = uint32_t(unit_double(hash_words(key, i)) * double(i));
      std::swap(p[i - 1], p[j < i ? j : i - 1]);
    }
    return p;
  }

  /// Owen's nested uniform scramble of x (a binary fraction, 32 bits) whose first m digits
  /// are significant: digit d is flipped by a hash of the digits above it, and the digits
  /// below m are uniform (one hash of the whole prefix), so the value is uniform in the
  /// scrambled elementary interval of width 2^−m.
  static double owen_scramble(uint32_t x, int m, uint64_t key) {
    uint32_t y = 0;
    for (int d = 0; d < m; ++d) {
      const uint32_t above = d == 0 ? 0u : x >> (32 - d);
      const uint32_t flip = uint32_t(hash_words(key, uint64_t(d), above)) & 1u;
      y |= (((x >> (31 - d)) & 1u) ^ flip) << (31 - d);
    }
    const uint32_t prefix = m == 0 ? 0u : x >> (32 - m);
    const double cell = m == 0 ? 0.0 : double(y >> (32 - m));
    const double v = std::ldexp(cell + unit_double(hash_words(key, 64, prefix)), -m);
    return v < 1.0 ? v : std::nextafter(1.0, 0.0);
  }

  /// The van der Corput radical inverse of i in base 2, as a 32-bit binary fraction.
  static uint32_t reverse_bits(uint32_t i) {
    i = ((i >> 1) & 0x55555555u) | ((i & 0x55555555u) << 1);
    i = ((i >> 2) & 0x33333333u) | ((i & 0x33333333u) << 2);
    i = ((i >> 4) & 0x0F0F0F0Fu) | ((i & 0x0F0F0F0Fu) << 4);
    i = ((i >> 8) & 0x00FF00FFu) | ((i & 0x00FF00FFu) << 8);
    return (i >> 16) | (i << 16);
  }

  /// Sobol's second dimension of index i (generator columns v_0 = 2^31, v_j = v_{j−1} ⊕
  /// v_{j−1}/2: Pascal's triangle mod 2); with van der Corput a (0,2)-sequence in base 2.
  static uint32_t sobol2(uint32_t i) {
    uint32_t x = 0;
    for (uint32_t v = 1u << 31; i; i >>= 1, v ^= v >> 1)
      if (i & 1u) x ^= v;
    return x;
  }

  /// ⌈log2 n⌉ for n ≥ 1.
  static int log2_ceil(uint32_t n) {
    int m = 0;
    while (m < 32 && (uint64_t(1) << m) < n) ++m;
    return m;
  }

 private:
  uint32_t n_;
  int m_;
  uint64_t key_;
  std::vector<uint32_t> lens_order_, time_order_;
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
  PixelSampler(uint64_t pixel, int spp, uint64_t seed) : spp_(spp) {
    const uint64_t h = cell_hash(pixel, Channel::kPixelSample, seed);
    shift_[0] = unit_double(h);
    shift_[1] = unit_double(mix64(h));
    shift_[2] = unit_double(cell_hash(pixel, Channel::kPixelJitter, seed));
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
  double shift_[3];
};

}  // namespace shaft
