// render.light_cache "voxels" (docs/render.md "Light cache"): the per-voxel I_o and diffuse
// I_s of the paper's model, against the definition computed by hand from exact samples, and
// the properties a farm relies on (any thread count, any tile: the same bits).
#include <gtest/gtest.h>

#include <cmath>

#include <algorithm>
#include <vector>

#include <glm/common.hpp>
#include <glm/geometric.hpp>
#include <tbb/global_control.h>

#include "render_fixtures.h"
#include "shaft/render/paper_model.h"
#include "shaft/render/lights.h"
#include "shaft/render/region.h"
#include "shaft/render/render.h"
#include "shaft/render/visibility.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// White-noise dust (as shaft-bake's white driver makes it): neighbouring voxels are
// independent, the hardest case for a per-voxel cache.
float noise(const openvdb::Coord& c) {
  const uint64_t h = shaft::cell_hash(shaft::pack_coord(c.x(), c.y(), c.z()), shaft::Channel::kDensityWhite, 3);
  return float(0.05 + 0.9 * shaft::unit_double(h));
}

Json scene_doc(const std::string& light_cache, double k_s, const std::string& io_weight) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -4.0, 1.9}}, {"to", {1.6, 1.6, 1.5}}, {"fov", 40}, {"resolution", {48, 32}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {2.2, 1.0, 4.5}}, {"intensity", 20.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {0.2, 0.2, 3.6}}, {"max", {1.4, 2.8, 3.7}}}})},
          {"volume", {{"path", "noise.vdb"}}},
          {"model", {{"k_s", k_s}, {"io_weight", io_weight}, {"neighbours", 2}}},
          {"render", {{"preset", "preview"}, {"light_cache", light_cache}, {"shadow", "exact"}}}};
}

class LightCacheTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.field = noise;
    write_grid(dir_ + "/noise.vdb", g);
  }
  std::string dir_;
};

// shade() with the cache is, by definition (docs/render.md), the exact I_o and specular
// term at R plus the exact diffuse I_s at the centre of R's voxel, interpolated linearly in
// w = 1 − (1 − d̄)^0.4 between the two d̄ nodes around w(d̄). Built here from
// PaperIntegrator::sample alone; the cache stores floats and sample() takes the node's d̄ as a
// float, so they agree to float rounding.
TEST_F(LightCacheTest, ShadeIsTheInterpolationOfExactSamples) {
  for (const double k_s : {0.0, 0.4})
    for (const char* weight : {"constant", "density"}) {
      SCOPED_TRACE(std::string("k_s ") + std::to_string(k_s) + ", io_weight " + weight);
      const shaft::Scene cached = shaft::parse_scene(scene_doc("voxels", k_s, weight), dir_ + "/s.json", dir_);
      const shaft::Scene exact = shaft::parse_scene(scene_doc("off", k_s, weight), dir_ + "/s.json", dir_);
      ASSERT_TRUE(cached.render.light_cache);
      ASSERT_FALSE(exact.render.light_cache);
      const shaft::Medium medium(cached.volume, true);
      const shaft::Geometry geometry(cached.geometry);
      const shaft::LightModel light(cached.lights[0], 0.1);
      shaft::VisibilityOptions vo;
      vo.mode = shaft::ShadowMode::kExact;
      const auto vis = shaft::make_visibility(geometry, light, vo, shaft::null_progress());
      const shaft::PaperIntegrator ci(cached.model, cached.render, medium, {{&light, vis.get()}}, &geometry);
      const shaft::PaperIntegrator ei(exact.model, exact.render, medium, {{&light, vis.get()}}, &geometry);
      auto cs = ci.make_state();
      auto es = ei.make_state();
      const glm::dvec3 ray = glm::normalize(glm::dvec3(0.3, 1.0, -0.2));
      int checked = 0, lit = 0;
      for (int n = 0; n < 60; ++n) {
        // Points spread over the box (voxel 0.1, voxels 0..31), off the voxel lattice.
        const glm::dvec3 R(0.3137 + 0.0471 * n, 0.4211 + 0.0383 * ((n * 7) % 60), 0.3529 + 0.0429 * ((n * 13) % 60));
        bool active = false;
        const float d = cs.sampler->density(R, true, active);
        ASSERT_TRUE(active);
        glm::dvec3 io, is;
        ci.shade(cs, R, d, io, is, ray);

        // I_o: exact at R, as without the cache.
        const glm::dvec3 x = R / 0.1;
        glm::dvec3 io_ref, unused;
        ei.sample(es, R, d, io_ref, unused);
        // I_s: R's voxel centre, the two nodes around w(d̄). The nodes as docs/render.md
        // states them: d̄ = 0, 8 equally spaced in w, 8 at T_sp = 0.01·5000^(i/7) (the paper's
        // T_sp = d̄ / (7 (1 − d̄)) between its clamps 0.01 and 50), ascending.
        const glm::dvec3 centre = glm::floor(x + 0.5) * 0.1;
        std::vector<double> nodes{0.0};
        for (int i = 1; i <= 8; ++i) nodes.push_back(1 - std::pow(1 - i / 8.0, 1 / 0.4));
        for (int i = 0; i < 8; ++i) {
          const double T = 0.01 * std::pow(5000.0, i / 7.0);
          nodes.push_back(7 * T / (1 + 7 * T));
        }
        std::sort(nodes.begin(), nodes.end());
        auto w_of = [](double dd) { return 1 - std::pow(1 - dd, 0.4); };
        const double w = w_of(double(d));
        int j = 0;
        while (j < 15 && w_of(nodes[j + 1]) <= w) ++j;
        const double t = (w - w_of(nodes[j])) / (w_of(nodes[j + 1]) - w_of(nodes[j]));
        auto node_is = [&](int m) {
          if (m == 0) return glm::dvec3(0);
          glm::dvec3 o, s;
          ei.sample(es, centre, float(nodes[m]), o, s);  // no ray direction: no specular term
          return s;
        };
        const glm::dvec3 lo = node_is(j), hi = node_is(j + 1);
        glm::dvec3 is_ref = lo + t * (hi - lo);
        if (k_s > 0) {  // the specular term at R: sample with the ray minus sample without it
          glm::dvec3 o1, s1, o0, s0;
          ei.sample(es, R, d, o1, s1, ray);
          ei.sample(es, R, d, o0, s0);
          is_ref += s1 - s0;
        }
        // Float storage of the entries, and the node's d̄ passed to sample() as a float
        // (a relative change of ≤ 6e-8 in d̄, ≤ 1e-5 in I_s through T_sp and β).
        for (int c = 0; c < 3; ++c) {
          EXPECT_EQ(io[c], io_ref[c]) << n;
          EXPECT_NEAR(is[c], is_ref[c], 2e-5 * std::max(1e-3, std::fabs(is_ref[c]))) << n;
        }
        ++checked;
        if (io_ref.x > 0 && is_ref.x > 0) ++lit;
      }
      EXPECT_EQ(checked, 60);
      EXPECT_GT(lit, 30);  // most points see the light: the comparison is not of zeros
    }
}

// The render with the cache is close to the exact one on white-noise dust (the worst case):
// docs/trade.md puts it on the time–error curve; here a bound that catches a wrong
// interpolation (wrong corner, node or weight gives 10–90 % in I_s, see the docs).
TEST_F(LightCacheTest, CloseToTheExactRender) {
  const shaft::Frame e = render_doc(scene_doc("off", 0.0, "constant"), dir_);
  const shaft::Frame c = render_doc(scene_doc("voxels", 0.0, "constant"), dir_);
  double se = 0, sc = 0, d2 = 0, ie = 0, ic = 0;
  for (size_t i = 0; i < e.rgba.size(); i += 4) {
    se += e.rgba[i];
    sc += c.rgba[i];
    d2 += (c.rgba[i] - e.rgba[i]) * double(c.rgba[i] - e.rgba[i]);
  }
  for (size_t i = 0; i < e.is.size(); i += 3) {
    ie += e.is[i];
    ic += c.is[i];
  }
  const double n = double(e.rgba.size() / 4), mean = se / n;
  ASSERT_GT(mean, 0);
  ASSERT_GT(ie, 0);
  const double rmse = std::sqrt(d2 / n) / mean;
  std::printf("light cache vs exact: beauty rel. RMSE %.4f, bias %+.4f; I_s bias %+.4f; %llu voxels lit\n", rmse,
              sc / se - 1, ic / ie - 1, (unsigned long long)c.stats.cached_voxels);
  EXPECT_LT(rmse, 0.05);
  EXPECT_LT(std::fabs(sc / se - 1), 0.01);
  EXPECT_LT(std::fabs(ic / ie - 1), 0.05);
  EXPECT_GT(c.stats.cached_voxels, 0u);
  EXPECT_EQ(e.stats.cached_voxels, 0u);
}

// Entries are pure functions of the voxel, whichever thread fills them first: the same bits
// at 1 thread and at many, and a tile's pixels are the full frame's.
TEST_F(LightCacheTest, SameBitsAtAnyThreadCountAndTile) {
  const Json doc = scene_doc("voxels", 0.4, "constant");
  shaft::Frame one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = render_doc(doc, dir_);
  }
  const shaft::Frame many = render_doc(doc, dir_);
  ASSERT_EQ(one.rgba.size(), many.rgba.size());
  EXPECT_TRUE(one.rgba == many.rgba);
  EXPECT_TRUE(one.is == many.is);
  EXPECT_TRUE(one.io == many.io);
  EXPECT_EQ(one.stats.cached_voxels, many.stats.cached_voxels);  // each voxel counted once

  const shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  const shaft::Medium medium(scene.volume, true);
  const shaft::Geometry geometry(scene.geometry);
  const shaft::PixelRegion region{10, 7, 30, 25};
  const shaft::Frame tile = shaft::render(scene, medium, geometry, shaft::null_progress(), region);
  int differing = 0;
  for (int y = region.y0; y < region.y1; ++y)
    for (int x = region.x0; x < region.x1; ++x) {
      const size_t full = (size_t(y) * one.width + x) * 4;
      const size_t part = (size_t(y - region.y0) * tile.width + (x - region.x0)) * 4;
      for (int c = 0; c < 4; ++c) differing += one.rgba[full + c] != tile.rgba[part + c];
    }
  EXPECT_EQ(differing, 0);
}

// The physical model has no such cache: the knob leaves its image alone.
TEST_F(LightCacheTest, ThePhysicalModelIgnoresIt) {
  Json a = scene_doc("off", 0.0, "constant"), b = scene_doc("voxels", 0.0, "constant");
  a["model"] = {{"name", "physical"}};
  b["model"] = {{"name", "physical"}};
  const shaft::Frame fa = render_doc(a, dir_), fb = render_doc(b, dir_);
  EXPECT_TRUE(fa.rgba == fb.rgba);
  EXPECT_EQ(fb.stats.cached_voxels, 0u);
}

// RenderCache::keep_medium_light (an interactive session's renderer): the cache is taken
// over by the next render while the Medium and the keys that feed it are the same, so a
// camera move computes only the entries it did not have; every frame equals a fresh
// render's bits. A knob that feeds the cache, another Medium, or a cache without
// keep_medium_light (shaft-render's sequences) computes them anew.
TEST_F(LightCacheTest, KeptAcrossRendersWhileItsInputsStay) {
  Json doc = scene_doc("voxels", 0.4, "constant");
  auto fresh = [&](const Json& d) { return render_doc(d, dir_); };
  auto same = [](const shaft::Frame& a, const shaft::Frame& b) { return a.rgba == b.rgba && a.is == b.is && a.io == b.io; };
  shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  const shaft::Medium medium(scene.volume, true);
  const shaft::Geometry geometry(scene.geometry);
  shaft::RenderCache cache, plain;
  cache.keep_medium_light = true;
  auto render = [&](const Json& d, shaft::RenderCache& c, const shaft::Medium& m) {
    return shaft::render(shaft::parse_scene(d, dir_ + "/scene.json", dir_), m, geometry, shaft::null_progress(),
                         std::nullopt, &c);
  };
  const shaft::Frame first = render(doc, cache, medium);
  EXPECT_TRUE(same(first, fresh(doc)));
  doc["camera"]["from"] = {1.7, -3.9, 2.0};
  const shaft::Frame moved = render(doc, cache, medium), moved_fresh = fresh(doc);
  EXPECT_TRUE(same(moved, moved_fresh));
  EXPECT_FALSE(same(moved, first));
  EXPECT_EQ(cache.reused, 1u);  // the shadow maps were kept: so is the light cache
  EXPECT_EQ(cache.light_cache_reused, 1u);
  EXPECT_LT(moved.stats.cached_voxels, moved_fresh.stats.cached_voxels);
  EXPECT_TRUE(same(render(doc, plain, medium), moved_fresh));
  EXPECT_EQ(render(doc, plain, medium).stats.cached_voxels, moved_fresh.stats.cached_voxels);
  EXPECT_EQ(plain.light_cache_reused, 0u);

  doc["model"]["io_gain"] = 2.0;  // I_o only: kept
  EXPECT_TRUE(same(render(doc, cache, medium), fresh(doc)));
  EXPECT_EQ(cache.light_cache_reused, 2u);
  doc["model"]["c2"] = 0.06;  // β: rebuilt
  const shaft::Frame knob = render(doc, cache, medium), knob_fresh = fresh(doc);
  EXPECT_TRUE(same(knob, knob_fresh));
  EXPECT_EQ(knob.stats.cached_voxels, knob_fresh.stats.cached_voxels);
  EXPECT_EQ(cache.light_cache_reused, 2u);

  const shaft::Medium again(scene.volume, true);  // the same file, another Medium: rebuilt
  EXPECT_NE(again.serial(), medium.serial());
  EXPECT_EQ(render(doc, cache, again).stats.cached_voxels, knob_fresh.stats.cached_voxels);
  EXPECT_EQ(cache.light_cache_reused, 2u);
}

}  // namespace
