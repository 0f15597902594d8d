// The thin lens and the shutter against closed forms: a small bright cluster of dust blurs
// by the circle of confusion (a uniform disc of radius A·|d − f|/(d·f) in the image's tan
// plane: its per-axis second moment R²/4 adds to the sharp spot's), a camera translating
// during the shutter smears it by a box (L²/12), a turning camera along the path its
// projection predicts; an aperture of 0 and an open shutter on a still camera change no bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <optional>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

#include "render_fixtures.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
using namespace shaft_test;

constexpr double kFov = 20.0;
constexpr int kSize = 64;

// A 3³-voxel cluster (voxel 0.02: world [−0.03, 0.03]³ about the origin), lit by a point
// light above it; physical model, isotropic, optically thin: its image is the projection of
// its in-scatter, and there is nothing else in the frame (every other pixel is exactly 0).
Json cluster_scene(int spp) {
  return {{"version", 1},
          {"camera",
           {{"from", {0.0, -2.0, 0.0}}, {"to", {0.0, 0.0, 0.0}}, {"fov", kFov}, {"resolution", {kSize, kSize}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {0.0, 0.0, 1.0}}, {"intensity", 1.0}}})},
          {"volume", {{"path", "cluster.vdb"}}},
          {"model", {{"name", "physical"}, {"density_scale", 1.0}}},
          {"render", {{"spp", spp}}}};
}

// The spot's luminance-weighted centroid and second central moments, pixel units.
struct Moments {
  double x = 0, y = 0, xx = 0, yy = 0, xy = 0, total = 0;
};

Moments moments(const shaft::Frame& f) {
  Moments m;
  auto each = [&](const std::function<void(double w, double x, double y)>& g) {
    for (int j = 0; j < f.height; ++j)
      for (int i = 0; i < f.width; ++i) g(f.rgba[(size_t(j) * f.width + i) * 4], i + 0.5, j + 0.5);
  };
  each([&](double w, double x, double y) {
    m.total += w;
    m.x += w * x;
    m.y += w * y;
  });
  m.x /= m.total;
  m.y /= m.total;
  each([&](double w, double x, double y) {
    m.xx += w * (x - m.x) * (x - m.x) / m.total;
    m.yy += w * (y - m.y) * (y - m.y) / m.total;
    m.xy += w * (x - m.x) * (y - m.y) / m.total;
  });
  return m;
}

// No light on the frame's border: the whole spot is inside the measured moments.
void expect_dark_border(const shaft::Frame& f) {
  double border = 0;
  for (int i = 0; i < f.width; ++i)
    border += f.rgba[size_t(i) * 4] + f.rgba[(size_t(f.height - 1) * f.width + i) * 4];
  for (int j = 0; j < f.height; ++j)
    border += f.rgba[size_t(j) * f.width * 4] + f.rgba[(size_t(j) * f.width + f.width - 1) * 4];
  EXPECT_EQ(border, 0.0);
}

bool identical(const shaft::Frame& a, const shaft::Frame& b) {
  return a.rgba == b.rgba && a.io == b.io && a.is == b.is && a.depth == b.depth && a.steps == b.steps;
}

// The pinhole projection of world point p, pixel units from the top-left corner, written
// out from the camera's definition (docs/render.md), independently of render.cpp.
glm::dvec2 project(const glm::dvec3& from, const glm::dvec3& to, const glm::dvec3& p) {
  const glm::dvec3 fwd = glm::normalize(to - from), right = glm::normalize(glm::cross(fwd, glm::dvec3(0, 0, 1)));
  const glm::dvec3 up = glm::cross(right, fwd), q = p - from;
  const double t = std::tan(kFov * M_PI / 360.0), z = glm::dot(q, fwd);
  return {(glm::dot(q, right) / z / t + 1.0) * kSize / 2, (1.0 - glm::dot(q, up) / z / t) * kSize / 2};
}

class Lens : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.voxel_size = 0.02;
    g.lo = openvdb::Coord(-1);
    g.hi = openvdb::Coord(1);
    g.with_direction = false;
    write_grid(dir_ + "/cluster.vdb", g);
  }
  // Renders the scene at `frame` (keys applied) or as written.
  shaft::Frame render_at(const Json& doc, int64_t frame = -1, const std::optional<shaft::PixelRegion>& region = {}) {
    shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
    if (frame >= 0) shaft::apply_keys(scene, frame);
    const shaft::Medium medium(scene.volume, false, scene.camera.shutter_is_open());
    const shaft::Geometry geometry(scene.geometry);
    return shaft::render(scene, medium, geometry, shaft::null_progress(), region);
  }
  // The independent computation of an open shutter sampled in four slices: the mean of four
  // closed renders of `still` with `place(still, k)` setting slice k's value, per pixel and
  // in total; and the open render's per-pixel RMS against it (R channel) over its peak.
  struct SliceMean {
    std::vector<float> rgba;
    double total = 0;
    double rms_of_peak(const shaft::Frame& open) const {
      double peak = 0, sq = 0;
      for (size_t i = 0; i < rgba.size(); i += 4) {
        peak = std::max(peak, double(rgba[i]));
        sq += (open.rgba[i] - rgba[i]) * (open.rgba[i] - rgba[i]);
      }
      return std::sqrt(sq / double(rgba.size() / 4)) / peak;
    }
  };
  template <class Place>
  SliceMean slice_mean(Json still, size_t size, Place place) {
    SliceMean m;
    m.rgba.assign(size, 0.f);
    for (int k = 0; k < 4; ++k) {
      place(still, k);
      const shaft::Frame f = render_at(still);
      for (size_t i = 0; i < size; ++i) m.rgba[i] += f.rgba[i] / 4;
      m.total += moments(f).total / 4;
    }
    return m;
  }
  std::string dir_;
};

// Circle of confusion: the lens point l (|l| ≤ A) sees the point at depth d where the
// pinhole sees it shifted by l·(d − f)/(d·f) in the tan plane (the ray from l through the
// focus-plane point P = u·f meets depth d at l·(1 − d/f) + u·d). Uniform over the disc, so
// the per-axis variance R²/4 with R = A·|d − f|/(d·f) · H/(2 tan(fov/2)) pixels adds to the
// sharp spot's. Behind and in front of the plane in focus, and in it (no blur).
TEST_F(Lens, DepthOfFieldBlursByTheCircleOfConfusion) {
  const int spp = 512;
  const Moments sharp = moments(render_at(cluster_scene(spp)));
  const double d = 2.0, tan_half = std::tan(kFov * M_PI / 360.0);
  struct Case {
    double aperture, focus;
  };
  for (const Case& c : {Case{0.04, 1.0}, Case{0.08, 4.0}, Case{0.04, 2.0}}) {
    SCOPED_TRACE("aperture " + std::to_string(c.aperture) + ", focus " + std::to_string(c.focus));
    Json doc = cluster_scene(spp);
    doc["camera"]["aperture"] = c.aperture;
    doc["camera"]["focus_distance"] = c.focus;
    const shaft::Frame f = render_at(doc);
    expect_dark_border(f);
    const Moments m = moments(f);
    const double R = c.aperture * std::fabs(d - c.focus) / (d * c.focus) * kSize / (2 * tan_half);
    const double add = R * R / 4;
    // The moments are Monte Carlo estimates: with independent (white) lens points, over
    // seeds 0-5 at 256 spp (aperture 0.08, focus 4) the added variance scattered by 1.5 %
    // (its mean within 0.3 % of R²/4), the centroid by 0.02 px, the total light by 1.1 %.
    // At 512 spp that is ~1 %, 0.015 px and 0.8 %: tolerances of about 4 σ, which the
    // stratified lens points (less scatter) keep.
    EXPECT_NEAR(m.xx - sharp.xx, add, 0.04 * add + 0.02);
    EXPECT_NEAR(m.yy - sharp.yy, add, 0.04 * add + 0.02);
    EXPECT_NEAR(m.x, sharp.x, 0.06);
    EXPECT_NEAR(m.y, sharp.y, 0.06);
    // The lens spreads the light, it does not lose it: the disc's rays see the same dust.
    EXPECT_NEAR(m.total, sharp.total, 0.03 * sharp.total);
  }
}

// A lens focused at camera.to by default (focus_distance 0), and aperture 0 is the pinhole
// bit for bit.
TEST_F(Lens, ApertureZeroIsThePinholeAndFocusDefaultsToTheTarget) {
  Json doc = cluster_scene(4);
  const shaft::Frame pinhole = render_at(doc);
  doc["camera"]["aperture"] = 0.0;
  doc["camera"]["focus_distance"] = 3.0;
  EXPECT_TRUE(identical(render_at(doc), pinhole));
  doc["camera"]["aperture"] = 0.05;
  doc["camera"]["focus_distance"] = 0.0;
  const shaft::Frame at_target = render_at(doc);
  doc["camera"]["focus_distance"] = 2.0;  // |to − from|
  EXPECT_TRUE(identical(render_at(doc), at_target));
}

Json moving_scene(const Json& from0, const Json& from2, const Json& to0, const Json& to2) {
  Json doc = cluster_scene(256);
  doc["keys"] = {{"camera.from", Json::array({{{"frame", 0}, {"value", from0}}, {{"frame", 2}, {"value", from2}}})},
                 {"camera.to", Json::array({{{"frame", 0}, {"value", to0}}, {{"frame", 2}, {"value", to2}}})}};
  return doc;
}

// A camera translating sideways by 0.2 world units per frame: over a shutter of 0.5 frames
// the spot slides uniformly by L = 0.1/(d·tan(fov/2))·H/2 pixels, a box of variance L²/12
// along x and none along y; centred shutter, same centroid.
TEST_F(Lens, TranslatingCameraBlursToTheBoxProfile) {
  Json doc = moving_scene({-0.2, -2, 0}, {0.2, -2, 0}, {-0.2, 0, 0}, {0.2, 0, 0});
  const Moments still = moments(render_at(doc, 1));
  doc["camera"]["shutter"] = {-0.25, 0.25};
  const shaft::Frame f = render_at(doc, 1);
  expect_dark_border(f);
  const Moments m = moments(f);
  const double L = 0.1 / (2.0 * std::tan(kFov * M_PI / 360.0)) * kSize / 2;
  EXPECT_NEAR(m.xx - still.xx, L * L / 12, 0.03 * L * L / 12);
  EXPECT_NEAR(m.yy, still.yy, 0.02);
  EXPECT_NEAR(m.x, still.x, 0.05);
  EXPECT_NEAR(m.total, still.total, 0.03 * still.total);  // Monte Carlo: ~1 % (see above)
}

// A camera turning (camera.to swept sideways and down, above the cluster): the spot moves
// along the path p(τ) its projection gives, τ over the shutter [0, 0.5] (not centred: the
// centroid moves). Predicted: centroid shift = mean p(τ) − p(0), covariance added =
// Cov p(τ) (quadrature over 2000 times), x, y and xy.
TEST_F(Lens, TurningCameraSmearsAlongThePredictedPath) {
  const glm::dvec3 from(0, -2, 0), to0(-0.4, 0, 0.25), to2(0.4, 0, 0.05);
  Json doc = moving_scene({0, -2, 0}, {0, -2, 0}, {to0.x, to0.y, to0.z}, {to2.x, to2.y, to2.z});
  const Moments still = moments(render_at(doc, 1));
  doc["camera"]["shutter"] = {0.0, 0.5};
  const shaft::Frame f = render_at(doc, 1);
  expect_dark_border(f);
  const Moments m = moments(f);
  const int n = 2000;
  glm::dvec2 mean(0), p0 = project(from, 0.5 * (to0 + to2), glm::dvec3(0));
  std::vector<glm::dvec2> path;
  for (int i = 0; i < n; ++i) {
    const double frame = 1.0 + 0.5 * (i + 0.5) / n;
    path.push_back(project(from, to0 + (to2 - to0) * (frame / 2.0), glm::dvec3(0)));
    mean += path.back() / double(n);
  }
  double cxx = 0, cyy = 0, cxy = 0;
  for (const glm::dvec2& p : path) {
    cxx += (p.x - mean.x) * (p.x - mean.x) / n;
    cyy += (p.y - mean.y) * (p.y - mean.y) / n;
    cxy += (p.x - mean.x) * (p.y - mean.y) / n;
  }
  ASSERT_GT(cxx, 4.0);       // a real smear, several pixels long
  ASSERT_GT(std::fabs(cxy), 0.1);  // and tilted: the path is not along an image axis
  EXPECT_NEAR(m.x - still.x, mean.x - p0.x, 0.05 * std::fabs(mean.x - p0.x) + 0.05);
  EXPECT_NEAR(m.y - still.y, mean.y - p0.y, 0.05 * std::fabs(mean.y - p0.y) + 0.05);
  EXPECT_NEAR(m.xx - still.xx, cxx, 0.04 * cxx);
  EXPECT_NEAR(m.yy - still.yy, cyy, 0.04 * cxx);
  EXPECT_NEAR(m.xy - still.xy, cxy, 0.04 * cxx);
}

// When nothing moves nothing changes: an open shutter with keys on a light that is still
// during the shutter, or with no keys, is the closed shutter bit for bit (with a lens too); a motion-blurred region is the
// same pixels of the full frame.
TEST_F(Lens, StillSceneWithOpenShutterIsBitIdenticalAndTilesAgree) {
  Json doc = cluster_scene(4);
  // Keyed, but still over the shutter of frame 1 (times up to frame 1.5; it moves from 2).
  doc["keys"] = {{"lights.0.intensity", Json::array({{{"frame", 2}, {"value", 1.0}}, {{"frame", 3}, {"value", 2.0}}})}};
  for (double aperture : {0.0, 0.03}) {
    doc["camera"]["aperture"] = aperture;
    doc["camera"]["shutter"] = {0.0, 0.0};
    const shaft::Frame closed = render_at(doc, 1), closed_unkeyed = render_at(doc);
    doc["camera"]["shutter"] = {-0.5, 0.5};
    EXPECT_TRUE(identical(render_at(doc, 1), closed));
    EXPECT_TRUE(identical(render_at(doc), closed_unkeyed));
  }
  Json moving = moving_scene({-0.2, -2, 0}, {0.2, -2, 0}, {-0.2, 0, 0}, {0.2, 0, 0});
  moving["camera"]["shutter"] = {-0.25, 0.25};
  moving["camera"]["aperture"] = 0.03;
  moving["render"]["spp"] = 3;
  const shaft::Frame full = render_at(moving, 1);
  const shaft::PixelRegion r{20, 24, 45, 41};
  const shaft::Frame tile = render_at(moving, 1, r);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x)
      for (int k = 0; k < 4; ++k)
        ASSERT_EQ(tile.rgba[(size_t(y - r.y0) * tile.width + (x - r.x0)) * 4 + k],
                  full.rgba[(size_t(y) * full.width + x) * 4 + k]);
}

// A box of dust moving at a constant velocity (a hand-built velocity grid, 1.44 world
// units/s along x, active well beyond the box): over a shutter of one frame at 24 fps the
// Eulerian lookup d̄(x − v·t) slides it by L = 0.06 world units, so its image is the still
// one convolved with a box of L·H/(2·d·tan(fov/2)) pixels: variance + L²/12 along x, none
// along y, the same centroid (centred shutter) and the same light. A velocity grid of zeros
// with the shutter open is the closed shutter bit for bit.
TEST_F(Lens, DustMovedByItsVelocityGridBlursToTheBoxProfile) {
  for (const double speed : {1.44, 0.0}) {
    SCOPED_TRACE("speed " + std::to_string(speed));
    GridSpec g;
    g.voxel_size = 0.02;
    g.lo = openvdb::Coord(0, -1, -1);
    g.hi = openvdb::Coord(3, 1, 1);
    g.with_direction = false;
    g.velocity = [speed](const openvdb::Coord&) { return openvdb::Vec3s(float(speed), 0.f, 0.f); };
    g.velocity_lo = openvdb::Coord(-8);
    g.velocity_hi = openvdb::Coord(15, 7, 7);
    write_grid(dir_ + "/cluster.vdb", g);
    Json doc = cluster_scene(512);
    doc["camera"]["from"] = {0.03, -2.0, 0.0};
    doc["camera"]["to"] = {0.03, 0.0, 0.0};
    const shaft::Frame still = render_at(doc);
    doc["camera"]["shutter"] = {-0.5, 0.5};
    const shaft::Frame f = render_at(doc);
    if (speed == 0.0) {
      EXPECT_TRUE(identical(f, still));
      continue;
    }
    expect_dark_border(f);
    const Moments s = moments(still), m = moments(f);
    const double L = 0.06 / (2.0 * std::tan(kFov * M_PI / 360.0)) * kSize / 2;
    EXPECT_NEAR(m.xx - s.xx, L * L / 12, 0.05 * L * L / 12);
    EXPECT_NEAR(m.yy, s.yy, 0.03);
    EXPECT_NEAR(m.x, s.x, 0.05);
    EXPECT_NEAR(m.total, s.total, 0.03 * s.total);
  }
}

// A point light rising during the shutter: lights.0.position keyed z = 0.6 + 0.4·frame, so
// over the shutter [0, 0.5] of frame 1 it climbs from z = 1 to 1.2. With 4 shutter slices
// and 256 spp each slice's 64 samples (its time strata) see the light at the slice centre
// z_k = 1.025, 1.075, 1.125, 1.175. The independent computation: four closed-shutter
// renders of the unkeyed scene with the light placed at z_k. The open render's total light
// is their mean (the same pixels sampled, a quarter of the samples each: measured +0.03 %;
// tolerance 0.3 %), and per pixel too (RMS measured 0.01 % of the peak; tolerance 0.3 %).
// The light held at the frame (z = 1, before lights were sampled over the shutter) is 20 %
// brighter. The optically thin cluster's light goes as 1/z²: the total against the frame's
// is mean_k(1/z_k²) (measured 0.8335 against 0.8329; tolerance 0.5 %). Slices are capped by the samples per pixel, and none are built for a
// light still over the shutter.
TEST_F(Lens, MovingLightIsSampledOverTheShutterSlices) {
  Json doc = cluster_scene(256);
  doc["keys"] = {{"lights.0.position", Json::array({{{"frame", 0}, {"value", {0.0, 0.0, 0.6}}},
                                                    {{"frame", 2}, {"value", {0.0, 0.0, 1.4}}}})}};
  const shaft::Frame at_frame = render_at(doc, 1);
  doc["camera"]["shutter"] = {0.0, 0.5};
  const shaft::Frame open = render_at(doc, 1);
  expect_dark_border(open);
  double inv_z2 = 0;
  const SliceMean mean = slice_mean(cluster_scene(256), open.rgba.size(), [&](Json& still, int k) {
    const double z = 1.0 + 0.2 * (k + 0.5) / 4;
    still["lights"][0]["position"] = {0.0, 0.0, z};
    inv_z2 += 1 / (z * z) / 4;
  });
  const double total = moments(open).total, frame_total = moments(at_frame).total, rms = mean.rms_of_peak(open);
  EXPECT_NEAR(total, mean.total, 0.003 * mean.total);
  EXPECT_GT(frame_total, 1.1 * total);
  EXPECT_NEAR(total / frame_total, inv_z2, 0.005 * inv_z2);
  EXPECT_LT(rms, 0.003);
  std::printf("open %.6g, mean of the slices %.6g (%+.3f %%), at the frame %.6g; 1/z^2 ratio %.4f vs %.4f; "
              "per-pixel rms %.4f of the peak\n",
              total, mean.total, 100 * (total / mean.total - 1), frame_total, total / frame_total, inv_z2, rms);
  shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  shaft::apply_keys(scene, 1);
  EXPECT_EQ(shaft::shutter_slices(scene), 4);
  scene.render.spp = 1;
  scene.render.lens_spp = 2;
  EXPECT_EQ(shaft::shutter_slices(scene), 2);
  EXPECT_EQ(shaft::samples_per_pixel(scene, false), 2);
  shaft::apply_keys(scene, 3);  // after the last key: held
  EXPECT_EQ(shaft::shutter_slices(scene), 0);
}

// The cluster under a thin box occluder halfway to the light (z 0.49 to 0.51, x < 0 before
// its translate t): the shadow's edge on the cluster's plane lies at about x = 2·t.
Json occluder_scene(int spp) {
  Json doc = cluster_scene(spp);
  doc["geometry"] = Json::array(
      {{{"type", "box"}, {"min", {-1.0, -1.0, 0.49}}, {"max", {0.0, 1.0, 0.51}}, {"visible", false}}});
  return doc;
}

// The occluder slides: geometry.0.translate keyed x = −0.02 + 0.02·frame, so over the shutter
// [0, 1] of frame 1 it moves from x = 0 to 0.02 and its shadow's edge sweeps from the
// cluster's middle (x = 0) past its edge (x = 0.03). With 4 slices and 256 spp each slice's
// 64 samples see the occluder at the slice centre t_k = 0.0025, 0.0075, 0.0125, 0.0175.
// The independent computation: four closed renders of the unkeyed scene with the box at t_k;
// the open render's total light is their mean and so is every pixel. Over seeds 0-5 the
// total differed by −0.55 % to +0.29 % (σ ≈ 0.3 %: the shadow leaves few lit samples;
// tolerance 1.2 %), the per-pixel RMS was 0.09-0.12 % of the peak (tolerance 0.5 %). Held
// at the frame (t = 0, half the cluster lit) it is about 2.6 times brighter: the lit
// fraction of the 0.06-wide cluster is (0.03 − 2t)/0.06, a mean of 0.1875 over the slice
// centres against 0.5 at the frame; measured ratio 0.379-0.383 against 0.375 (the light's
// 1/r² across the cluster and the shadow map's filtering; tolerance 5 %).
TEST_F(Lens, MovingOccluderIsSampledOverTheShutterSlices) {
  Json doc = occluder_scene(256);
  doc["keys"] = {{"geometry.0.translate", Json::array({{{"frame", 0}, {"value", {-0.02, 0.0, 0.0}}},
                                                       {{"frame", 2}, {"value", {0.02, 0.0, 0.0}}}})}};
  const shaft::Frame at_frame = render_at(doc, 1);
  doc["camera"]["shutter"] = {0.0, 1.0};
  const shaft::Frame open = render_at(doc, 1);
  expect_dark_border(open);
  double lit = 0;
  const SliceMean mean = slice_mean(occluder_scene(256), open.rgba.size(), [&](Json& still, int k) {
    const double t = 0.02 * (k + 0.5) / 4;
    still["geometry"][0]["translate"] = {t, 0.0, 0.0};
    lit += std::max(0.0, (0.03 - 2 * t) / 0.06) / 4;
  });
  const double total = moments(open).total, frame_total = moments(at_frame).total, rms = mean.rms_of_peak(open);
  EXPECT_NEAR(total, mean.total, 0.012 * mean.total);
  EXPECT_GT(frame_total, 2.0 * total);
  EXPECT_NEAR(total / frame_total, lit / 0.5, 0.05 * lit / 0.5);
  EXPECT_LT(rms, 0.005);
  std::printf("open %.6g, mean of the slices %.6g (%+.3f %%), at the frame %.6g; ratio %.4f vs lit fraction %.4f; "
              "per-pixel rms %.4f of the peak\n",
              total, mean.total, 100 * (total / mean.total - 1), frame_total, total / frame_total, lit / 0.5, rms);
  shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  shaft::apply_keys(scene, 1);
  EXPECT_EQ(shaft::shutter_slices(scene), 4);
  EXPECT_NEAR(shaft::geometry_at(scene, 0.5)[0].translate.x, 0.01, 1e-15);
}

// Geometry keyed but still over the shutter (its keys start at frame 2): one set of maps,
// the closed shutter bit for bit, and the unkeyed scene with the held value too.
TEST_F(Lens, StillGeometryKeysWithAnOpenShutterAreBitIdentical) {
  Json doc = occluder_scene(4);
  doc["geometry"][0]["translate"] = {0.005, 0.0, 0.0};
  const shaft::Frame unkeyed = render_at(doc);
  doc["keys"] = {{"geometry.0.translate", Json::array({{{"frame", 2}, {"value", {0.005, 0.0, 0.0}}},
                                                       {{"frame", 3}, {"value", {0.03, 0.0, 0.0}}}})}};
  doc["geometry"][0]["translate"] = {-0.5, 0.0, 0.0};  // the keys set it
  const shaft::Frame closed = render_at(doc, 1);
  doc["camera"]["shutter"] = {-0.5, 0.5};
  const shaft::Frame open = render_at(doc, 1);
  EXPECT_TRUE(identical(closed, unkeyed));
  EXPECT_TRUE(identical(open, unkeyed));
  shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
  shaft::apply_keys(scene, 1);
  EXPECT_EQ(shaft::shutter_slices(scene), 0);
}

// Camera rays meet the slice's geometry: a visible wall behind the cluster (y 0.5 to 0.6,
// x up to its translate) whose edge, keyed 64 pixels a frame, lies at pixel columns 8, 24,
// 40, 56 at the 4 slice centres of frame 1's shutter [0, 1]. Each slice has exactly a
// quarter of the 16 samples, so a pixel column between the edges is covered (alpha) by the
// fraction of slices whose wall reaches it: 1, 0.75, 0.5, 0.25, 0 at columns 4, 16, 32, 48,
// 60 exactly; with the shutter closed (edge at column 0) none is.
TEST_F(Lens, MovingSurfaceIsSeenAtEachSlice) {
  Json doc = cluster_scene(16);
  const double half = 2.5 * std::tan(kFov * M_PI / 360.0);  // half the frame's width at y = 0.5
  doc["geometry"] = Json::array({{{"type", "box"}, {"min", {-3.0, 0.5, -1.0}}, {"max", {0.0, 0.6, 1.0}},
                                  {"casts_shadow", false}}});
  doc["keys"] = {{"geometry.0.translate", Json::array({{{"frame", 1}, {"value", {-half, 0.0, 0.0}}},
                                                       {{"frame", 2}, {"value", {half, 0.0, 0.0}}}})}};
  const shaft::Frame closed = render_at(doc, 1);
  doc["camera"]["shutter"] = {0.0, 1.0};
  const shaft::Frame open = render_at(doc, 1);
  const std::vector<std::pair<int, float>> columns{{4, 1.f}, {16, 0.75f}, {32, 0.5f}, {48, 0.25f}, {60, 0.f}};
  for (const int row : {2, 61})
    for (const auto& [x, alpha] : columns) {
      EXPECT_EQ(open.rgba[(size_t(row) * kSize + x) * 4 + 3], alpha) << "column " << x;
      EXPECT_EQ(closed.rgba[(size_t(row) * kSize + x) * 4 + 3], 0.f) << "column " << x;
    }
}

// A keyed ambient light over the shutter: lights.1.intensity = frame, shutter [0, 0.5] of
// frame 1, so the 4 slices see the sky at 1.0625, 1.1875, 1.3125, 1.4375. A pixel that sees
// only the visible box behind the cluster (albedo 0.5, the point light off) is
// albedo · sky: the slices' mean, 0.5 · 1.25, where the frame's sky gives 0.5 · 1.
TEST_F(Lens, KeyedAmbientLightIsSampledOverTheShutterSlices) {
  Json doc = cluster_scene(8);
  doc["lights"][0]["intensity"] = 0.0;
  doc["lights"].push_back({{"type", "ambient"}, {"intensity", 1.0}});
  doc["geometry"] = Json::array({{{"type", "box"}, {"min", {-1.0, 0.5, -1.0}}, {"max", {1.0, 0.6, 1.0}},
                                  {"casts_shadow", false}}});
  doc["keys"] = {{"lights.1.intensity", Json::array({{{"frame", 0}, {"value", 0.0}}, {{"frame", 2}, {"value", 2.0}}})}};
  const shaft::Frame at_frame = render_at(doc, 1);
  doc["camera"]["shutter"] = {0.0, 0.5};
  const shaft::Frame open = render_at(doc, 1);
  for (const size_t pixel : {size_t(0), size_t(kSize * kSize - 1), size_t(kSize * 3 + 60)}) {
    EXPECT_FLOAT_EQ(at_frame.rgba[pixel * 4], 0.5f);
    EXPECT_FLOAT_EQ(open.rgba[pixel * 4], 0.625f);
    EXPECT_EQ(open.rgba[pixel * 4 + 3], 1.f);
  }
}

// The paper model's light cache holds the light of the frame's dust per voxel: with moving
// dust it is refused (one line naming the key), not silently wrong.
TEST_F(Lens, LightCacheWithMovingDustIsRefused) {
  GridSpec g;
  g.voxel_size = 0.02;
  g.lo = openvdb::Coord(-1);
  g.hi = openvdb::Coord(1);
  g.with_direction = false;
  g.velocity = [](const openvdb::Coord&) { return openvdb::Vec3s(1.f, 0.f, 0.f); };
  g.velocity_lo = openvdb::Coord(-2);
  g.velocity_hi = openvdb::Coord(2);
  write_grid(dir_ + "/cluster.vdb", g);
  Json doc = cluster_scene(1);
  doc["model"] = {{"name", "shaft"}, {"is_gain", 0.0}};
  doc["render"]["light_cache"] = "voxels";
  doc["camera"]["shutter"] = {-0.25, 0.25};
  try {
    (void)render_at(doc);
    ADD_FAILURE() << "rendered";
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("render.light_cache: expected \"off\" with camera.shutter open"),
              std::string::npos)
        << e.what();
  }
  doc["camera"]["shutter"] = {0.0, 0.0};  // closed: the velocity grid is not even read
  EXPECT_NO_THROW((void)render_at(doc));
}

// Bad values: one line naming the key and what it expects.
TEST_F(Lens, BadLensAndShutterValuesNameTheKey) {
  const std::vector<std::pair<Json, std::string>> cases{
      {{{"aperture", -1}}, "camera.aperture: expected a number in [0, 1000000] (world units), found -1"},
      {{{"focus_distance", -2}}, "camera.focus_distance: expected a number in [0, "},
      {{{"shutter", {0.25, -0.25}}}, "camera.shutter: expected an array [open, close] of frames in [-1, 1] with open <= close"},
      {{{"shutter", {0, 2}}}, "camera.shutter: expected an array [open, close]"},
      {{{"shutter", 0.5}}, "camera.shutter: expected an array [open, close]"}};
  for (const auto& [camera, message] : cases) {
    Json doc = cluster_scene(1);
    for (const auto& item : camera.items()) doc["camera"][item.key()] = item.value();
    try {
      (void)shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
      ADD_FAILURE() << "accepted " << camera.dump();
    } catch (const shaft::InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(message), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    }
  }
}

}  // namespace
