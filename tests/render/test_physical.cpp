// The physical reference model (docs/model.md "Rendering: the physical reference";
// docs/physical.md): single scattering against closed forms on homogeneous boxes, exact
// transmittance, the Henyey–Greenstein phase, and the light volume against marching.
#include <gtest/gtest.h>

#include <cmath>

#include <glm/geometric.hpp>

#include "render_fixtures.h"
#include "shaft/core/math.h"
#include "shaft/render/physical_model.h"
#include "shaft/render/light_volume.h"
#include "shaft/render/lights.h"
#include "shaft/render/visibility.h"

namespace {

using shaft::Json;
using namespace shaft_test;

using shaft::kPi;

TEST(Physical, HenyeyGreensteinIntegratesToOne) {
  // 2π ∫_{−1}^{1} p(μ) dμ by composite Simpson on a fine grid (an independent quadrature;
  // p is smooth for |g| ≤ 0.9, error ≪ 1e-6 at 20000 intervals).
  for (double g : {-0.9, -0.5, 0.0, 0.3, 0.7, 0.9}) {
    const int n = 20000;
    double sum = 0;
    for (int i = 0; i <= n; ++i) {
      const double mu = -1 + 2.0 * i / n;
      const double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
      sum += w * shaft::PhysicalIntegrator::hg_phase(g, mu);
    }
    EXPECT_NEAR(2 * kPi * sum * (2.0 / n) / 3.0, 1.0, 1e-6) << "g = " << g;
  }
  // g = 0 is isotropic: 1/4π in every direction.
  for (double mu : {-1.0, -0.3, 0.0, 0.6, 1.0}) EXPECT_DOUBLE_EQ(shaft::PhysicalIntegrator::hg_phase(0.0, mu), 1 / (4 * kPi));
  // g > 0 scatters forward: cos θ = +1 (light continuing toward the viewer) is the peak.
  EXPECT_GT(shaft::PhysicalIntegrator::hg_phase(0.6, 1.0), shaft::PhysicalIntegrator::hg_phase(0.6, -1.0));
}

// A homogeneous 32³ box of d̄ = 0.5 (voxel 0.1: world [−0.05, 3.15]³) under a directional
// light straight down; σ_t = (density_scale + absorption)·d̄.
Json physical_scene(const Json& camera, const std::string& transmittance, double cell) {
  return {{"version", 1},
          {"camera", camera},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {0, 0, -1}}, {"intensity", 2.0}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"name", "physical"}, {"density_scale", 0.6}, {"absorption", 0.2}}},
          {"render", {{"step", 0.25}, {"transmittance", transmittance}, {"light_volume_cell", cell},
                      {"density_filter", "nearest"}, {"min_transmittance", 0.0}}}};
}

class PhysicalBox : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.with_direction = false;  // the physical model needs none
    write_grid(dir_ + "/box.vdb", g);
  }
  std::string dir_;
  const double sigma_s = 0.6 * 0.5, sigma_t = 0.8 * 0.5, E = 2.0, z_top = 3.15;
};

// Camera inside the box, looking along +y at height z0: the middle row (odd height) is
// exactly horizontal, so along it the light's transmittance is the constant e^{−σ_t (z_top − z0)}
// and the view ray integrates e^{−σ_t s} exactly, segment by segment:
//   L = σ_s/(4π) · E · e^{−σ_t (z_top − z0)} · (1 − e^{−σ_t ℓ}) / σ_t,
// ℓ the distance to a wall inside the box (y = 3) along the ray. The light volume's nodes fall
// on the box's top face, so it is exact too; a marched shadow ray is exact only when its
// segments tile the path to the top face, else off by at most σ_t·h/2 in optical depth.
TEST_F(PhysicalBox, SingleScatteringMatchesClosedFormInside) {
  const double z0 = 1.6, cell = 0.5, h = cell * 0.1;
  const Json cam = {{"from", {1.6, 0.4, z0}}, {"to", {1.6, 2.0, z0}}, {"fov", 30}, {"resolution", {9, 5}}};
  for (const std::string mode : {"volume", "march"}) {
    Json doc = physical_scene(cam, mode, cell);
    doc["geometry"] = Json::array({{{"type", "quad"}, {"corner", {-1, 3.0, -1}}, {"u", {5, 0, 0}}, {"v", {0, 0, 5}}}});
    const shaft::Frame f = render_doc(doc, dir_);
    ASSERT_TRUE(all_finite(f));
    const double tan_half = std::tan(15 * kPi / 180), aspect = 9.0 / 5.0;
    for (int x = 0; x < 9; ++x) {
      // The pixel centre's ray (the documented pinhole: vertical fov, centre of the pixel).
      const double u = (2.0 * (x + 0.5) / 9 - 1.0) * tan_half * aspect;
      const glm::dvec3 d = glm::normalize(glm::dvec3(u, 1.0, 0.0));
      const double ell = (3.0 - 0.4) / d.y;  // to the wall y = 3
      const double expect = sigma_s / (4 * kPi) * E * std::exp(-sigma_t * (z_top - z0)) *
                            (-std::expm1(-sigma_t * ell)) / sigma_t;
      const double got = f.io[(size_t(2) * 9 + x) * 3];
      const double tol = mode == "volume" ? 2e-5 : std::expm1(sigma_t * h / 2) + 1e-5;
      EXPECT_NEAR(got, expect, tol * expect) << mode << " x=" << x;
    }
  }
}

// model.units radiometric: the paper model's I_o is single scattering without extinction,
// σ_s/(4π)·E per unit length with σ_s = density_scale·d̄, so along the horizontal middle row
// of the inside view L = σ_s E ℓ/(4π) exactly (the lattice sum of a constant integrand is
// exact up to the straddling end sample, < one step of ℓ); in paper units it is io_gain·E·ℓ.
// I_s is scaled by the local σ_s(d̄)/(4π) = density_scale·d̄/(4π), per channel, whatever
// io_reference is (here 0.2, so that a factor d̄/io_reference left out would show).
TEST(PaperUnits, RadiometricIoIsThinSingleScattering) {
  const std::string dir = test_dir();
  write_grid(dir + "/box.vdb", GridSpec{});
  const double z0 = 1.6, E = 2.0, d = 0.5, step = 0.25 * 0.1;
  const glm::dvec3 ds(0.6, 0.3, 1.2);
  const Json cam = {{"from", {1.6, 0.4, z0}}, {"to", {1.6, 2.0, z0}}, {"fov", 30}, {"resolution", {9, 5}}};
  auto doc = [&](const std::string& units, double is_gain) {
    return Json{{"version", 1}, {"camera", cam},
                {"lights", Json::array({{{"type", "directional"}, {"direction", {0, 0, -1}}, {"intensity", E}}})},
                {"volume", {{"path", "box.vdb"}}},
                {"geometry", Json::array({{{"type", "quad"}, {"corner", {-1, 3.0, -1}}, {"u", {5, 0, 0}}, {"v", {0, 0, 5}},
                                           {"casts_shadow", false}}})},
                {"model", {{"units", units}, {"is_gain", is_gain}, {"density_scale", {ds.x, ds.y, ds.z}},
                           {"io_reference", 0.2}}},
                {"render", {{"step", 0.25}, {"spp", 1}, {"density_filter", "nearest"}, {"light_cache", "off"}}}};
  };
  const shaft::Frame radio = render_doc(doc("radiometric", 0.0), dir);
  const shaft::Frame paper = render_doc(doc("paper", 0.0), dir);
  const double tan_half = std::tan(15 * kPi / 180), aspect = 9.0 / 5.0;
  for (int x = 0; x < 9; ++x) {
    const double u = (2.0 * (x + 0.5) / 9 - 1.0) * tan_half * aspect;
    const double ell = (3.0 - 0.4) / glm::normalize(glm::dvec3(u, 1.0, 0.0)).y;
    for (int c = 0; c < 3; ++c) {
      const size_t i = (size_t(2) * 9 + x) * 3 + c;
      const double expect = ds[c] * d / (4 * kPi) * E * ell;
      EXPECT_NEAR(radio.io[i], expect, expect * step / ell + 1e-6) << "x=" << x << " c=" << c;
      EXPECT_NEAR(paper.io[i], E * ell, E * step + 1e-5) << "x=" << x << " c=" << c;
    }
  }
  // I_s: the same neighbour term, scaled per channel.
  const shaft::Frame radio_s = render_doc(doc("radiometric", 1.0), dir);
  const shaft::Frame paper_s = render_doc(doc("paper", 1.0), dir);
  double checked = 0;
  for (size_t i = 0; i < paper_s.is.size(); ++i) {
    const double k = ds[i % 3] * d / (4 * kPi);
    EXPECT_NEAR(radio_s.is[i], paper_s.is[i] * k, 1e-5 * paper_s.is[i] * k + 1e-12) << i;
    checked += paper_s.is[i] > 0;
  }
  EXPECT_GT(checked, paper_s.is.size() / 2);
}

// Camera outside, a perspective view over the whole box: the closed form per pixel ray
// (entry s_in, exit s_out, height z(s) = o_z + s·d_z):
//   L = σ_s E/(4π) · e^{−σ_t (z_top − o_z − s_in)} · [e^{−k s_in} − e^{−k s_out}] / k,  k = σ_t (1 − d_z)
// Both transmittance modes converge to it as the step and cell shrink.
TEST_F(PhysicalBox, SingleScatteringConvergesToClosedFormOutside) {
  const glm::dvec3 from(1.6, -4.0, 2.6), to(1.6, 1.6, 1.6);
  const int W = 24, H = 16;
  const double fov = 40;
  const Json cam = {{"from", {from.x, from.y, from.z}}, {"to", {to.x, to.y, to.z}}, {"fov", fov}, {"resolution", {W, H}}};
  const glm::dvec3 fwd = glm::normalize(to - from), right = glm::normalize(glm::cross(fwd, glm::dvec3(0, 0, 1))),
                   up = glm::cross(right, fwd);
  const double tan_half = std::tan(fov * kPi / 360), aspect = double(W) / H;
  const glm::dvec3 lo(-0.05), hi(3.15);
  auto closed_form = [&](int x, int y) {
    const glm::dvec3 d = glm::normalize(fwd + (2.0 * (x + 0.5) / W - 1.0) * tan_half * aspect * right +
                                        (1.0 - 2.0 * (y + 0.5) / H) * tan_half * up);
    double s_in = 0, s_out = 1e300;
    for (int i = 0; i < 3; ++i) {
      double a = (lo[i] - from[i]) / d[i], b = (hi[i] - from[i]) / d[i];
      if (a > b) std::swap(a, b);
      s_in = std::max(s_in, a), s_out = std::min(s_out, b);
    }
    if (!(s_out > s_in)) return 0.0;
    const double k = sigma_t * (1 - d.z);
    return sigma_s * E / (4 * kPi) * std::exp(-sigma_t * (z_top - from.z - s_in)) *
           (std::exp(-k * s_in) - std::exp(-k * s_out)) / k;
  };
  for (const std::string mode : {"volume", "march"}) {
    double prev = 1e9;
    for (double step : {1.0, 0.5, 0.25}) {
      Json doc = physical_scene(cam, mode, step);
      doc["render"]["step"] = step;
      doc["render"]["spp"] = 1;  // one ray through each pixel centre, as the closed form
      const shaft::Frame f = render_doc(doc, dir_);
      ASSERT_TRUE(all_finite(f));
      double num = 0, den = 0;
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          const double e = closed_form(x, y), g = f.io[(size_t(y) * W + x) * 3];
          num += (g - e) * (g - e), den += e * e;
        }
      const double rel = std::sqrt(num / den);
      std::printf("[ physical ] %s, step = cell = %g voxels: relative RMSE %.4g vs the closed form\n", mode.c_str(),
                  step, rel);
      EXPECT_LT(rel, prev) << mode << " step " << step;
      prev = rel;
      // What is left comes from rays grazing the box's side faces: the view ray's straddling
      // segment (both modes, O(step)) and, for the light volume, τ interpolated across a side
      // face parallel to the light (one cell wide). Measured 0.013 (volume), 0.0049 (march).
      if (step == 0.25) {
        EXPECT_LT(rel, mode == "volume" ? 0.02 : 0.01) << mode;
      }
    }
  }
}

// The view ray's transmittance is exactly exp(−τ) for a homogeneous medium: camera inside the
// box, a surface inside it at distance D → T = e^{−σ_t D} to rounding, for any step and jitter.
TEST_F(PhysicalBox, TransmittanceIsExactExponential) {
  const Json doc = physical_scene({{"from", {1.6, 0.4, 1.6}}, {"to", {1.6, 2.0, 1.6}}}, "march", 1.0);
  const shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  const shaft::Medium medium(scene.volume, false);
  shaft::LightModel light(scene.lights[0], 0.05);
  const shaft::Geometry none(std::vector<shaft::GeometryItem>{});
  auto vis = shaft::make_visibility(none, light, {}, shaft::null_progress());
  for (double step : {0.3, 1.0, 7.0}) {
    shaft::RenderParams rp = scene.render;
    rp.step_voxels = step;
    const shaft::PhysicalIntegrator integ(scene.model, rp, medium, {{&light, vis.get()}});
    auto st = integ.make_state();
    for (double jitter : {0.0, 0.37, 0.5, 0.93}) {
      for (double D : {0.01, 0.8, 2.5}) {
        shaft::RayResult r;
        integ.march(st, {1.6, 0.4, 1.6}, {0, 1, 0}, D, jitter, r);
        EXPECT_NEAR(r.transmittance.x, std::exp(-sigma_t * D), 1e-12) << step << " " << jitter << " " << D;
      }
      // Toward the light (marched, segments of h = 1 voxel from the point): to the top face
      // 2.1 = 21 h away, e^{−σ_t·2.1}: exact when jitter = ½ puts a segment edge on the face,
      // else within σ_t·h/2 in optical depth (one straddling segment).
      const double tau = -std::log(integ.light_transmittance(st, 0, {1.6, 1.6, 1.05}, jitter).x);
      EXPECT_NEAR(tau, sigma_t * (z_top - 1.05), jitter == 0.5 ? 1e-12 : sigma_t * 0.1 / 2 + 1e-12) << jitter;
    }
  }
}

// No extinction: the medium is transparent and shadows nothing; zero scattering: black.
TEST_F(PhysicalBox, ZeroCoefficientsAreTransparentAndDark) {
  Json doc = physical_scene({{"from", {1.6, -4, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"resolution", {8, 6}}}, "volume", 1);
  doc["model"]["density_scale"] = 0.0;
  doc["model"]["absorption"] = 0.0;
  const shaft::Frame f = render_doc(doc, dir_);
  ASSERT_TRUE(all_finite(f));
  for (float v : f.io) EXPECT_EQ(v, 0.f);
}

// The light volume and the marched shadow rays agree on a nonuniform medium under a spot
// light (perspective light volume) and a point light inside the dust (octahedral).
TEST(PhysicalLightVolume, AgreesWithMarching) {
  const std::string dir = test_dir();
  GridSpec g;
  g.with_direction = false;
  g.field = [](const openvdb::Coord& c) {
    return float(0.5 + 0.4 * std::sin(0.3 * c.x()) * std::cos(0.2 * c.y() + 0.1 * c.z()));
  };
  write_grid(dir + "/box.vdb", g);
  const Json spot = {{"type", "spot"}, {"position", {1.6, 1.0, 6.0}}, {"direction", {0, 0.1, -1}},
                     {"cone_angle", 30}, {"intensity", 20.0}};
  const Json point = {{"type", "point"}, {"position", {1.2, 1.7, 1.9}}, {"intensity", 1.0}};
  for (const Json& light : {spot, point}) {
    Json doc = {{"version", 1},
                {"camera", {{"from", {1.6, -4.0, 2.0}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 45}, {"resolution", {32, 24}}}},
                {"lights", Json::array({light})},
                {"volume", {{"path", "box.vdb"}}},
                {"model", {{"name", "physical"}, {"density_scale", 1.5}}},
                {"render", {{"step", 0.5}, {"light_volume_cell", 0.5}, {"density_filter", "trilinear"},
                            {"min_transmittance", 0.0}}}};
    doc["render"]["transmittance"] = "march";
    const shaft::Frame marched = render_doc(doc, dir);
    doc["render"]["transmittance"] = "volume";
    shaft::Scene scene;
    const shaft::Frame vol = render_doc(doc, dir, &scene);
    ASSERT_TRUE(all_finite(marched) && all_finite(vol));
    double num = 0, den = 0;
    for (size_t i = 0; i < vol.io.size(); ++i) {
      num += std::pow(vol.io[i] - marched.io[i], 2);
      den += std::pow(marched.io[i], 2);
    }
    ASSERT_GT(den, 0);
    EXPECT_LT(std::sqrt(num / den), 0.02) << light["type"] << ": " << vol.stats.shadow.at(0);
  }
}

// The memory check's plan is the volume the constructor builds: every map (orthographic,
// perspective, octahedral), at the asked cell and with the cell grown to fit a small cap.
TEST(PhysicalLightVolume, PlannedBytesAreWhatTheVolumeHolds) {
  const std::string dir = test_dir();
  GridSpec g;
  g.with_direction = false;
  g.hi = openvdb::Coord(23, 15, 11);
  write_grid(dir + "/box.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/box.vdb";
  const shaft::Medium medium(vd, false);
  shaft::Light sun, spot, inside;
  sun.type = shaft::LightType::kDirectional;
  sun.direction = {0.3, 0.2, -1};
  spot.type = shaft::LightType::kSpot;
  spot.position = {1.2, 0.8, 5};
  spot.direction = {0, 0, -1};
  spot.cone_angle_deg = 30;
  inside.type = shaft::LightType::kPoint;
  inside.position = {1.2, 0.8, 0.6};
  for (const shaft::Light& l : {sun, spot, inside}) {
    for (const double cap : {512.0 * 1024 * 1024, 64.0 * 1024}) {
      shaft::LightVolumeOptions vo;
      vo.cell = 0.05;
      vo.max_bytes = cap;
      const shaft::LightModel model(l, 0.05);
      const double planned = shaft::LightVolume::planned_bytes(model, medium, vo);
      const shaft::LightVolume volume(model, medium, vo, shaft::null_progress());
      EXPECT_EQ(planned, 4.0 * double(volume.nodes())) << volume.describe();
      EXPECT_LE(planned, cap) << volume.describe();
      EXPECT_GT(volume.nodes(), 8u) << volume.describe();
    }
  }
}

}  // namespace

namespace {

// The physical model at the extremes (docs/model.md "Stability at the extremes"): opaque and
// vanishing media, huge and tiny lights, steps from 0.05 to 50 voxels, the light inside the
// dust, strong forward and backward phases: every channel finite and non-negative, and
// the single-scattered radiance below the bound σ_s·max p·E/σ_t that no depth can exceed.
TEST(PhysicalExtremes, FiniteNonNegativeAndBounded) {
  const std::string dir = test_dir();
  GridSpec g;
  g.with_direction = false;
  g.hi = openvdb::Coord(15, 15, 15);
  write_grid(dir + "/box.vdb", g);
  struct Case {
    const char* name;
    double scale, absorb, g, step, intensity;
    Json light;
  };
  const Json sun = {{"type", "directional"}, {"direction", {0.3, 0.2, -1}}};
  const Json inside = {{"type", "point"}, {"position", {0.8, 0.8, 0.8}}};
  const std::vector<Case> cases{
      {"opaque", 1e6, 0, 0, 1, 1, sun},         {"vanishing", 1e-9, 0, 0, 1, 1, sun},
      {"pure absorber", 0, 5, 0, 1, 1, sun},    {"huge light", 5, 0, 0, 1, 1e6, sun},
      {"tiny light", 5, 0, 0, 1, 1e-6, sun},    {"step 0.05", 5, 1, 0, 0.05, 1, sun},
      {"step 50", 5, 1, 0, 50, 1, sun},         {"forward g", 5, 0, 0.99, 1, 1, sun},
      {"backward g", 5, 0, -0.99, 1, 1, sun},   {"light inside", 5, 0, 0, 1, 1e3, inside}};
  for (const Case& c : cases) {
    for (const std::string mode : {"volume", "march"}) {
      Json light = c.light;
      light["intensity"] = c.intensity;
      const Json doc = {{"version", 1},
                        {"camera", {{"from", {0.8, -3, 1.2}}, {"to", {0.8, 0.8, 0.8}}, {"resolution", {16, 12}}}},
                        {"lights", Json::array({light})},
                        {"volume", {{"path", "box.vdb"}}},
                        {"model", {{"name", "physical"}, {"density_scale", c.scale}, {"absorption", c.absorb}, {"g", c.g}}},
                        {"render", {{"step", c.step}, {"transmittance", mode}, {"density_filter", "trilinear"}}}};
      const shaft::Frame f = render_doc(doc, dir);
      ASSERT_TRUE(all_finite(f)) << c.name << " " << mode;
      // Radiance ≤ ∫ T σ_s p E dt ≤ (σ_s/σ_t)·max p·E for a directional light (E = intensity).
      const double pmax = shaft::PhysicalIntegrator::hg_phase(c.g, c.g >= 0 ? 1.0 : -1.0);
      double peak = 0;
      for (float v : f.io) {
        EXPECT_GE(v, 0.f) << c.name;
        peak = std::max(peak, double(v));
      }
      if (c.light == sun) {
        const double bound = (c.scale > 0 ? c.scale / (c.scale + c.absorb) : 0) * pmax * c.intensity;
        EXPECT_LE(peak, bound * (1 + 1e-6)) << c.name << " " << mode;
      }
      if (c.scale == 0) {
        EXPECT_EQ(peak, 0.0) << c.name;
      }
    }
  }
}

}  // namespace

namespace {

// ---- coloured scattering: σ_s and σ_a per channel (docs/physical.md "Coloured scattering") ----

// A nonuniform 32³ box under a tilted spot, a directional light and a sky, with a wall
// behind it (surfaces seen through the medium and lit through it): every physical path.
Json colour_scene(const Json& scale, const Json& absorb, const std::string& mode, double min_t) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -4.0, 1.9}}, {"to", {1.6, 1.6, 1.4}}, {"fov", 45}, {"resolution", {24, 18}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {1.2, 1.0, 5.0}}, {"direction", {0.1, 0.1, -1}},
                                   {"cone_angle", 25}, {"intensity", 20.0}},
                                  {{"type", "directional"}, {"direction", {0.4, 0.3, -1}}, {"intensity", 1.5}},
                                  {{"type", "ambient"}, {"intensity", 0.2}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {-2, 3.4, -1}}, {"max", {5, 3.8, 4}}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"name", "physical"}, {"density_scale", scale}, {"absorption", absorb}, {"g", 0.3}}},
          {"render", {{"step", 0.5}, {"transmittance", mode}, {"light_volume_cell", 1.0},
                      {"density_filter", "trilinear"}, {"min_transmittance", min_t}}}};
}

void write_colour_grid(const std::string& path) {
  GridSpec g;
  g.with_direction = false;
  g.field = [](const openvdb::Coord& c) { return 0.15f + 0.1f * float((c.x() * 7 + c.y() * 3 + c.z() * 5) % 8); };
  write_grid(path, g);
}

// An RGB medium is three grey media, one per channel. Marched, channel c of the RGB render
// is the grey render with channel c's coefficients bit for bit, even where one channel's ray
// stops early (blue: τ ≈ 5 across the box, beyond −ln 1e-2) and the others go on. With the
// light volume, τ is stored (float) for the densest channel and scaled: 1e-5 relative
// covers float rounding of τ (6e-8 relative, τ ≲ 10) and its propagation through e^{−τ}.
TEST(PhysicalColour, RgbCoefficientsAreThreeGreyRenders) {
  const std::string dir = test_dir();
  write_colour_grid(dir + "/box.vdb");
  const double s[3] = {0.3, 1.0, 3.0}, a[3] = {0.5, 0.2, 0.0};
  for (const auto& [mode, min_t] : {std::pair{std::string("march"), 1e-2}, {std::string("volume"), 0.0}}) {
    SCOPED_TRACE(mode);
    const shaft::Frame rgb =
        render_doc(colour_scene(Json::array({s[0], s[1], s[2]}), Json::array({a[0], a[1], a[2]}), mode, min_t), dir);
    ASSERT_TRUE(all_finite(rgb));
    double coloured = 0;  // pixels whose blue and red differ by more than 10% (the test sees colour)
    for (int ch = 0; ch < 3; ++ch) {
      const shaft::Frame grey = render_doc(colour_scene(s[ch], a[ch], mode, min_t), dir);
      double lit = 0;
      for (size_t p = 0; p < size_t(grey.width) * grey.height; ++p) {
        const float want = grey.rgba[p * 4 + size_t(ch)], got = rgb.rgba[p * 4 + size_t(ch)];
        const float want_io = grey.io[p * 3 + size_t(ch)], got_io = rgb.io[p * 3 + size_t(ch)];
        if (mode == "march") {
          ASSERT_EQ(got, want) << "pixel " << p << " channel " << ch;
          ASSERT_EQ(got_io, want_io) << "pixel " << p << " channel " << ch;
        } else {
          ASSERT_NEAR(got, want, 1e-5 * std::fabs(want) + 1e-12) << "pixel " << p << " channel " << ch;
          ASSERT_NEAR(got_io, want_io, 1e-5 * std::fabs(want_io) + 1e-12) << "pixel " << p << " channel " << ch;
        }
        lit += want_io > 0;
      }
      EXPECT_GT(lit, 0.5 * grey.width * grey.height) << ch;
    }
    for (size_t p = 0; p < size_t(rgb.width) * rgb.height; ++p)
      coloured += std::fabs(rgb.rgba[p * 4 + 2] - rgb.rgba[p * 4]) > 0.1 * std::max(rgb.rgba[p * 4 + 2], rgb.rgba[p * 4]);
    EXPECT_GT(coloured, 0.5 * rgb.width * rgb.height);
  }
}

// A scalar is [c, c, c] bit for bit (one grey path for both), in every transmittance mode;
// the image is that of the closed-form tests above (PhysicalBox), which use scalars.
TEST(PhysicalColour, ScalarIsTheGreyTriple) {
  const std::string dir = test_dir();
  write_colour_grid(dir + "/box.vdb");
  for (const std::string mode : {"march", "volume"}) {
    const shaft::Frame scalar = render_doc(colour_scene(0.8, 0.3, mode, 1e-3), dir);
    const shaft::Frame triple = render_doc(colour_scene({0.8, 0.8, 0.8}, {0.3, 0.3, 0.3}, mode, 1e-3), dir);
    ASSERT_EQ(scalar.rgba.size(), triple.rgba.size());
    for (size_t i = 0; i < scalar.rgba.size(); ++i) ASSERT_EQ(scalar.rgba[i], triple.rgba[i]) << mode << " " << i;
    // Grey stays grey: the lights are white.
    for (size_t p = 0; p < size_t(scalar.width) * scalar.height; ++p) {
      ASSERT_EQ(scalar.rgba[p * 4], scalar.rgba[p * 4 + 1]);
      ASSERT_EQ(scalar.rgba[p * 4], scalar.rgba[p * 4 + 2]);
    }
  }
}

}  // namespace
