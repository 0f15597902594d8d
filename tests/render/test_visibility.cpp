// Visibility::dark_along, the segment test the march uses to skip runs of dark samples:
// wherever it says "dark", dark_within must hold at every point of the segment (it is only
// ever a shortcut for those per-point tests), and it must say "dark" often enough to pay.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "shaft/render/geometry.h"
#include "shaft/render/lights.h"
#include "shaft/render/visibility.h"

namespace {

using shaft::dvec3;

// A slab z ∈ [3, 3.05] with a slit x ∈ [−0.2, 0.3], above the region [−1.5, 1.5]² × [2, 2.95].
shaft::Geometry slab() {
  shaft::GeometryItem left, right;
  left.box_min = {-3, -3, 3};
  left.box_max = {-0.2, 3, 3.05};
  right.box_min = {0.3, -3, 3};
  right.box_max = {3, 3, 3.05};
  return shaft::Geometry({left, right});
}

void check_light(const shaft::Light& light, const char* what) {
  const shaft::Geometry g = slab();
  const shaft::LightModel model(light, 0.025);
  shaft::VisibilityOptions o;
  o.map_size = 256;
  o.pcf = 1;
  o.reach = 0.12;
  o.region_min = dvec3(-1.7, -1.7, 1.8);
  o.region_max = dvec3(1.7, 1.7, 2.98);
  const auto vis = shaft::make_visibility(g, model, o, shaft::null_progress());
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  int dark_segments = 0, lit_points_on_dark = 0;
  for (int i = 0; i < 4000; ++i) {
    // Up to just under the slab, where the depth along a segment decides.
    const dvec3 a(3 * u(rng) - 1.5, 3 * u(rng) - 1.5, 2.0 + 0.95 * u(rng));
    const dvec3 dir = dvec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    const dvec3 b = a + 0.4 * u(rng) * dir;
    for (double radius : {0.12, 0.06}) {
      if (!vis->dark_along(a, b, radius)) continue;
      ++dark_segments;
      for (int k = 0; k <= 64; ++k)
        if (!vis->dark_within(a + (k / 64.0) * (b - a), radius)) ++lit_points_on_dark;
    }
    // A radius beyond the reach the maps were built for is never proven dark.
    EXPECT_FALSE(vis->dark_along(a, b, 0.2)) << what;
  }
  EXPECT_EQ(lit_points_on_dark, 0) << what;
  EXPECT_GT(dark_segments, 1000) << what << ": the segment test proves (almost) nothing dark";
}

TEST(DarkAlong, ImpliesDarkWithinAtEveryPointOfTheSegment) {
  shaft::Light spot;
  spot.type = shaft::LightType::kSpot;
  spot.position = {0.05, 0, 6};
  spot.cone_angle_deg = 40;
  check_light(spot, "spot (one perspective face)");
  shaft::Light point;
  point.position = {0.05, 0, 6};
  check_light(point, "point (cube map)");
  shaft::Light sun;
  sun.type = shaft::LightType::kDirectional;
  sun.direction = {0.1, 0.05, -1};
  sun.direction /= std::sqrt(1.0125);
  check_light(sun, "directional (orthographic map)");
}

}  // namespace
