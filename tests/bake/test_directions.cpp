// Direction fields (directions.h): unit length, isotropy (mean 0, E[vvᵀ] = I/3), the
// Fibonacci set's equal areas, determinism, and the Gabor field's fallback.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "shaft/bake/directions.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace {

using shaft::Vec3d;

double norm(const Vec3d& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

struct Isotropy {
  double mean[3] = {0, 0, 0};
  double second[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};  // E[v_i v_j]
  double worst_unit_error = 0;
};

Isotropy moments(const std::vector<Vec3d>& v) {
  Isotropy m;
  for (const Vec3d& d : v) {
    m.worst_unit_error = std::max(m.worst_unit_error, std::abs(norm(d) - 1.0));
    for (int i = 0; i < 3; ++i) {
      m.mean[i] += d[i];
      for (int j = 0; j < 3; ++j) m.second[i][j] += d[i] * d[j];
    }
  }
  const double n = double(v.size());
  for (int i = 0; i < 3; ++i) {
    m.mean[i] /= n;
    for (int j = 0; j < 3; ++j) m.second[i][j] /= n;
  }
  return m;
}

// For N independent uniform unit vectors: sd(mean_i) = √(1/(3N)), sd(E[v_i²]) = √(4/(45N))
// (E[v⁴] = 1/5), sd(E[v_i v_j]) = √(1/(15N)). `sigmas` standard deviations are allowed.
void expect_isotropic(const std::vector<Vec3d>& v, double sigmas, const char* what) {
  const Isotropy m = moments(v);
  const double n = double(v.size());
  EXPECT_LT(m.worst_unit_error, 1e-6) << what;
  double worst[3] = {0, 0, 0};  // |mean|, |diagonal − 1/3|, |off-diagonal|, in sigmas
  for (int i = 0; i < 3; ++i) {
    worst[0] = std::max(worst[0], std::abs(m.mean[i]) / std::sqrt(1.0 / (3 * n)));
    for (int j = 0; j < 3; ++j) {
      if (i == j)
        worst[1] = std::max(worst[1], std::abs(m.second[i][i] - 1.0 / 3.0) / std::sqrt(4.0 / (45 * n)));
      else
        worst[2] = std::max(worst[2], std::abs(m.second[i][j]) / std::sqrt(1.0 / (15 * n)));
    }
  }
  std::printf("[stats] %s N=%.0f worst |mean| %.2f sd, |E[vi^2]-1/3| %.2f sd, |E[vivj]| %.2f sd, unit err %.1e\n",
              what, n, worst[0], worst[1], worst[2], m.worst_unit_error);
  EXPECT_LT(worst[0], sigmas) << what;
  EXPECT_LT(worst[1], sigmas) << what;
  EXPECT_LT(worst[2], sigmas) << what;
}

std::vector<Vec3d> per_voxel(int side, const std::function<Vec3d(int32_t, int32_t, int32_t)>& f) {
  std::vector<Vec3d> v;
  v.reserve(size_t(side) * side * side);
  for (int32_t x = -side / 2; x < side - side / 2; ++x)
    for (int32_t y = 0; y < side; ++y)
      for (int32_t z = 0; z < side; ++z) v.push_back(f(x, y, z));
  return v;
}

TEST(Directions, UniformIsUnitAndIsotropic) {
  // 46³ = 97 336 voxels, straddling x = 0: sd(mean_i) = 0.0019, so 5 sd is ±0.0093.
  expect_isotropic(per_voxel(46, [](int32_t x, int32_t y, int32_t z) { return shaft::direction_uniform(x, y, z, 0); }),
                   5.0, "uniform");
}

TEST(Directions, UniformIsDeterministicAndSeeded) {
  const Vec3d a = shaft::direction_uniform(-7, 3, 1000, 4);
  EXPECT_EQ(a, shaft::direction_uniform(-7, 3, 1000, 4));
  EXPECT_NE(a, shaft::direction_uniform(-7, 3, 1000, 5));
  EXPECT_NE(a, shaft::direction_uniform(-7, 3, 1001, 4));
}

TEST(Directions, FibonacciSetIsUnitAndIsotropic) {
  // The whole set is deterministic and far more even than random points: its moments are
  // within 1e-5 of the sphere's for n = 20 000 (random points: sd 0.004 for the mean).
  const uint32_t n = 20000;
  std::vector<Vec3d> v;
  for (uint32_t i = 0; i < n; ++i) v.push_back(shaft::fibonacci_point(i, n));
  const Isotropy m = moments(v);
  EXPECT_LT(m.worst_unit_error, 1e-6);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(m.mean[i], 0.0, 1e-5) << i;
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(m.second[i][j], i == j ? 1.0 / 3.0 : 0.0, 1e-5) << i << j;
  }
  std::printf("[stats] fibonacci set n=%u mean (%.2e, %.2e, %.2e) E[xx]-1/3 %.2e E[xy] %.2e\n", n, m.mean[0],
              m.mean[1], m.mean[2], m.second[0][0] - 1.0 / 3.0, m.second[0][1]);
}

// Equal area: the fraction of the n points in a spherical cap of half-angle θ about an
// axis matches the cap's area fraction (1 − cos θ)/2. Random points would miss by
// √(p(1 − p)/n) = 0.005 at n = 10 000; the Fibonacci set must stay within 0.0015 for every
// cap tried (about the poles by construction; about tilted axes through the spiral).
TEST(Directions, FibonacciPointsAreEqualArea) {
  const uint32_t n = 10000;
  std::vector<Vec3d> v;
  for (uint32_t i = 0; i < n; ++i) v.push_back(shaft::fibonacci_point(i, n));
  const Vec3d axes[] = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0.6, 0.0, 0.8}, {0.48, 0.6, 0.64}, {-0.36, 0.48, -0.8}};
  double worst = 0;
  for (const Vec3d& u : axes) {
    for (double cos_theta : {0.9, 0.5, 0.0, -0.3, -0.8}) {
      int inside = 0;
      for (const Vec3d& d : v) inside += d[0] * u[0] + d[1] * u[1] + d[2] * u[2] > cos_theta;
      const double error = std::abs(double(inside) / n - 0.5 * (1.0 - cos_theta));
      worst = std::max(worst, error);
      EXPECT_LT(error, 1.5e-3) << "axis (" << u[0] << ", " << u[1] << ", " << u[2] << ") cos " << cos_theta;
    }
  }
  std::printf("[stats] fibonacci n=%u worst cap-fraction error %.2e (random: sd 5e-3)\n", n, worst);
  // z-bands by construction: each of 10 equal bands holds exactly n/10 points.
  for (int b = 0; b < 10; ++b) {
    int count = 0;
    for (const Vec3d& d : v) count += d[2] < 1.0 - 0.2 * b && d[2] >= 1.0 - 0.2 * (b + 1);
    EXPECT_EQ(count, int(n / 10)) << "band " << b;
  }
}

TEST(Directions, FibonacciPickIsOneOfTheSetAndIsotropic) {
  const uint32_t small = 12;
  for (int32_t x = -20; x < 20; ++x) {
    const Vec3d d = shaft::direction_fibonacci(x, 2, -3, small, 9);
    bool found = false;
    for (uint32_t i = 0; i < small; ++i) found = found || d == shaft::fibonacci_point(i, small);
    EXPECT_TRUE(found) << x;
  }
  // n = 5000 directions picked by 97 336 voxels: statistically a uniform sample; 5 sd.
  expect_isotropic(
      per_voxel(46, [](int32_t x, int32_t y, int32_t z) { return shaft::direction_fibonacci(x, y, z, 5000, 3); }), 5.0,
      "fibonacci pick");
  EXPECT_THROW(shaft::fibonacci_point(0, 0), shaft::InputError);
  EXPECT_THROW(shaft::fibonacci_point(5, 5), shaft::InputError);
  EXPECT_THROW(shaft::direction_fibonacci(0, 0, 0, 0, 0), shaft::InputError);
}

// The three components are i.i.d. and symmetric under w → −w, so mean 0 and E[vvᵀ] = I/3
// hold exactly in expectation. Points 2.5 r apart are independent samples (test_gabor.cpp).
TEST(Directions, GaborIsUnitAndIsotropic) {
  shaft::GaborParams gp;
  gp.seed = 11;
  const shaft::GaborDirections field(gp);
  const double h = 2.5 * shaft::GaborNoise(gp).cell_size();
  std::vector<Vec3d> v;
  const int side = 20;  // 8000 points: sd(mean_i) = 0.0065
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j)
      for (int k = 0; k < side; ++k) v.push_back(field.at(h * (i - 10), h * j, h * k, i, j, k));
  expect_isotropic(v, 5.0, "gabor");
  EXPECT_EQ(field.at(0.3, -0.7, 2.0, 0, 0, 2), field.at(0.3, -0.7, 2.0, 0, 0, 2));
}

TEST(Directions, GaborFallsBackToUniformWhereTheNoiseVanishes) {
  shaft::GaborParams gp;
  gp.impulses_per_cell = 1e-9;  // almost surely no impulse in reach: N = 0 exactly
  gp.seed = 21;
  const shaft::GaborDirections field(gp);
  for (int32_t x = -5; x < 5; ++x)
    EXPECT_EQ(field.at(0.5 * x, 0.25, -3.0, x, 1, -6), shaft::direction_uniform(x, 1, -6, 21)) << x;
  // And where the noise is non-zero it is the noise's direction, not the fallback.
  gp.impulses_per_cell = 16.0;
  const shaft::GaborDirections dense(gp);
  int fallbacks = 0;
  for (int32_t x = -50; x < 50; ++x)
    fallbacks += dense.at(0.37 * x, 0.25, -3.0, x, 1, -6) == shaft::direction_uniform(x, 1, -6, 21);
  EXPECT_EQ(fallbacks, 0);
}

}  // namespace
