// The pixel sampler (shaft/sampler.h): each sample uniform (so spp > 1 is unbiased), the
// spp samples of a pixel stratified (so the pixel integral converges faster than with
// independent samples), and a pure function of (pixel, sample, seed).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "shaft/core/hash.h"
#include "shaft/core/math.h"
#include "shaft/render/sampler.h"

namespace {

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

}  // namespace
