// The pixel sampler (shaft/sampler.h): each sample uniform (so spp > 1 is unbiased), the
// spp samples of a pixel stratified (so the pixel integral converges faster than with
// independent samples), and a pure function of (pixel, sample, seed).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "shaft/core/hash.h"
#include "shaft/core/math.h"
#include "shaft/render/sampler.h"

namespace {

using shaft::LensSample;
using shaft::PixelSample;
using shaft::PixelSampler;

using shaft::kPi;

TEST(Sampler, OneSampleIsThePixelCentreWithAHashedJitter) {
  double mean = 0;
  const int n = 20000;
  for (int p = 0; p < n; ++p) {
    const PixelSample s = PixelSampler(uint64_t(p), 1, 7)(0);
    ASSERT_EQ(s.sx, 0.5);
    ASSERT_EQ(s.sy, 0.5);
    ASSERT_GE(s.jitter, 0.0);
    ASSERT_LT(s.jitter, 1.0);
    mean += s.jitter / n;
  }
  // Uniform jitter: mean 1/2 with standard error 1/√(12 n) = 0.002; 5 of those.
  EXPECT_NEAR(mean, 0.5, 0.01);
}

TEST(Sampler, EverySampleIsUniformOverPixelAndJitter) {
  // Sample k of spp 16 across n pixels: each coordinate's mean is 1/2 and each quarter of
  // [0, 1) holds a quarter of the samples (binomial standard error √(3/16 / n) = 0.0031;
  // the tolerance is 5 of those). A sampler without the per-pixel shift puts every pixel's
  // sample k at one point and fails both.
  const int n = 20000, spp = 16;
  for (int k : {0, 1, 7, 15}) {
    double mean[3] = {0, 0, 0}, quarter[3] = {0, 0, 0};
    for (int p = 0; p < n; ++p) {
      const PixelSample s = PixelSampler(uint64_t(p), spp, 3)(k);
      const double v[3] = {s.sx, s.sy, s.jitter};
      for (int a = 0; a < 3; ++a) {
        ASSERT_GE(v[a], 0.0);
        ASSERT_LT(v[a], 1.0);
        mean[a] += v[a] / n;
        quarter[a] += (v[a] < 0.25) ? 1.0 / n : 0.0;
      }
    }
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(mean[a], 0.5, 0.01) << "sample " << k << " axis " << a;
      EXPECT_NEAR(quarter[a], 0.25, 0.016) << "sample " << k << " axis " << a;
    }
  }
}

// Root mean square over `pixels` pixels of the error of the spp-sample estimate of the area
// of a disc (radius 0.4, centred) in the pixel: the pixel integral of a hard edge.
double disc_area_rms(int spp, int pixels, uint64_t seed) {
  const double area = kPi * 0.16;
  double sq = 0;
  for (int p = 0; p < pixels; ++p) {
    const PixelSampler sampler(uint64_t(p), spp, seed);
    int inside = 0;
    for (int k = 0; k < spp; ++k) {
      const PixelSample s = sampler(k);
      inside += (s.sx - 0.5) * (s.sx - 0.5) + (s.sy - 0.5) * (s.sy - 0.5) < 0.16;
    }
    const double e = double(inside) / spp - area;
    sq += e * e;
  }
  return std::sqrt(sq / pixels);
}

TEST(Sampler, SamplesAreStratifiedOverThePixel) {
  // Independent uniform samples give an RMS error of √(A(1 − A)/spp) for the disc area A
  // (0.125 at 16 spp, 0.0625 at 64). The stratified sequence must beat that by 2× at 16 spp
  // and 2.5× at 64 and 256 (it measures 2.4×, 3.2×, 4.4×), and gain more than the
  // independent samples' 4× from 16 to 256 spp (it measures 7×).
  const double area = kPi * 0.16;
  double rms16 = 0;
  for (int spp : {16, 64, 256}) {
    const double rms = disc_area_rms(spp, 4000, 11);
    const double iid = std::sqrt(area * (1 - area) / spp);
    EXPECT_LT(rms, iid / (spp == 16 ? 2.0 : 2.5)) << spp << " spp";
    if (spp == 16) rms16 = rms;
    if (spp == 256) {
      EXPECT_LT(rms, rms16 / 5) << "256 spp against 16";
    }
  }
}

TEST(Sampler, JitterIsStratifiedToo) {
  // The step jitter ξ is the sample's third coordinate; ∫∫∫ [sx + ξ < 1] = 1/2 (a hard
  // edge across the pixel and the jitter together). 64 spp: independent samples give an
  // RMS error of 1/16; the stratified ones must stay below a third of that (they measure
  // 0.014, 4.6× below).
  const int spp = 64, pixels = 4000;
  double sq = 0;
  for (int p = 0; p < pixels; ++p) {
    const PixelSampler sampler(uint64_t(p), spp, 5);
    int below = 0;
    for (int k = 0; k < spp; ++k) {
      const PixelSample s = sampler(k);
      below += s.sx + s.jitter < 1.0;
      below += s.sy + s.jitter < 1.0;
    }
    const double e = double(below) / (2 * spp) - 0.5;
    sq += e * e;
  }
  EXPECT_LT(std::sqrt(sq / pixels), 1.0 / 16 / 3);
}

TEST(Sampler, APureFunctionOfPixelSampleAndSeed) {
  const PixelSampler a(12345, 8, 9), b(12345, 8, 9), other_seed(12345, 8, 10), other_pixel(12346, 8, 9);
  int differ_seed = 0, differ_pixel = 0;
  for (int k = 0; k < 8; ++k) {
    const PixelSample x = a(k), y = b(k), z = other_seed(k), w = other_pixel(k);
    EXPECT_EQ(x.sx, y.sx);
    EXPECT_EQ(x.sy, y.sy);
    EXPECT_EQ(x.jitter, y.jitter);
    differ_seed += x.sx != z.sx;
    differ_pixel += x.sx != w.sx;
  }
  EXPECT_EQ(differ_seed, 8);
  EXPECT_EQ(differ_pixel, 8);
}

// The lens and time samples (LensSampler): each sample uniform over the lens square
// and the shutter, the time strata a permutation, lens and time decorrelated.
TEST(LensSampler, EverySampleIsUniformAndTheTimeStrataArePermuted) {
  // As for the pixel samples: means 1/2 and quarters 1/4 across n pixels at samples k of
  // spp 12 (not a power of two), tolerances 5 standard errors. (A cycle-walked hash
  // permutation of [0, 12) tried first put sample 11's time in the first quarter 26.8 % of
  // the time: 6 standard errors, caught here.)
  const int n = 20000, spp = 12;
  for (int k : {0, 5, 11}) {
    double mean[3] = {0, 0, 0}, quarter[3] = {0, 0, 0}, both = 0;
    for (int p = 0; p < n; ++p) {
      const LensSample s = shaft::LensSampler(uint64_t(p), spp, 3)(k);
      const double v[3] = {s.lu, s.lv, s.time};
      for (int a = 0; a < 3; ++a) {
        ASSERT_GE(v[a], 0.0);
        ASSERT_LT(v[a], 1.0);
        mean[a] += v[a] / n;
        quarter[a] += (v[a] < 0.25) ? 1.0 / n : 0.0;
      }
      both += (s.lu < 0.5 && s.time < 0.5) ? 1.0 / n : 0.0;
    }
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(mean[a], 0.5, 0.01) << "sample " << k << " axis " << a;
      EXPECT_NEAR(quarter[a], 0.25, 0.016) << "sample " << k << " axis " << a;
    }
    // Independent lens and time: P(lu < ½, t < ½) = ¼ (the same stratum for both would give ½).
    EXPECT_NEAR(both, 0.25, 0.016) << "sample " << k;
  }
  for (int spp2 : {1, 3, 6, 16, 100}) {
    const shaft::LensSampler sampler(77, spp2, 1);
    std::vector<int> seen(size_t(spp2), 0);
    for (int k = 0; k < spp2; ++k) {
      const LensSample s = sampler(k);
      ASSERT_GE(s.stratum, 0);
      ASSERT_LT(s.stratum, spp2);
      ++seen[size_t(s.stratum)];
      EXPECT_GE(s.time * spp2, s.stratum);
      EXPECT_LT(s.time * spp2, s.stratum + 1.0);
    }
    for (int c : seen) EXPECT_EQ(c, 1) << spp2 << " spp";
  }
}

// RMS over pixels of the spp-sample estimates of two integrals with known means against
// their means: the fraction of the lens disc (the renderer's lens_disc mapping) left of
// x = 0.3·radius (a circular segment: 1 − (acos(c) − c·√(1 − c²))/π at c = 0.3),
// and the fraction of the shutter before 0.37 of it.
struct LensRms {
  double lens, time;
};
LensRms lens_rms(int spp, int pixels, uint64_t seed) {
  const double c = 0.3, disc = 1.0 - (std::acos(c) - c * std::sqrt(1 - c * c)) / kPi;
  double sl = 0, st = 0;
  for (int p = 0; p < pixels; ++p) {
    const shaft::LensSampler sampler(uint64_t(p), spp, seed);
    int left = 0, early = 0;
    for (int k = 0; k < spp; ++k) {
      const LensSample s = sampler(k);
      double x, y;
      shaft::lens_disc(s.lu, s.lv, x, y);
      left += x < c;
      early += s.time < 0.37;
    }
    const double el = double(left) / spp - disc, et = double(early) / spp - 0.37;
    sl += el * el;
    st += et * et;
  }
  return {std::sqrt(sl / pixels), std::sqrt(st / pixels)};
}

TEST(LensSampler, StratifiedSamplesBeatIndependentOnesAtEqualSpp) {
  // Independent uniform samples (the white hashes this sampler replaced) give the RMS
  // error √(P(1 − P)/spp) for an indicator of probability P. The lens's hard edge through
  // the disc must come out 1.5× below that at 4 and 6 spp (the noise benchmark's range) and
  // 2× at 16 and 64. The time's error is that of the one sample in the stratum the edge
  // cuts at fraction f = frac(0.37·spp): RMS √(f(1 − f))/spp exactly; within 10 % (the
  // sampling error of a mean square over 4000 pixels is ~2 %).
  const double c = 0.3, disc = 1.0 - (std::acos(c) - c * std::sqrt(1 - c * c)) / kPi;
  for (int spp : {4, 6, 16, 64}) {
    const LensRms r = lens_rms(spp, 4000, 13);
    const double iid_lens = std::sqrt(disc * (1 - disc) / spp), iid_time = std::sqrt(0.37 * 0.63 / spp);
    const double f = 0.37 * spp - std::floor(0.37 * spp), strata = std::sqrt(f * (1 - f)) / spp;
    EXPECT_LT(r.lens, iid_lens / (spp <= 6 ? 1.5 : 2.0)) << spp << " spp";
    EXPECT_NEAR(r.time, strata, 0.1 * strata) << spp << " spp";
    EXPECT_LT(r.time, iid_time / 1.9) << spp << " spp";
    std::printf("spp %d: lens rms %.4f (iid %.4f, %.2fx), time rms %.4f (iid %.4f, %.2fx)\n", spp, r.lens, iid_lens,
                iid_lens / r.lens, r.time, iid_time, iid_time / r.time);
  }
}

TEST(LensSampler, TheDiscMapIsUniformInArea) {
  // A uniform grid of 400² square points mapped to the disc: every point inside it, and the
  // fraction inside radius ρ is ρ² and in each quarter-turn sector ¼ (grid error ~1/400).
  const int n = 400;
  double inner = 0, sector[4] = {0, 0, 0, 0}, mx = 0, my = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      double x, y;
      shaft::lens_disc((i + 0.5) / n, (j + 0.5) / n, x, y);
      ASSERT_LE(x * x + y * y, 1.0 + 1e-12);
      inner += (x * x + y * y < 0.49) ? 1.0 / (n * n) : 0.0;
      sector[(std::atan2(y, x) < 0 ? 2 : 0) + (x * y < 0 ? 1 : 0)] += 1.0 / (n * n);
      mx += x / (n * n);
      my += y / (n * n);
    }
  EXPECT_NEAR(inner, 0.49, 0.005);
  for (double f : sector) EXPECT_NEAR(f, 0.25, 0.005);
  EXPECT_NEAR(mx, 0.0, 1e-9);
  EXPECT_NEAR(my, 0.0, 1e-9);
}

TEST(LensSampler, APureFunctionOfPixelSampleAndSeed) {
  const shaft::LensSampler a(4242, 8, 9), b(4242, 8, 9), other_seed(4242, 8, 10), other_pixel(4243, 8, 9);
  int differ_seed = 0, differ_pixel = 0;
  for (int k = 0; k < 8; ++k) {
    const LensSample x = a(k), y = b(k), z = other_seed(k), w = other_pixel(k);
    EXPECT_EQ(x.lu, y.lu);
    EXPECT_EQ(x.lv, y.lv);
    EXPECT_EQ(x.time, y.time);
    differ_seed += x.lu != z.lu;
    differ_pixel += x.lu != w.lu;
  }
  EXPECT_EQ(differ_seed, 8);
  EXPECT_EQ(differ_pixel, 8);
}

}  // namespace
