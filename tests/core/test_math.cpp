// The shared small numerics (shaft/core/math.h): the frames built around a direction are
// orthonormal and right-handed for directions all over the sphere, including those near the
// axes where the helper axis switches; π is the double nearest π; vec_text's form.
#include <gtest/gtest.h>

#include <cmath>

#include "shaft/core/math.h"

namespace {

// Directions over the whole sphere (a Fibonacci spiral) plus the axes and points just on
// either side of the helper switch (|x| = 0.9, |z| = 0.9).
std::vector<shaft::dvec3> directions() {
  std::vector<shaft::dvec3> out;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n, r = std::sqrt(1.0 - z * z);
    const double phi = 2.0 * shaft::kPi * std::fmod(i * 0.6180339887498949, 1.0);
    out.push_back({r * std::cos(phi), r * std::sin(phi), z});
  }
  for (double s : {-1.0, 1.0})
    for (double a : {0.9 - 1e-12, 0.9, 0.9 + 1e-12, 1.0}) {
      const double b = std::sqrt(1.0 - a * a);
      out.push_back({s * a, b, 0});
      out.push_back({0, b, s * a});
    }
  return out;
}

// Tolerance: a few ulps of the normalisation and the cross products of unit vectors.
constexpr double kTol = 1e-14;

TEST(Math, OrthonormalFrameIsOrthonormalAndRightHanded) {
  for (const shaft::dvec3& w : directions()) {
    shaft::dvec3 u, v;
    shaft::orthonormal_frame(w, u, v);
    EXPECT_NEAR(glm::length(u), 1.0, kTol);
    EXPECT_NEAR(glm::length(v), 1.0, kTol);
    EXPECT_NEAR(glm::dot(u, w), 0.0, kTol);
    EXPECT_NEAR(glm::dot(v, w), 0.0, kTol);
    EXPECT_NEAR(glm::dot(u, v), 0.0, kTol);
    const shaft::dvec3 c = glm::cross(u, v);  // u × v = w: right-handed (u, v, w)
    EXPECT_NEAR(glm::length(c - w), 0.0, 4 * kTol) << w.x << " " << w.y << " " << w.z;
  }
}

TEST(Math, PerpendicularIsAUnitNormal) {
  for (const shaft::dvec3& f : directions()) {
    const shaft::dvec3 p = shaft::perpendicular(f);
    EXPECT_NEAR(glm::length(p), 1.0, kTol);
    EXPECT_NEAR(glm::dot(p, f), 0.0, kTol);
  }
}

TEST(Math, PiAndDegree) {
  EXPECT_EQ(shaft::kPi, std::acos(-1.0));  // acos(-1) is correctly rounded in glibc
  EXPECT_EQ(shaft::kHalfPi, std::acos(0.0));
  EXPECT_NEAR(180.0 * shaft::kDegree, shaft::kPi, 4e-16);
}

TEST(Math, VecText) {
  EXPECT_EQ(shaft::vec_text(shaft::dvec3(1, -0.5, 1234567.0)), "(1, -0.5, 1.23457e+06)");
  EXPECT_EQ(shaft::vec_text(0.1, 2, 3), "(0.1, 2, 3)");
}

}  // namespace
