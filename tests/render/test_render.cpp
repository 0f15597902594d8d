// The render against closed forms: the I_o integral of a point light in uniform dust,
// convergence in the step, determinism across thread counts, and the extremes of
// docs/model.md "Stability at the extremes" (no NaN/Inf ever reaches the image).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>

#include <glm/geometric.hpp>
#include <tbb/global_control.h>

#include "render_fixtures.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// A 32³ box of constant d̄ (voxel 0.1: world [−0.05, 3.15]³), a point light beside it,
// the camera looking at the box from outside, I_s off.
Json analytic_scene(double step) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -4.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 40}, {"resolution", {40, 30}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {1.6, 1.6, 4.0}}, {"intensity", 10.0}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"is_gain", 0.0}}},
          {"render", {{"step", step}, {"spp", 1}}}};
}

// ∫ I / |o + t d − L|² dt over the ray's chord through the box [lo, hi] (|d| = 1):
// with t_c the closest approach and h its distance, (I/h)·[atan((t − t_c)/h)] between the ends.
double io_closed_form(const glm::dvec3& o, const glm::dvec3& d, const glm::dvec3& lo, const glm::dvec3& hi,
                      const glm::dvec3& L, double I) {
  double t0 = 0, t1 = 1e300;
  for (int i = 0; i < 3; ++i) {
    double a = (lo[i] - o[i]) / d[i], b = (hi[i] - o[i]) / d[i];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  if (!(t1 > t0)) return 0;
  const double tc = glm::dot(L - o, d);
  const double h = std::sqrt(std::max(1e-300, glm::dot(L - o, L - o) - tc * tc));
  return I / h * (std::atan((t1 - tc) / h) - std::atan((t0 - tc) / h));
}

// Mean |render − closed form| / mean closed form over the pixels whose ray meets the box.
double analytic_error(const std::string& dir, double step) {
  const shaft::Frame f = render_doc(analytic_scene(step), dir);
  // The box's voxels 0…31 (voxel 0.1) cover [−0.05, 3.15]; the trilinear field's support,
  // where the march samples (any stencil voxel active), reaches half a voxel further.
  const glm::dvec3 o(1.6, -4.0, 1.6), L(1.6, 1.6, 4.0), lo(-0.1), hi(3.2);
  const glm::dvec3 fwd(0, 1, 0), right(1, 0, 0), up(0, 0, 1);
  const double tan_half = std::tan(20.0 * M_PI / 180.0), aspect = 40.0 / 30.0;
  double err = 0, ref = 0;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      // The pinhole model written out independently of render.cpp (pixel centres).
      const double u = (2.0 * (x + 0.5) / f.width - 1) * tan_half * aspect;
      const double v = (1 - 2.0 * (y + 0.5) / f.height) * tan_half;
      const glm::dvec3 d = glm::normalize(fwd + u * right + v * up);
      const double exact = io_closed_form(o, d, lo, hi, L, 10.0);
      const double got = f.io[(size_t(y) * f.width + x) * 3];
      EXPECT_EQ(f.is[(size_t(y) * f.width + x) * 3], 0.f);
      err += std::fabs(got - exact);
      ref += exact;
    }
  EXPECT_GT(ref, 0);
  return err / ref;
}

class RenderAnalytic : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.with_direction = false;  // the I_s term is off: no direction grid is required
    write_grid(dir_ + "/box.vdb", g);
  }
  std::string dir_;
};

TEST_F(RenderAnalytic, PointLightIoMatchesClosedFormAndConverges) {
  // The jittered Riemann sum errs by at most about one step at each end of a chord
  // (≥ 1.5 world units here): Δ = 0.5 voxel = 0.05 gives ≲ 2·0.05/3 ≈ 3% per ray in the
  // worst case, and the mean over rays about half of that. Tolerance 2%.
  const double e_coarse = analytic_error(dir_, 2.0);
  const double e_mid = analytic_error(dir_, 0.5);
  const double e_fine = analytic_error(dir_, 0.125);
  EXPECT_LT(e_mid, 0.02);
  EXPECT_LT(e_fine, 0.006);
  // The error falls with the step: at least 2× per 4× smaller step (first order is 4×).
  EXPECT_LT(e_mid, e_coarse / 2);
  EXPECT_LT(e_fine, e_mid / 2);
  std::printf("analytic I_o error: step 2: %.4f, 0.5: %.4f, 0.125: %.4f\n", e_coarse, e_mid, e_fine);
}

TEST_F(RenderAnalytic, IoDoesNotDependOnDensity) {
  // The paper's I_o carries no d̄: two constant densities give the same I_o.
  const shaft::Frame a = render_doc(analytic_scene(1.0), dir_);
  GridSpec g;
  g.with_direction = false;
  g.density = 0.9f;
  write_grid(dir_ + "/box.vdb", g);
  const shaft::Frame b = render_doc(analytic_scene(1.0), dir_);
  ASSERT_EQ(a.io.size(), b.io.size());
  for (size_t i = 0; i < a.io.size(); ++i) ASSERT_EQ(a.io[i], b.io[i]) << i;
}

TEST_F(RenderAnalytic, CameraLookingAwayIsRefused) {
  Json doc = analytic_scene(1.0);
  doc["camera"]["to"] = {1.6, -10.0, 1.6};
  try {
    render_doc(doc, dir_);
    FAIL() << "expected InputError";
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("sees none of the volume"), std::string::npos) << e.what();
  }
}

// A scene with everything on: spot light, slatted occluder, floor, I_s with 2 neighbours.
Json full_scene(const std::string& shadow) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -3.0, 1.0}}, {"to", {1.6, 1.6, 1.2}}, {"fov", 50}, {"resolution", {48, 32}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {1.6, 1.6, 6.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 25}, {"soft_edge", 5}, {"intensity", 20.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {1.0, -1, 4.0}}, {"max", {1.3, 4, 4.05}}},
                                    {{"type", "box"}, {"min", {1.9, -1, 4.0}}, {"max", {2.2, 4, 4.05}}},
                                    {{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {8, 0, 0}}, {"v", {0, 8, 0}},
                                     {"casts_shadow", false}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"neighbours", 2}}},
          {"render", {{"step", 1.0}, {"spp", 2}, {"shadow", shadow}}}};
}

class RenderFull : public StripedBoxTest {};

TEST_F(RenderFull, BitIdenticalForOneAndTwoThreads) {
  for (const char* mode : {"shadow_map", "exact"}) {
    shaft::Frame a, b;
    {
      tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
      a = render_doc(full_scene(mode), dir_);
    }
    {
      tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
      b = render_doc(full_scene(mode), dir_);
    }
    ASSERT_EQ(a.rgba.size(), b.rgba.size());
    EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float))) << mode;
    EXPECT_EQ(0, std::memcmp(a.io.data(), b.io.data(), a.io.size() * sizeof(float))) << mode;
    EXPECT_EQ(0, std::memcmp(a.is.data(), b.is.data(), a.is.size() * sizeof(float))) << mode;
    EXPECT_EQ(0, std::memcmp(a.steps.data(), b.steps.data(), a.steps.size() * sizeof(float))) << mode;
    EXPECT_GT(a.stats.shadow_queries + (std::string(mode) == "exact" ? 0 : 1), 0u);
    double sum = 0;
    for (float v : a.is) sum += v;
    EXPECT_GT(sum, 0) << "the I_s term contributed nothing";
    EXPECT_TRUE(all_finite(a));
  }
}

// render_bands() against render(): the bands, put together, are the frame bit for bit, for
// both models, the whole frame and a region, tiles narrower than a band's 16 (bands of
// several tile rows) and 1 or 2 threads; they come in order, each the rows after the last.
TEST_F(RenderFull, BandsPutTogetherAreTheFrame) {
  for (const char* model : {"shaft", "physical"})
    for (int tile : {2, 4})
      for (int threads : {1, 2})
        for (bool in_region : {false, true}) {
          SCOPED_TRACE(std::string(model) + " tile " + std::to_string(tile) + " threads " + std::to_string(threads) +
                       (in_region ? " region" : ""));
          tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
          Json doc = full_scene("shadow_map");
          doc["model"]["name"] = model;
          doc["render"]["tile_size"] = tile;
          const shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
          const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model), false);
          const shaft::Geometry geometry(scene.geometry);
          const std::optional<shaft::PixelRegion> region =
              in_region ? std::optional<shaft::PixelRegion>(shaft::PixelRegion{5, 3, 41, 30}) : std::nullopt;
          const shaft::Frame whole = shaft::render(scene, medium, geometry, shaft::null_progress(), region);
          shaft::Frame joined = whole;  // the same shape, every layer overwritten by the bands
          for (auto* v : {&joined.rgba, &joined.io, &joined.is, &joined.depth, &joined.steps})
            std::fill(v->begin(), v->end(), -1.f);
          int next = whole.y0, bands = 0;
          const shaft::RenderStats st = shaft::render_bands(
              scene, medium, geometry, shaft::null_progress(), region, nullptr, [&](const shaft::Frame& b) {
                ASSERT_EQ(b.y0, next);
                ASSERT_EQ(b.x0, whole.x0);
                ASSERT_EQ(b.width, whole.width);
                ASSERT_LE(b.height, shaft::band_rows(scene, region));
                const size_t at = size_t(b.y0 - whole.y0) * size_t(whole.width), n = size_t(b.width) * b.height;
                std::copy(b.rgba.begin(), b.rgba.end(), joined.rgba.begin() + std::ptrdiff_t(at * 4));
                std::copy(b.io.begin(), b.io.end(), joined.io.begin() + std::ptrdiff_t(at * 3));
                std::copy(b.is.begin(), b.is.end(), joined.is.begin() + std::ptrdiff_t(at * 3));
                std::copy(b.depth.begin(), b.depth.begin() + std::ptrdiff_t(n), joined.depth.begin() + std::ptrdiff_t(at));
                std::copy(b.steps.begin(), b.steps.begin() + std::ptrdiff_t(n), joined.steps.begin() + std::ptrdiff_t(at));
                next += b.height;
                ++bands;
              });
          EXPECT_EQ(next, whole.y0 + whole.height);
          EXPECT_GT(bands, 1);
          EXPECT_EQ(0, std::memcmp(whole.rgba.data(), joined.rgba.data(), whole.rgba.size() * sizeof(float)));
          EXPECT_EQ(0, std::memcmp(whole.io.data(), joined.io.data(), whole.io.size() * sizeof(float)));
          EXPECT_EQ(0, std::memcmp(whole.is.data(), joined.is.data(), whole.is.size() * sizeof(float)));
          EXPECT_EQ(0, std::memcmp(whole.depth.data(), joined.depth.data(), whole.depth.size() * sizeof(float)));
          EXPECT_EQ(0, std::memcmp(whole.steps.data(), joined.steps.data(), whole.steps.size() * sizeof(float)));
          EXPECT_EQ(st.pixels, whole.stats.pixels);
          EXPECT_EQ(st.steps, whole.stats.steps);
          EXPECT_EQ(st.camera_rays, whole.stats.camera_rays);
          EXPECT_EQ(st.shadow.size(), whole.stats.shadow.size());  // their text holds build times
        }
}

TEST_F(RenderFull, SkippingProvablyDarkSamplesChangesNoPixel) {
  // The max-filtered shadow map only skips samples whose I_o and every I_s are exactly 0.
  for (const char* light : {"spot", "point", "directional"}) {
    Json doc = full_scene("shadow_map");
    // A wide occluder whose shadow holds balls of the neighbour reach (k_c = 2: 0.3 world
    // units; the perspective maps' footprint grows as the ball nears the light).
    doc["geometry"].push_back({{"type", "box"}, {"min", {-3, -3, 3.5}}, {"max", {1.4, 6, 3.6}}});
    doc["model"]["k_c"] = 2.0;
    if (std::string(light) == "point") doc["lights"][0] = {{"type", "point"}, {"position", {1.6, 1.6, 6.0}}, {"intensity", 20.0}};
    if (std::string(light) == "directional")
      doc["lights"][0] = {{"type", "directional"}, {"direction", {0.1, 0.0, -1.0}}, {"intensity", 1.0}};
    doc["render"]["skip_dark"] = false;
    const shaft::Frame a = render_doc(doc, dir_);
    doc["render"]["skip_dark"] = true;
    const shaft::Frame b = render_doc(doc, dir_);
    EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float))) << light;
    EXPECT_EQ(0, std::memcmp(a.io.data(), b.io.data(), a.io.size() * sizeof(float))) << light;
    EXPECT_EQ(0, std::memcmp(a.is.data(), b.is.data(), a.is.size() * sizeof(float))) << light;
    // steps counts the samples evaluated: the dark ones are skipped before their lookups.
    EXPECT_LT(b.stats.steps, a.stats.steps) << light << ": nothing was skipped";
    EXPECT_LT(b.stats.neighbours, a.stats.neighbours) << light << ": nothing was skipped";
  }
}

TEST_F(RenderFull, MarchesOnlyWhereTheLightReaches) {
  // A narrow spot reaches a thin cone of the box: the march is clipped to it (dilated by
  // the neighbour reach), so far fewer samples are taken than for a point light at the same
  // place, while the light inside the cone is the same.
  Json doc = full_scene("none");
  doc["geometry"] = Json::array();
  doc["lights"][0]["cone_angle"] = 5;
  doc["lights"][0]["soft_edge"] = 0;
  doc["model"]["k_c"] = 1.0;  // reach 0.2: the dilated cone is ≈ 0.7 wide where it meets the box
  const shaft::Frame spot = render_doc(doc, dir_);
  doc["lights"][0] = {{"type", "point"}, {"position", {1.6, 1.6, 6.0}}, {"intensity", 20.0}};
  const shaft::Frame point = render_doc(doc, dir_);
  EXPECT_LT(spot.stats.steps * 2, point.stats.steps);
  // The pixel through the cone's axis sees the same I_o (inside the cone the profile is 1).
  const size_t centre = size_t(spot.height / 2) * spot.width + spot.width / 2;
  EXPECT_GT(spot.io[centre * 3], 0.f);
  EXPECT_LE(spot.io[centre * 3], point.io[centre * 3]);
}

TEST_F(RenderFull, NoShadowWorkWithoutCasters) {
  Json doc = full_scene("exact");
  doc["geometry"] = Json::array({doc["geometry"][2]});  // only the floor, which casts no shadow
  const shaft::Frame f = render_doc(doc, dir_);
  EXPECT_EQ(f.stats.shadow_queries, 0u);
  EXPECT_GT(f.stats.surface_hits, 0u);
}

// The extremes: each variant must render finite values everywhere.
TEST(RenderExtremes, NoNanOrInfAnywhere) {
  const std::string dir = test_dir();
  struct Case {
    const char* name;
    double voxel;
    float dbar;
    std::function<void(Json&, double)> edit;
  };
  const std::vector<Case> cases = {
      {"camera inside the volume", 0.1, 0.5, [](Json& j, double) { j["camera"]["from"] = {1.6, 1.0, 1.6}; }},
      {"light inside the dust", 0.1, 0.5,
       [](Json& j, double) {
         j["lights"][0] = {{"type", "point"}, {"position", {1.6, 1.6, 1.6}}, {"intensity", 1e6}};
       }},
      {"light exactly on a voxel centre", 0.1, 0.5,
       [](Json& j, double) { j["lights"][0] = {{"type", "point"}, {"position", {1.6, 1.6, 1.6}}}; }},
      {"dbar 0", 0.1, 0.0, [](Json&, double) {}},
      {"dbar 1", 0.1, 1.0, [](Json&, double) {}},
      {"dbar 1 sun05 T_sp", 0.1, 1.0, [](Json& j, double) { j["model"]["t_sp"] = "sun05"; }},
      {"dbar 0.001 sun05 T_sp", 0.1, 0.001, [](Json& j, double) { j["model"]["t_sp"] = "sun05"; }},
      {"grazing ray along a face", 0.1, 0.5,
       [](Json& j, double) {
         j["camera"]["from"] = {-0.05, -3.0, -0.05};
         j["camera"]["to"] = {-0.05, 3.0, -0.05};
       }},
      {"axis-parallel rays", 0.1, 0.5,
       [](Json& j, double) {
         j["camera"]["from"] = {1.6, -3.0, 1.6};
         j["camera"]["to"] = {1.6, 0.0, 1.6};
         j["camera"]["fov"] = 0.01;
       }},
      {"tiny intensity", 0.1, 0.5, [](Json& j, double) { j["lights"][0]["intensity"] = 1e-6; }},
      {"voxel 1e-4", 1e-4, 0.5, [](Json&, double) {}},
      {"voxel 1e4", 1e4, 0.5, [](Json&, double) {}},
  };
  for (const auto& c : cases) {
    GridSpec g;
    g.voxel_size = c.voxel;
    g.hi = openvdb::Coord(15);
    g.density = c.dbar;
    write_grid(dir + "/box.vdb", g);
    const double s = c.voxel / 0.1 * 0.5;  // the scene is built for voxel 0.1 and 16³ voxels; scale it
    Json doc = full_scene("shadow_map");
    doc["camera"]["resolution"] = {24, 16};
    doc["render"]["spp"] = 1;
    c.edit(doc, s);
    // Scale every position with the voxel size so the scene keeps its shape.
    auto scale = [&](Json& v) {
      for (auto& e : v) e = e.get<double>() * s;
    };
    scale(doc["camera"]["from"]);
    scale(doc["camera"]["to"]);
    if (doc["lights"][0].contains("position")) scale(doc["lights"][0]["position"]);
    for (auto& geo : doc["geometry"])
      for (const char* k : {"min", "max", "corner", "u", "v"})
        if (geo.contains(k)) scale(geo[k]);
    SCOPED_TRACE(c.name);
    const shaft::Frame f = render_doc(doc, dir);
    EXPECT_TRUE(all_finite(f)) << c.name;
    double sum = 0;
    for (float v : f.rgba) sum += v;
    EXPECT_GT(sum, 0) << c.name << ": black frame";
  }
}

}  // namespace
