// The renderer at the extremes of docs/model.md "Stability at the extremes", as a matrix: light
// intensities 1e-6 and 1e6, march steps 0.05 to 50 voxels, grids baked at σ = 1e-6 and 1e3,
// T_sp clamped to ≈ 0 and ≈ ∞ (both T_sp forms), θ_s = 0, π/2 and π, rays along the grid
// axes and on voxel faces. Every case: no NaN or Inf in any channel, no negative value,
// I_o under its closed-form bound, and some light in the frame. Then the monotone laws
// the model implies: radiance is linear in the light's intensity; I_o does not depend on
// d̄; the I_s term is monotone in d̄, in a direction that depends on the T_sp form.
// Every render is tiny (32 × 24, 16³ voxels) so the matrix stays fast, also under ASan.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>

#include <glm/geometric.hpp>

#include "render_fixtures.h"
#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// 16³ voxels of 0.1: world [−0.05, 1.55]³. A narrow spot from above (its shaft, ≈ 1.1 wide
// at mid-height, is narrower than the box, so the frame holds both shaft edges), seen from
// the side; no geometry, I_s on with one neighbour.
Json base_scene() {
  return {{"version", 1},
          {"camera", {{"from", {0.75, -3.0, 0.75}}, {"to", {0.75, 0.75, 0.75}}, {"fov", 40}, {"resolution", {32, 24}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {0.75, 0.75, 4.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 10}, {"soft_edge", 2}, {"intensity", 10.0}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"render", {{"step", 1.0}, {"spp", 1}, {"shadow", "none"}}}};
}

enum class Grid { kUniform, kDirUp, kDirDown, kDirSide, kBakedSigmaTiny, kBakedSigmaHuge };

struct Case {
  const char* name;
  Grid grid;
  std::function<void(Json&)> edit;
};

std::ostream& operator<<(std::ostream& os, const Case& c) { return os << c.name; }

// The .vdb of a case: hand-built (uniform d̄ = 0.5, hashed or constant directions) or baked
// by the library from a recipe over the same box.
void write_case_grid(const std::string& path, Grid grid) {
  if (grid == Grid::kBakedSigmaTiny || grid == Grid::kBakedSigmaHuge) {
    const std::string sigma = grid == Grid::kBakedSigmaTiny ? "1e-6" : "1e3";
    const shaft::Recipe r = shaft::parse_recipe(
        Json::parse(R"({"domain": {"min": [0, 0, 0], "max": [1.5, 1.5, 1.5], "voxel_size": 0.1},
                        "density": {"sigma": )" + sigma + "}}"),
        path + ".recipe.json");
    shaft::write_baked(r, shaft::bake(r), path);
    return;
  }
  GridSpec g;
  g.hi = openvdb::Coord(15);
  const openvdb::Vec3s constant = grid == Grid::kDirUp ? openvdb::Vec3s(0, 0, 1)
                                  : grid == Grid::kDirDown ? openvdb::Vec3s(0, 0, -1)
                                                           : openvdb::Vec3s(1, 0, 0);
  if (grid != Grid::kUniform) g.direction_field = [constant](const openvdb::Coord&) { return constant; };
  write_grid(path, g);
}

// θ_s is the angle between the particle's normal n = −dir and the direction to the light.
// A directional light straight down has to_light = +z everywhere: dir = −z gives θ_s = 0,
// dir = +x gives π/2, dir = +z gives π.
void light_from_above(Json& j) {
  j["lights"][0] = {{"type", "directional"}, {"direction", {0, 0, -1}}, {"intensity", 2.0}};
}

const Case kCases[] = {
    {"intensity 1e-6", Grid::kUniform, [](Json& j) { j["lights"][0]["intensity"] = 1e-6; }},
    {"intensity 1e6", Grid::kUniform, [](Json& j) { j["lights"][0]["intensity"] = 1e6; }},
    {"point light 1e6 inside the dust", Grid::kUniform,
     [](Json& j) { j["lights"][0] = {{"type", "point"}, {"position", {0.75, 0.75, 0.75}}, {"intensity", 1e6}}; }},
    {"step 0.05 voxels", Grid::kUniform, [](Json& j) { j["render"]["step"] = 0.05; }},
    {"step 50 voxels", Grid::kUniform, [](Json& j) { j["render"]["step"] = 50.0; }},
    {"step 50 voxels trilinear", Grid::kUniform,
     [](Json& j) {
       j["render"]["step"] = 50.0;
       j["render"]["density_filter"] = "trilinear";
     }},
    {"baked sigma 1e-6", Grid::kBakedSigmaTiny, [](Json&) {}},
    {"baked sigma 1e3", Grid::kBakedSigmaHuge, [](Json&) {}},
    {"T_sp -> 0 (paper form)", Grid::kUniform,
     [](Json& j) { j["model"] = {{"t_sp_min", 1e-9}, {"t_sp_max", 1e-9}}; }},
    {"T_sp -> inf (paper form)", Grid::kUniform,
     [](Json& j) { j["model"] = {{"t_sp_min", 1e9}, {"t_sp_max", 1e9}}; }},
    {"T_sp -> 0 (sun05 form)", Grid::kUniform,
     [](Json& j) { j["model"] = {{"t_sp", "sun05"}, {"t_sp_min", 1e-9}, {"t_sp_max", 1e-9}}; }},
    {"T_sp -> inf (sun05 form)", Grid::kUniform,
     [](Json& j) { j["model"] = {{"t_sp", "sun05"}, {"t_sp_min", 1e9}, {"t_sp_max", 1e9}}; }},
    {"T_sp unclamped range, exact sun05", Grid::kUniform,
     [](Json& j) {
       j["model"] = {{"t_sp_min", 1e-6}, {"t_sp_max", 1e6}};
       j["render"]["sun05"] = "exact";
       j["camera"]["resolution"] = {8, 6};  // the exact G0 costs ~1 ms per particle
     }},
    {"theta_s = 0", Grid::kDirDown, light_from_above},
    {"theta_s = pi/2", Grid::kDirSide, light_from_above},
    {"theta_s = pi", Grid::kDirUp, light_from_above},
    {"theta_s = 0, exact sun05", Grid::kDirDown,
     [](Json& j) {
       light_from_above(j);
       j["render"]["sun05"] = "exact";
       j["camera"]["resolution"] = {8, 6};
     }},
    {"rays along +y on voxel faces", Grid::kUniform,
     [](Json& j) {
       j["camera"] = {{"from", {0.75, -3.0, 0.75}}, {"to", {0.75, 0.0, 0.75}}, {"fov", 0.01}, {"resolution", {32, 24}}};
     }},
    {"rays along -z through voxel centres", Grid::kUniform,
     [](Json& j) {
       j["camera"] = {{"from", {0.7, 0.7, 3.0}}, {"to", {0.7, 0.7, 0.0}}, {"up", {0, 1, 0}}, {"fov", 0.01},
                      {"resolution", {32, 24}}};
     }},
    {"rays along +x grazing the box face", Grid::kUniform,
     [](Json& j) {
       j["camera"] = {{"from", {-3.0, 0.75, 1.55}}, {"to", {0.0, 0.75, 1.55}}, {"fov", 0.01}, {"resolution", {32, 24}}};
     }},
};

// I_o of one pixel is Σ I·profile/r² Δ over its samples (the profile and visibility ≤ 1).
// A chord of length L holds at most L/Δ + 1 lattice points, so Σ Δ ≤ L + Δ with L at most
// the box's diagonal: I_o ≤ (power / r_min²)(L + Δ), or E (L + Δ) for a directional light
// of irradiance E. (A 50-voxel step is longer than the chord: one sample weighs 5 units.)
double io_bound(const shaft::Scene& s) {
  const glm::dvec3 lo(-0.05), hi(1.55);
  const double chord = glm::length(hi - lo) + s.render.step_voxels * 0.1;
  double bound = 0;
  for (const auto& l : s.lights) {
    if (l.type == shaft::LightType::kDirectional) {
      bound += l.intensity * chord;
      continue;
    }
    const glm::dvec3 nearest = glm::clamp(l.position, lo, hi);
    const double r = std::max(glm::length(l.position - nearest), 0.05);  // r_min: half a voxel
    bound += l.intensity / (r * r) * chord;
  }
  return bound * s.model.io_gain * std::max({s.lights[0].color.x, s.lights[0].color.y, s.lights[0].color.z});
}

class RenderExtremesMatrix : public ::testing::TestWithParam<Case> {};

TEST_P(RenderExtremesMatrix, FiniteNonNegativeAndBounded) {
  const Case& c = GetParam();
  const std::string dir = test_dir();
  write_case_grid(dir + "/box.vdb", c.grid);
  Json doc = base_scene();
  c.edit(doc);
  shaft::Scene scene;
  const shaft::Frame f = render_doc(doc, dir, &scene);
  ASSERT_TRUE(all_finite(f)) << c.name;
  const double bound = io_bound(scene);
  double io_max = 0, is_sum = 0, sum = 0;
  for (size_t i = 0; i < f.io.size(); ++i) {
    ASSERT_GE(f.io[i], 0.f) << i;
    ASSERT_GE(f.is[i], 0.f) << i;
    io_max = std::max(io_max, double(f.io[i]));
    is_sum += f.is[i];
  }
  for (float v : f.rgba) {
    ASSERT_GE(v, 0.f);
    sum += v;
  }
  EXPECT_LE(io_max, bound * (1 + 1e-6)) << c.name;
  EXPECT_GT(sum, 0) << c.name << ": black frame";
  std::printf("%-36s I_o max %.3g (bound %.3g), sum I_s %.3g\n", c.name, io_max, bound, is_sum);
}

INSTANTIATE_TEST_SUITE_P(Cases, RenderExtremesMatrix, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           std::string n;
                           for (const char* p = info.param.name; *p; ++p)
                             n += std::isalnum(static_cast<unsigned char>(*p)) ? *p : '_';
                           return n;
                         });

double channel_sum(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += x;
  return s;
}

// Every term of the model is linear in the light's power: twice the intensity, twice every
// channel (exactly: a factor of 2 is exact in binary floating point).
TEST(RenderMonotone, RadianceIsLinearInIntensity) {
  const std::string dir = test_dir();
  write_case_grid(dir + "/box.vdb", Grid::kUniform);
  for (const double intensity : {1e-6, 1.0, 1e6}) {
    Json doc = base_scene();
    doc["lights"][0]["intensity"] = intensity;
    const shaft::Frame a = render_doc(doc, dir);
    doc["lights"][0]["intensity"] = 2 * intensity;
    const shaft::Frame b = render_doc(doc, dir);
    ASSERT_GT(channel_sum(a.io), 0);
    ASSERT_GT(channel_sum(a.is), 0);
    for (size_t i = 0; i < a.io.size(); ++i) {
      ASSERT_NEAR(b.io[i], 2 * a.io[i], 1e-6 * std::fabs(2 * a.io[i])) << intensity << " io " << i;
      ASSERT_NEAR(b.is[i], 2 * a.is[i], 1e-6 * std::fabs(2 * a.is[i])) << intensity << " is " << i;
    }
  }
}

// d̄ (docs/model.md: Φ((ln x − μ)/σ), high where dust is dense) against the light: I_o, the
// light reaching the sample, carries no d̄ (paper Eq. 1), so it is bit-identical; the
// neighbour-particle term I_s and the lit region change monotonically with d̄.
void density_sweep(const std::string& t_sp, std::vector<double>& is_sums, std::vector<int>& lit) {
  const std::string dir = test_dir();
  std::vector<float> io_first;
  for (const float dbar : {0.05f, 0.2f, 0.5f, 0.8f, 0.95f}) {
    GridSpec g;
    g.hi = openvdb::Coord(15);
    g.density = dbar;
    write_grid(dir + "/box.vdb", g);
    Json doc = base_scene();
    doc["model"] = {{"t_sp", t_sp}};
    const shaft::Frame f = render_doc(doc, dir);
    ASSERT_TRUE(all_finite(f));
    if (io_first.empty()) io_first = f.io;
    for (size_t i = 0; i < f.io.size(); ++i) ASSERT_EQ(f.io[i], io_first[i]) << "d̄ " << dbar << " pixel " << i;
    is_sums.push_back(channel_sum(f.is));
    // The lit region: pixels whose beauty exceeds 1% of the brightest.
    const float peak = *std::max_element(f.rgba.begin(), f.rgba.end());
    int n = 0;
    for (size_t p = 0; p < f.rgba.size() / 4; ++p) n += f.rgba[p * 4] > 0.01f * peak;
    lit.push_back(n);
    std::printf("t_sp %s, d̄ %.2f: sum I_s %.4g, lit pixels %d\n", t_sp.c_str(), double(dbar), is_sums.back(), n);
  }
}

// The paper's T_sp = d̄ / |C_i − R_i| with |C_i − R_i| = k_c (1 − d̄) grows without bound as
// d̄ → 1, and e^(−T_sp) darkens the neighbour: under this form denser dust gives LESS I_s
// and a narrower lit region, the opposite of what the paper's §7 says of Fig. 5 ("dense
// particles ... amplifying the volume of the bright space"). Measured, not wished: if the
// model changes, this test says so.
TEST(RenderMonotone, DenserDustDimmerNeighboursUnderPaperTsp) {
  std::vector<double> is_sums;
  std::vector<int> lit;
  density_sweep("paper", is_sums, lit);
  for (size_t k = 1; k < is_sums.size(); ++k) {
    EXPECT_LT(is_sums[k], is_sums[k - 1]) << "step " << k;
    EXPECT_LE(lit[k], lit[k - 1]) << "step " << k;
  }
}

// Sun's physical T_sp = β D_sp falls as d̄ rises (β = ((1 − d̄) + c1) c2, Eq. 5) while the
// Eq. 1 weight rises: denser dust gives MORE I_s, as Fig. 5 describes. The lit region's
// pixel count is not monotone here (158, 158, 173, 163, 158 over the sweep), so only the
// I_s sum is asserted.
TEST(RenderMonotone, DenserDustBrighterNeighboursUnderSun05Tsp) {
  std::vector<double> is_sums;
  std::vector<int> lit;
  density_sweep("sun05", is_sums, lit);
  for (size_t k = 1; k < is_sums.size(); ++k) EXPECT_GT(is_sums[k], is_sums[k - 1]) << "step " << k;
}

}  // namespace
