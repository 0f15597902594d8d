// The I_s term (paper §4, Eq. 1, 3–5, 9): absent where d̄ = 0, and softening the shaft's
// edge (paper §5: "dark neighbour particles" outside the shaft).
#include <gtest/gtest.h>

#include <cmath>

#include <algorithm>

#include <glm/geometric.hpp>

#include "render_fixtures.h"
#include "shaft/render/paper_model.h"
#include "shaft/render/lights.h"
#include "shaft/render/visibility.h"
#include "shaft/sun05/sun05.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// A directional light straight down through a slit x ∈ [1.4, 1.8] in a slab above a 32³
// dust box (world [−0.05, 3.15]³); the camera looks along +y, nearly parallel to the
// slit's planes, so I_o alone is a step across the shaft's edge.
// io_gain 0.02 (paper §7: I_o times a constant) balances the terms: with the paper's c1,
// c2 and k_d, w·I_s is about 1.4% of I_o at d̄ = 0.5, too faint to move a 10–90% edge.
Json shaft_scene(double is_gain) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -30.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 1.8}, {"resolution", {96, 32}}}},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {0, 0, -1}}, {"intensity", 1.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {-3, -3, 4}}, {"max", {1.4, 6, 4.1}}, {"visible", false}},
                                    {{"type", "box"}, {"min", {1.8, -3, 4}}, {"max", {6, 6, 4.1}}, {"visible", false}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"is_gain", is_gain}, {"io_gain", 0.02}}},
          {"render", {{"step", 0.5}, {"shadow", "exact"}}}};
}

// Width (pixels) of the left edge of the middle row of `v` (stride channels): the distance
// between the crossings of lo·peak and hi·peak.
double edge_width(const std::vector<float>& v, int stride, int w, int h, double lo, double hi) {
  std::vector<double> row(w);
  double peak = 0;
  for (int x = 0; x < w; ++x) {
    row[x] = v[(size_t(h / 2) * w + x) * stride];
    peak = std::max(peak, row[x]);
  }
  auto crossing = [&](double level) {
    for (int x = 1; x < w / 2 + 1; ++x)
      if (row[x - 1] < level && row[x] >= level) return x - 1 + (level - row[x - 1]) / (row[x] - row[x - 1]);
    return double(NAN);
  };
  return crossing(hi * peak) - crossing(lo * peak);
}

class IsTerm : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test_dir(); }
  std::string dir_;
};

TEST_F(IsTerm, ZeroDensityGivesNoIs) {
  GridSpec g;
  g.density = 0.f;
  write_grid(dir_ + "/box.vdb", g);
  const shaft::Frame f = render_doc(shaft_scene(1.0), dir_);
  double io = 0;
  for (size_t i = 0; i < f.is.size(); ++i) {
    ASSERT_EQ(f.is[i], 0.f) << i;
    io += f.io[i];
  }
  EXPECT_GT(io, 0);                  // I_o does not depend on d̄
  EXPECT_EQ(f.stats.neighbours, 0u);  // the weight is 0: no direction lookups, no I_s
}

TEST_F(IsTerm, ShaftEdgeIsSofterWithIsOn) {
  GridSpec g;
  g.density = 0.5f;
  write_grid(dir_ + "/box.vdb", g);
  const shaft::Frame off = render_doc(shaft_scene(0.0), dir_);
  const shaft::Frame on = render_doc(shaft_scene(1.0), dir_);
  // The pixel scale: the 1.8° × 3 horizontal field over 31.6 world units ≈ 0.031 world
  // units per pixel; D_i = k_c (1 − d̄) = 3.5 voxels = 0.35 world units ≈ 11 pixels is the
  // reach of a neighbour particle.
  const double w_off = edge_width(off.rgba, 4, off.width, off.height, 0.1, 0.9);
  const double w_on = edge_width(on.rgba, 4, on.width, on.height, 0.1, 0.9);
  const double w_is = edge_width(on.is, 3, on.width, on.height, 0.1, 0.9);
  std::printf("edge width (pixels): I_s off %.2f, on %.2f, I_s channel alone %.2f\n", w_off, w_on, w_is);
  ASSERT_FALSE(std::isnan(w_off) || std::isnan(w_on) || std::isnan(w_is));
  // I_o alone: a step, blurred only by the rays' convergence over the chord (< 2 pixels).
  EXPECT_LT(w_off, 2.0);
  // With I_s the light leaks over the neighbour radius: the edge widens by several pixels.
  EXPECT_GT(w_on, w_off + 3.0);
  // The I_s channel itself ramps over a good part of the ±k_c band (≥ 10 pixels).
  EXPECT_GT(w_is, 10.0);
  double sum_is = 0;
  for (float v : on.is) sum_is += v;
  EXPECT_GT(sum_is, 0);
}

}  // namespace

namespace {

// One sample written out by hand from the paper's equations (Eq. 1, 3–5, 9 and the T_sp
// clamp), against PaperIntegrator::sample: the wiring of every term.
TEST(IsSample, OneSampleMatchesThePaperEquationsWithClamps) {
  const std::string dir = test_dir();
  for (const char* form : {"paper", "sun05"})
    for (float d : {1e-4f, 0.3f, 0.9f, 1.0f}) {
      SCOPED_TRACE(std::string(form) + " d=" + std::to_string(d));
      GridSpec g;
      g.hi = openvdb::Coord(15);
      g.density = d;
      write_grid(dir + "/c.vdb", g);
      Json doc = {{"version", 1},
                  {"camera", {{"from", {0.8, -3, 0.8}}, {"to", {0.8, 0.8, 0.8}}}},
                  {"lights", Json::array({{{"type", "point"}, {"position", {0.8, 0.8, 3.0}}, {"intensity", 5.0}}})},
                  {"volume", {{"path", "c.vdb"}}},
                  {"model", {{"t_sp", form}, {"io_gain", 0.5}, {"neighbours", 1}}}};  // the voxel's own direction only
      const shaft::Scene scene = shaft::parse_scene(doc, dir + "/s.json", dir);
      const shaft::Medium medium(scene.volume, true);
      const shaft::Geometry geometry(scene.geometry);
      const shaft::LightModel light(scene.lights[0], 0.05);
      shaft::VisibilityOptions vo;
      const auto vis = shaft::make_visibility(geometry, light, vo, shaft::null_progress());
      ASSERT_TRUE(vis->trivial());
      const shaft::PaperIntegrator integ(scene.model, scene.render, medium, {{&light, vis.get()}});
      auto st = integ.make_state();
      const glm::dvec3 R(0.8, 0.8, 0.8);  // the centre of voxel (8, 8, 8)
      glm::dvec3 io, is;
      integ.sample(st, R, d, io, is);

      const glm::dvec3 L(0.8, 0.8, 3.0);
      EXPECT_NEAR(io.x, 0.5 * 5.0 / (2.2 * 2.2), 1e-12);
      const double dbar = d, w = 1 - std::pow(1 - dbar, 0.4);
      const openvdb::Vec3s hv = hashed_direction(8, 8, 8);
      const glm::dvec3 dirv = glm::normalize(glm::dvec3(hv[0], hv[1], hv[2]));
      const double D_vox = 7.0 * (1 - dbar);
      const glm::dvec3 C = R + D_vox * 0.1 * dirv;
      const double D_sp = glm::length(L - C);
      const double cos_s = glm::dot(-dirv, (L - C) / D_sp);
      const double beta = ((1 - dbar) + 0.05) * 0.03 / 0.1;  // per voxel → per world unit
      double T = std::string(form) == "paper" ? (D_vox > 0 ? dbar / D_vox : 50.0) : beta * D_sp;
      T = std::clamp(T, 0.01, 50.0);
      const shaft::sun05::Evaluator ev(shaft::sun05::Mode::table);
      const double Lp = ev.surface_radiance(1.0, 1.0, beta, T, D_sp, cos_s).total();
      EXPECT_NEAR(is.x, 5.0 * Lp * w, 1e-9 * std::max(1.0, 5.0 * Lp * w));
      EXPECT_TRUE(std::isfinite(is.x));
      EXPECT_GT(is.x, 0);
    }
}

}  // namespace
