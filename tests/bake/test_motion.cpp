// Dust over time (docs/bake.md, "Motion"): the flow is divergence-free and has the RMS
// speed asked for; wind carries the field exactly; the moving particle lattice keeps the
// white driver's uniform distribution and unit isotropic directions at every sub-voxel
// phase; frames are pure functions of (recipe, frame), for any thread count.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <openvdb/tools/Interpolation.h>
#include <tbb/global_control.h>

#include "shaft/bake/bake.h"
#include "shaft/bake/flow_map.h"
#include "shaft/bake/lognormal.h"
#include "shaft/bake/motion.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
using shaft::Vec3d;

shaft::Recipe recipe_from(const std::string& text) { return shaft::parse_recipe(Json::parse(text), "test.json"); }

shaft::MotionSpec turbulent(double amplitude = 0.3, double length = 0.5, double time_scale = 2.0) {
  shaft::MotionSpec m;
  m.enabled = true;
  m.turbulence = amplitude;
  m.length_scale = length;
  m.time_scale = time_scale;
  return m;
}

std::vector<Vec3d> random_points(int n, double extent, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-extent, extent);
  std::vector<Vec3d> p(static_cast<size_t>(n));
  for (auto& q : p) q = {u(rng), u(rng), u(rng)};
  return p;
}

TEST(Motion, NormalQuantileInvertsTheCdf) {
  for (double p : {1e-300, 1e-20, 1e-9, 0.001, 0.02425, 0.1, 0.3, 0.5, 0.7, 0.97575, 0.999, 1 - 1e-12}) {
    const double x = shaft::normal_quantile(p);
    const double back = 0.5 * std::erfc(-x / std::sqrt(2.0));
    EXPECT_NEAR(back / p, 1.0, 1e-12) << p;
  }
}

TEST(Motion, GradientNoiseGradientMatchesFiniteDifferences) {
  const shaft::GradientNoise n(12345);
  const double h = 1e-5;
  for (const Vec3d& p : random_points(200, 20, 1)) {
    Vec3d g, tmp;
    n.eval(p[0], p[1], p[2], g);
    for (int a = 0; a < 3; ++a) {
      Vec3d lo = p, hi = p;
      lo[a] -= h;
      hi[a] += h;
      const double fd = (n.eval(hi[0], hi[1], hi[2], tmp) - n.eval(lo[0], lo[1], lo[2], tmp)) / (2 * h);
      // Central difference: error h²/6·|f'''| (f''' = O(10) for this quintic) plus rounding 1e-16/h.
      EXPECT_NEAR(g[a], fd, 1e-8) << a;
    }
  }
}

// ∇·v by central differences: truncation h²/6·|∂³v|, rounding ε|v|/h. In lattice units
// (q = p/L) the quintic-faded noise's third derivatives of the curl stay below ~10³·A, so
// with h = 1e-4·L truncation is ≲ 2e-6·A/L and rounding ~1e-11·A/L; the velocity gradient
// itself is O(A/L), so a field that was not divergence-free would show |∇·v| ~ A/L.
TEST(Motion, TurbulenceIsDivergenceFree) {
  const double A = 0.3, L = 0.5;
  const shaft::Flow flow(turbulent(A, L), 7);
  const double h = 1e-4 * L;
  double max_div = 0, mean_grad = 0;
  const auto pts = random_points(500, 3, 2);
  for (size_t i = 0; i < pts.size(); ++i) {
    const double t = 0.37 * double(i);  // across several renewals of the potential
    double div = 0;
    for (int a = 0; a < 3; ++a) {
      Vec3d lo = pts[i], hi = pts[i];
      lo[a] -= h;
      hi[a] += h;
      const double d = (flow.velocity(hi, t)[a] - flow.velocity(lo, t)[a]) / (2 * h);
      div += d;
      mean_grad += std::fabs(d);
    }
    max_div = std::max(max_div, std::fabs(div));
  }
  mean_grad /= 3.0 * double(pts.size());
  EXPECT_GT(mean_grad, 0.2 * A / L);  // the test can see a gradient
  EXPECT_LT(max_div, 1e-5 * A / L);
}

// The flow map of a divergence-free flow preserves volume: det ∂X0/∂p = 1, up to the
// RK4 error (the automatic step keeps per-step displacement under L/8, local error
// ~(1/8)^5 per step) and the finite-difference error of the Jacobian (h = 1e-3 L).
TEST(Motion, BackTracePreservesVolume) {
  const shaft::Flow flow(turbulent(0.3, 0.5), 9);
  const double h = 5e-4;
  double worst = 0;
  for (const Vec3d& p : random_points(100, 2, 3)) {
    double J[3][3];
    for (int a = 0; a < 3; ++a) {
      Vec3d lo = p, hi = p;
      lo[a] -= h;
      hi[a] += h;
      const Vec3d ql = flow.trace_back(lo, 1.0), qh = flow.trace_back(hi, 1.0);
      for (int b = 0; b < 3; ++b) J[b][a] = (qh[b] - ql[b]) / (2 * h);
    }
    const double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
                       J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
                       J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
    worst = std::max(worst, std::fabs(det - 1.0));
  }
  // Measured: worst 5e-3 over 100 points at t = 1 s (A·t = 0.6 L: stretched, not yet
  // chaotic, so that the Jacobian's finite differences stay accurate), typical 2e-4; a
  // compressible flow of this speed would be off by O(A·t/L) = O(1).
  EXPECT_LT(worst, 1e-2);
}

TEST(Motion, TurbulenceHasTheRequestedRmsSpeed) {
  const double A = 0.25;
  const shaft::Flow flow(turbulent(A, 0.3, 1.0), 11);
  double sum2 = 0, mean[3] = {0, 0, 0};
  const auto pts = random_points(20000, 10, 4);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3d v = flow.velocity(pts[i], 0.01 * double(i));
    sum2 += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    for (int a = 0; a < 3; ++a) mean[a] += v[a];
  }
  const double rms = std::sqrt(sum2 / double(pts.size()));
  // 20000 points over ~33³ eddies: the sample RMS is within ~2% of the field's.
  EXPECT_NEAR(rms / A, 1.0, 0.05) << "measured RMS " << rms;
  for (double m : mean) EXPECT_LT(std::fabs(m / double(pts.size())), 0.05 * A);
}

TEST(Motion, WindAndSettleAreAShift) {
  shaft::MotionSpec m;
  m.enabled = true;
  m.wind = {0.5, -0.25, 0.125};
  m.settle = 0.1;
  const shaft::Flow flow(m, 0);
  const Vec3d q = flow.trace_back({1, 2, 3}, 2.0);
  EXPECT_DOUBLE_EQ(q[0], 0.0);
  EXPECT_DOUBLE_EQ(q[1], 2.5);
  EXPECT_DOUBLE_EQ(q[2], 3.0 - 2.0 * (0.125 - 0.1));
}

// ---- grids -------------------------------------------------------------------------------

const char* kBox = R"("domain": {"min": [0, 0, 0], "max": [0.63, 0.63, 0.63], "voxel_size": 0.01, "unit": 0.01})";

const char* kSmallBox = R"("domain": {"min": [0, 0, 0], "max": [0.31, 0.31, 0.31], "voxel_size": 0.01, "unit": 0.01})";

std::string moving(const std::string& motion, const std::string& density = "{}",
                   const std::string& direction = R"({"model": "uniform"})", const char* box = kBox) {
  return std::string("{") + box + R"(, "density": )" + density + R"(, "direction": )" + direction +
         R"(, "motion": )" + motion + "}";
}

float value(const openvdb::FloatGrid& g, int x, int y, int z) { return g.tree().getValue(openvdb::Coord(x, y, z)); }

// Wind of exactly 3 voxels per frame: frame f+1 is frame f moved by 3 voxels, voxel for
// voxel (the lattice weights are then 0/1 up to rounding of the traced position).
TEST(MotionBake, WholeVoxelWindIsAnExactShift) {
  const shaft::Recipe r = recipe_from(moving(R"({"fps": 10, "wind": [0.3, 0, 0]})"));
  const auto a = shaft::bake_frame(r, 4), b = shaft::bake_frame(r, 5);
  EXPECT_DOUBLE_EQ(b.time - a.time, 0.1);
  int n = 0;
  double worst = 0, worst_dir = 0;
  for (int x = 3; x < 63; ++x)
    for (int y = 0; y < 64; y += 3)
      for (int z = 0; z < 64; z += 5) {
        worst = std::max(worst, double(std::fabs(value(*b.density, x, y, z) - value(*a.density, x - 3, y, z))));
        const auto da = a.direction->tree().getValue({x - 3, y, z}), db = b.direction->tree().getValue({x, y, z});
        worst_dir = std::max(worst_dir, double((da - db).length()));
        ++n;
      }
  EXPECT_GT(n, 10000);
  EXPECT_LT(worst, 1e-5);
  EXPECT_LT(worst_dir, 1e-5);
}

// A fractional wind shift on a smooth field (a Gaussian radial driver):
// d(p, t+Δt) = d(p − wΔt, t), the right side sampled trilinearly from frame t's grid.
// Trilinear interpolation errs by at most (1/8)·Σ_a h²·max|∂²_a d| over the cell; the
// bound is taken from frame t's own second differences around each point (×2 for the
// mixed terms and the max over the cell). (The Gabor driver is not used: its truncated
// kernels make it piecewise continuous, with steps of ~5% of a kernel's peak.)
const char* kSmooth = R"({"drivers": [{"type": "radial", "center": [0.2, 0.2, 0.2], "radius": 0.2,
    "falloff": "gaussian"}], "mu": 1.0, "sigma": 0.6})";

TEST(MotionBake, FractionalWindMatchesShiftedDensityToInterpolationAccuracy) {
  const shaft::Recipe r = recipe_from(moving(R"({"fps": 1, "wind": [0.0037, 0.0021, -0.0013]})", kSmooth, R"({"model": "none"})"));
  const auto a = shaft::bake_frame(r, 1), b = shaft::bake_frame(r, 2);
  auto acc = a.density->getConstAccessor();
  openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(acc, a.density->transform());
  double err = 0, moved = 0;
  int n = 0, over = 0, over_wrong = 0;
  for (int x = 3; x < 61; ++x)
    for (int y = 3; y < 61; y += 2)
      for (int z = 3; z < 61; z += 2) {
        const double vb = value(*b.density, x, y, z);
        const double shifted = s.wsSample(openvdb::Vec3d(x * 0.01 - 0.0037, y * 0.01 - 0.0021, z * 0.01 + 0.0013));
        double bound = 0;
        const int c[3] = {x, y, z};
        for (int ax = 0; ax < 3; ++ax) {
          double worst2 = 0;
          for (int off = -1; off <= 1; ++off) {
            int lo[3] = {c[0], c[1], c[2]}, hi[3] = {c[0], c[1], c[2]}, mid[3] = {c[0], c[1], c[2]};
            mid[ax] += off;
            lo[ax] = mid[ax] - 1;
            hi[ax] = mid[ax] + 1;
            worst2 = std::max(worst2, double(std::fabs(value(*a.density, lo[0], lo[1], lo[2]) -
                                                       2 * value(*a.density, mid[0], mid[1], mid[2]) +
                                                       value(*a.density, hi[0], hi[1], hi[2]))));
          }
          bound += worst2 / 8.0;
        }
        bound = 2.0 * bound + 1e-6;  // + float rounding of the stored values
        over += std::fabs(vb - shifted) > bound;
        // The same comparison with the shift reversed: the test sees a wrong advection.
        const double wrong = s.wsSample(openvdb::Vec3d(x * 0.01 + 0.0037, y * 0.01 + 0.0021, z * 0.01 - 0.0013));
        over_wrong += std::fabs(vb - wrong) > bound;
        err += std::fabs(vb - shifted);
        moved += std::fabs(vb - value(*a.density, x, y, z));
        ++n;
      }
  EXPECT_EQ(over, 0) << "of " << n;
  EXPECT_GT(over_wrong, n / 50) << "of " << n;
  EXPECT_GT(moved, 5 * err) << "the frames must differ by more than the interpolation error";
}

// The white driver at the worst sub-voxel phase (½ voxel on every axis: eight equal
// weights) keeps u uniform: the fraction of voxels with d̄ ≤ F(q) is q. Neighbours share
// particles at this phase (effective sample ~N/8), so the decile fractions scatter by
// ~0.002 over 64³ voxels; 0.01 is 5σ. Plain trilinear interpolation of u would put ~2% of
// voxels, not 10%, below the first decile.
TEST(MotionBake, HalfVoxelPhaseKeepsTheLogNormalStatistics) {
  for (const char* wind : {"[0.005, 0.005, 0.005]", "[0.0025, 0, 0.0075]"}) {
    const shaft::Recipe r = recipe_from(moving(std::string(R"({"fps": 1, "wind": )") + wind + "}"));
    const auto g = shaft::bake_frame(r, 2);
    std::vector<float> v;
    for (auto it = g.density->cbeginValueOn(); it; ++it) v.push_back(*it);
    ASSERT_EQ(v.size(), 64u * 64u * 64u);
    for (double q = 0.1; q < 0.95; q += 0.1) {
      const float F = shaft::lognormal_cdf_float(10.0 * q, 0.5, 2.0);  // d̄ at u = q (x = 10u)
      const double frac = double(std::count_if(v.begin(), v.end(), [&](float d) { return d <= F; })) / double(v.size());
      EXPECT_NEAR(frac, q, 0.01) << wind << " q " << q;
    }
    // Directions: unit, isotropic (mean 0, second moment I/3).
    double m[3] = {0, 0, 0}, M[3][3] = {{0}};
    size_t n = 0;
    double worst_len = 0;
    for (auto it = g.direction->cbeginValueOn(); it; ++it, ++n) {
      const auto d = *it;
      worst_len = std::max(worst_len, std::fabs(double(d.length()) - 1.0));
      for (int a = 0; a < 3; ++a) {
        m[a] += d[a];
        for (int b = 0; b < 3; ++b) M[a][b] += double(d[a]) * d[b];
      }
    }
    EXPECT_LT(worst_len, 1e-6);
    for (int a = 0; a < 3; ++a) {
      EXPECT_LT(std::fabs(m[a] / double(n)), 0.01);
      for (int b = 0; b < 3; ++b) EXPECT_NEAR(M[a][b] / double(n), a == b ? 1.0 / 3.0 : 0.0, 0.01);
    }
  }
}

// At the start frame the moving lattice sits on the voxel centres: the white driver is
// the still bake's hash, voxel for voxel (through Φ⁻¹ and Φ: float-rounding agreement).
TEST(MotionBake, StartFrameEqualsTheStillBake) {
  const shaft::Recipe still = recipe_from(std::string("{") + kBox + "}");
  const shaft::Recipe mov = recipe_from(moving(R"({"wind": [1, 2, 3], "start_frame": 7})"));
  const auto a = shaft::bake(still), b = shaft::bake_frame(mov, 7);
  double worst = 0;
  for (auto it = a.density->cbeginValueOn(); it; ++it)
    worst = std::max(worst, double(std::fabs(*it - b.density->tree().getValue(it.getCoord()))));
  EXPECT_LT(worst, 2e-6);
}

TEST(MotionBake, StillRecipeIgnoresTheFrame) {
  const shaft::Recipe r = recipe_from(std::string("{") + kBox + "}");
  EXPECT_FALSE(r.motion.enabled);
  EXPECT_FALSE(r.resolved.contains("motion"));  // metadata unchanged from the still format
  const auto a = shaft::bake(r), b = shaft::bake_frame(r, 37);
  for (auto it = a.density->cbeginValueOn(); it; ++it)
    ASSERT_EQ(*it, b.density->tree().getValue(it.getCoord()));
  EXPECT_EQ(b.time, 0.0);
}

// Frame 9 baked alone, after other frames, and on one thread: bit-identical.
TEST(MotionBake, FrameIsAPureFunctionOfRecipeAndFrame) {
  const shaft::Recipe r = recipe_from(
      moving(R"({"fps": 24, "wind": [0.05, 0, 0], "settle": 0.01, "turbulence": {"amplitude": 0.2, "length_scale": 0.2}, "velocity": true})",
             "{}", R"({"model": "uniform"})", kSmallBox));
  const auto alone = shaft::bake_frame(r, 9);
  for (int f = 1; f < 9; ++f) shaft::bake_frame(r, f);
  const auto again = shaft::bake_frame(r, 9);
  shaft::BakedGrids one;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = shaft::bake_frame(r, 9);
  }
  ASSERT_TRUE(alone.velocity);
  for (auto it = alone.density->cbeginValueOn(); it; ++it) {
    ASSERT_EQ(*it, again.density->tree().getValue(it.getCoord()));
    ASSERT_EQ(*it, one.density->tree().getValue(it.getCoord()));
  }
  for (auto it = alone.direction->cbeginValueOn(); it; ++it)
    ASSERT_EQ(*it, one.direction->tree().getValue(it.getCoord()));
  for (auto it = alone.velocity->cbeginValueOn(); it; ++it)
    ASSERT_EQ(*it, one.velocity->tree().getValue(it.getCoord()));
}

void expect_same_grids(const shaft::BakedGrids& a, const shaft::BakedGrids& b) {
  ASSERT_EQ(a.density->activeVoxelCount(), b.density->activeVoxelCount());
  for (auto it = a.density->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, b.density->tree().getValue(it.getCoord()));
  for (auto it = a.direction->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, b.direction->tree().getValue(it.getCoord()));
  if (!a.velocity) return;
  for (auto it = a.velocity->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, b.velocity->tree().getValue(it.getCoord()));
}

// A turbulent sequence carries its flow-map checkpoint from frame to frame (flow_map.h):
// frames 13 and 30 of it equal the same frames baked alone (each building its checkpoints
// from t = 0) and on one thread, bit for bit; a frame before the first checkpoint is the
// direct trace's (a checkpoint longer than the shot).
TEST(MotionBake, CheckpointedSequenceEqualsFramesBakedAlone) {
  const std::string m = R"({"fps": 24, "wind": [0.05, 0, 0], "settle": 0.01, "velocity": true,
      "turbulence": {"amplitude": 0.2, "length_scale": 0.2}, "checkpoint": )";
  const shaft::Recipe r = recipe_from(moving(m + "0.05}", "{}", R"({"model": "uniform"})", kSmallBox));
  shaft::BakeCarry carry;
  shaft::BakedGrids seq2, seq13, seq30;
  for (int f = 1; f <= 30; ++f) {
    shaft::BakedGrids g = shaft::bake_frame(r, f, carry);
    if (f == 2) seq2 = std::move(g);
    if (f == 13) seq13 = std::move(g);
    if (f == 30) seq30 = std::move(g);
  }
  ASSERT_TRUE(carry.checkpoints);
  EXPECT_EQ(carry.checkpoints->level(), 24);  // t = 29/24 s over checkpoints of 0.05 s
  expect_same_grids(seq30, shaft::bake_frame(r, 30));
  expect_same_grids(seq13, shaft::bake_frame(r, 13));
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    expect_same_grids(seq30, shaft::bake_frame(r, 30));
  }
  // Backwards through the carry: rebuilt from t = 0, still the same.
  expect_same_grids(seq13, shaft::bake_frame(r, 13, carry));
  const shaft::Recipe direct = recipe_from(moving(m + "1e6}", "{}", R"({"model": "uniform"})", kSmallBox));
  expect_same_grids(seq2, shaft::bake_frame(direct, 2));
  // Past the first checkpoint the composed map differs from the direct trace (a little).
  const auto d30 = shaft::bake_frame(direct, 30);
  size_t differ = 0;
  for (auto it = seq30.density->cbeginValueOn(); it; ++it) differ += *it != d30.density->tree().getValue(it.getCoord());
  EXPECT_GT(differ, 0u);
}

// The velocity grid holds the flow: for wind and settle, the constant drift.
TEST(MotionBake, VelocityGridHoldsTheFlow) {
  const shaft::Recipe r = recipe_from(moving(R"({"wind": [0.1, 0.2, 0.3], "settle": 0.05, "velocity": true})"));
  const auto g = shaft::bake_frame(r, 3);
  ASSERT_TRUE(g.velocity);
  EXPECT_EQ(g.velocity->getName(), "velocity");
  EXPECT_EQ(g.velocity->activeVoxelCount(), g.density->activeVoxelCount());
  for (auto it = g.velocity->cbeginValueOn(); it; ++it) {
    ASSERT_FLOAT_EQ((*it)[0], 0.1f);
    ASSERT_FLOAT_EQ((*it)[1], 0.2f);
    ASSERT_FLOAT_EQ((*it)[2], 0.25f);
  }
}

// With turbulence, the automatic trace lattice (every 2nd voxel at length_scale = 20
// voxels, interpolated) stays close to the per-voxel trace; 8 voxels is visibly worse (all
// traced to t = 0 directly: a checkpoint longer than the shot). Through the default
// checkpoints (12 of them by t = 3 s, flow_map.h) the interpolation error compounds: still
// a small part of the motion.
TEST(MotionBake, TraceLatticeApproximatesThePerVoxelTrace) {
  const std::string m = R"({"fps": 1, "turbulence": {"amplitude": 0.02, "length_scale": 0.2}, "trace_spacing": )";
  const char* none = R"({"model": "none"})";
  auto frame = [&](const std::string& spacing, const std::string& checkpoint, int f) {
    return shaft::bake_frame(recipe_from(moving(m + spacing + R"(, "checkpoint": )" + checkpoint + "}", kSmooth, none, kSmallBox)), f);
  };
  const auto a = frame("1", "1e9", 4), b = frame("0", "1e9", 4), coarse = frame("8", "1e9", 4);
  const auto composed = frame("0", "0", 4), c = frame("1", "1e9", 1);
  double diff = 0, moved = 0, coarse_diff = 0, composed_diff = 0;
  size_t n = 0;
  for (auto it = a.density->cbeginValueOn(); it; ++it, ++n) {
    diff += std::fabs(*it - b.density->tree().getValue(it.getCoord()));
    moved += std::fabs(*it - c.density->tree().getValue(it.getCoord()));
    coarse_diff += std::fabs(*it - coarse.density->tree().getValue(it.getCoord()));
    composed_diff += std::fabs(*it - composed.density->tree().getValue(it.getCoord()));
  }
  EXPECT_GT(moved, 20 * diff) << "lattice error " << diff / n << " vs motion " << moved / n;
  EXPECT_GT(coarse_diff, 4 * diff);
  EXPECT_GT(moved, 10 * composed_diff) << "composed error " << composed_diff / n << " vs motion " << moved / n;
  std::printf("density error vs the per-voxel direct trace, in %% of the motion's change: trace lattice %.2f%%, "
              "through 12 checkpoints %.2f%%, 8-voxel lattice %.2f%%\n",
              100 * diff / moved, 100 * composed_diff / moved, 100 * coarse_diff / moved);
}

TEST(MotionRecipe, BadValuesAreRefused) {
  auto message = [](const std::string& motion) {
    try {
      recipe_from(moving(motion));
    } catch (const shaft::InputError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_NE(message(R"({"fps": 0})").find("motion.fps"), std::string::npos);
  EXPECT_NE(message(R"({"fps": -24})").find("motion.fps"), std::string::npos);
  EXPECT_NE(message(R"({"trace_spacing": 3})").find("trace_spacing"), std::string::npos);
  EXPECT_NE(message(R"({"checkpoint": -1})").find("motion.checkpoint"), std::string::npos);
  EXPECT_NE(message(R"({"turbulence": {"amplitude": -1}})").find("amplitude"), std::string::npos);
  EXPECT_NE(message(R"({"wnd": [1, 0, 0]})").find("wind"), std::string::npos);  // nearest key named
}

TEST(MotionRecipe, TooManyTraceStepsIsBadInputNotAHang) {
  const shaft::Recipe r = recipe_from(moving(R"({"step": 1e-9, "turbulence": {"amplitude": 0.1}})"));
  EXPECT_THROW(shaft::bake_frame(r, 100), shaft::InputError);
  const shaft::Recipe tiny = recipe_from(moving(R"({"checkpoint": 1e-9, "turbulence": {"amplitude": 0.1}})"));
  EXPECT_THROW(shaft::bake_frame(tiny, 100), shaft::InputError);
  const shaft::Recipe far = recipe_from(moving(R"({"wind": [1e6, 0, 0]})"));
  EXPECT_THROW(shaft::bake_frame(far, 1000000), shaft::InputError);
}

}  // namespace
