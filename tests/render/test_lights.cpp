// Lights: the spot cone profile and the region a light reaches (the march's clip).
#include <gtest/gtest.h>

#include <cmath>

#include <glm/geometric.hpp>

#include "shaft/render/lights.h"

namespace {

shaft::Light spot() {
  shaft::Light l;
  l.type = shaft::LightType::kSpot;
  l.position = {0, 0, 5};
  l.direction = {0, 0, -1};
  l.cone_angle_deg = 30;
  l.soft_edge_deg = 10;
  l.intensity = 2;
  return l;
}

TEST(Lights, SpotProfileAndFalloff) {
  const shaft::LightModel m(spot(), 0.01);
  const double t20 = std::tan(20 * M_PI / 180), t30 = std::tan(30 * M_PI / 180), t25 = std::tan(25 * M_PI / 180);
  EXPECT_EQ(m.profile({0, 0, 0}), 1.0);
  EXPECT_EQ(m.profile({5 * t20 * 0.999, 0, 0}), 1.0);  // inside the inner angle
  EXPECT_EQ(m.profile({5 * t30 * 1.001, 0, 0}), 0.0);  // outside the edge
  const double mid = m.profile({5 * t25, 0, 0});
  EXPECT_GT(mid, 0.3);
  EXPECT_LT(mid, 0.7);
  EXPECT_EQ(m.profile({0, 0, 6}), 0.0);  // behind the light
  EXPECT_NEAR(m.arriving({0, 0, 1}).x, 2.0 / 16.0, 1e-12);
  // Light inside the dust: the distance is clamped to r_min, so the value stays finite.
  EXPECT_NEAR(m.arriving({0, 0, 5}).x, 2.0 / (0.01 * 0.01), 1e-6);
}

// axis_cosine (the add-on sets it for Blender spots: Cycles 3.4 multiplies its smoothstep by
// the cosine to the axis, measured by tests/blender/test_light_units.py): the same profile
// times cos θ, computed here from the geometry, inside, across the soft edge and outside.
TEST(Lights, SpotAxisCosineMultipliesTheProfile) {
  shaft::Light l = spot();
  const shaft::LightModel plain(l, 0.01);
  l.axis_cosine = true;
  const shaft::LightModel cosine(l, 0.01);
  for (double deg = 0; deg < 40; deg += 0.5) {
    const double x = 5 * std::tan(deg * M_PI / 180);
    const glm::dvec3 p(x, 0.3 * x, 0);
    const double c = 5 / glm::length(p - glm::dvec3(0, 0, 5));
    EXPECT_NEAR(cosine.profile(p), c * plain.profile(p), 1e-12) << deg;
  }
  EXPECT_NEAR(cosine.profile({5 * std::tan(15 * M_PI / 180), 0, 0}), std::cos(15 * M_PI / 180), 1e-12);
  EXPECT_EQ(cosine.profile({5 * std::tan(31 * M_PI / 180), 0, 0}), 0.0);
}

TEST(Lights, ClipMatchesBruteForceConeTest) {
  const shaft::LightModel m(spot(), 0.01);
  const double dilate = 0.3;
  // Brute force: the points within `dilate` of the cone lie inside the clipped interval.
  const double alpha = 30 * M_PI / 180;
  auto near_cone = [&](const glm::dvec3& p) {
    const glm::dvec3 v = p - glm::dvec3(0, 0, 5);
    const double along = -v.z, radial = std::hypot(v.x, v.y);
    if (along <= 0 && glm::length(v) > dilate) return false;
    // Distance to the cone surface (for points outside it).
    const double ang = std::atan2(radial, along);
    if (ang <= alpha) return true;
    return glm::length(v) * std::sin(ang - alpha) <= dilate || glm::length(v) <= dilate;
  };
  int checked = 0;
  for (int k = 0; k < 200; ++k) {
    const glm::dvec3 o(-4 + 0.04 * k, -3 + 0.01 * k, 2 - 0.02 * k);
    const glm::dvec3 d = glm::normalize(glm::dvec3(1 - 0.01 * k, 0.5, 0.2 + 0.005 * k));
    double t0 = 0, t1 = 20;
    const bool hit = m.clip(o, d, dilate, t0, t1);
    for (double t = 0; t < 20; t += 0.01) {
      if (!near_cone(o + t * d)) continue;
      ++checked;
      ASSERT_TRUE(hit) << k;
      ASSERT_GE(t, t0 - 1e-9) << k;
      ASSERT_LE(t, t1 + 1e-9) << k;
    }
  }
  EXPECT_GT(checked, 100);
  // A ray far from the cone misses; a ray along the axis is clipped to its forward part.
  double t0 = 0, t1 = 100;
  EXPECT_FALSE(m.clip({20, 0, 0}, {0, 1, 0}, dilate, t0, t1));
  t0 = 0;
  t1 = 100;
  ASSERT_TRUE(m.clip({0, 0, 10}, {0, 0, -1}, 0.0, t0, t1));
  EXPECT_NEAR(t0, 5.0, 1e-6);  // the apex is a double root: √ε precision
  EXPECT_EQ(t1, 100);
}

TEST(Lights, PointAndDirectionalReachEverywhere) {
  shaft::Light p;
  p.type = shaft::LightType::kPoint;
  shaft::Light d;
  d.type = shaft::LightType::kDirectional;
  d.direction = {0, 0, -1};
  for (const auto& l : {p, d}) {
    const shaft::LightModel m(l, 0.01);
    double t0 = 1, t1 = 2;
    EXPECT_TRUE(m.clip({5, 5, 5}, {1, 0, 0}, 0, t0, t1));
    EXPECT_EQ(t0, 1);
    EXPECT_EQ(t1, 2);
  }
  const shaft::LightModel md(d, 0.01);
  double dist = 0;
  const glm::dvec3 to = md.to_light({1, 2, 3}, dist);
  EXPECT_TRUE(std::isinf(dist));
  EXPECT_EQ(to.z, 1.0);
}

}  // namespace
