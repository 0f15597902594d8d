// The physical model's light volume in a sparse shot (issue 29): the dense lattice over the
// bounding box of two blobs far apart would not fit, so the volume is stored as bricks where
// the active leaves project, at the requested cell. Its nodes are the dense lattice's, value
// for value, and the visible blob renders as it does alone.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <vector>

#include "render_fixtures.h"
#include "shaft/render/light_volume.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// An `n`³ blob at the origin and, `gap` voxels away along +x (−x when negative), an 8³ one.
void write_two_blobs(const std::string& path, int n, int gap) {
  GridSpec g;
  g.with_direction = false;
  g.hi = openvdb::Coord(n - 1);
  g.field = [](const openvdb::Coord& c) {
    return float(0.5 + 0.4 * std::sin(0.3 * c.x()) * std::cos(0.2 * c.y() + 0.1 * c.z()));
  };
  const int x0 = gap > 0 ? n - 1 + gap : gap - 8;
  if (gap != 0)
    for (int x = 0; x < 8; ++x)
      for (int y = 0; y < 8; ++y)
        for (int z = 0; z < 8; ++z) g.extra.push_back(openvdb::Coord(x0 + x, y, z));
  write_grid(path, g);
}

shaft::Light sun_light() {
  shaft::Light l;
  l.type = shaft::LightType::kDirectional;
  l.direction = {0.2, 0.3, -1};
  return l;
}

shaft::Light spot_light() {
  shaft::Light l;
  l.type = shaft::LightType::kSpot;
  l.position = {0.8, 0.8, 6.0};
  l.direction = {0, 0, -1};
  l.cone_angle_deg = 40;
  return l;
}

// Sparse and dense at the same cell under the sun: the same nodes, so the same optical depth
// everywhere (bit for bit), in the blobs, between them and around them.
TEST(SparseLightVolume, NodesAreTheDenseLatticesNodes) {
  const std::string dir = test_dir();
  write_two_blobs(dir + "/two.vdb", 32, 3000);
  shaft::VolumeDesc vd;
  vd.path = dir + "/two.vdb";
  const shaft::Medium medium(vd, false);
  {
    // A spot that lights only the near blob: the lattice is fitted to the leaves its cone
    // reaches, dense and small (the box's would be 3597×3597×3008 nodes).
    shaft::LightVolumeOptions vo;
    vo.cell = 0.1;
    const shaft::LightVolume fitted(shaft::LightModel(spot_light(), 0.1), medium, vo, shaft::null_progress());
    EXPECT_FALSE(fitted.sparse()) << fitted.describe();
    EXPECT_LT(fitted.nodes(), 64u << 20) << fitted.describe();
    EXPECT_NE(fitted.describe().find("cell 0.1 (1 voxels)"), std::string::npos) << fitted.describe();
  }
  {
    const shaft::Light l = sun_light();
    const shaft::LightModel model(l, 0.1);
    shaft::LightVolumeOptions vo;
    vo.cell = 0.1;
    vo.max_bytes = 4.0 * 1024 * 1024 * 1024;  // the dense lattice fits
    const shaft::LightVolume dense(model, medium, vo, shaft::null_progress());
    vo.max_bytes = 8.0 * 1024 * 1024;  // it does not
    const shaft::LightVolume sparse(model, medium, vo, shaft::null_progress());
    ASSERT_FALSE(dense.sparse()) << dense.describe();
    ASSERT_TRUE(sparse.sparse()) << sparse.describe();
    EXPECT_NE(sparse.describe().find("cell 0.1 (1 voxels)"), std::string::npos) << sparse.describe();
    EXPECT_LT(sparse.nodes() * 20, dense.nodes()) << sparse.describe() << " / " << dense.describe();
    EXPECT_EQ(shaft::LightVolume::planned_bytes(model, medium, vo), 4.0 * double(sparse.nodes()));
    int nonzero = 0;
    for (uint64_t i = 0; i < 20000; ++i) {
      // Points over the near blob, the far one and the stretch between (hashed, reproducible).
      const double u = double((i * 7919) % 1000) / 1000.0, v = double((i * 104729) % 997) / 997.0,
                   w = double((i * 1299709) % 991) / 991.0;
      const double x = i % 3 == 0 ? -0.5 + 4.2 * u : i % 3 == 1 ? 302.5 + 1.5 * u : -1.0 + 310.0 * u;
      const shaft::dvec3 p(x, -0.5 + 4.2 * v, -0.5 + 4.2 * w);
      const double a = sparse.optical_depth(p), b = dense.optical_depth(p);
      ASSERT_EQ(a, b) << "at (" << p.x << ", " << p.y << ", " << p.z << ")";
      nonzero += b > 0;
    }
    EXPECT_GT(nonzero, 3000);  // the test reads shadowed points, not only empty space
  }
}

// The test: a 64³ blob on screen, a second one far away off screen (not between the
// light and the first): the visible blob renders within 1 % (rel. RMSE over lit pixels) of
// the blob alone at every separation, the light volume's build following the voxels.
TEST(SparseLightVolume, FarBlobDoesNotChangeTheVisibleOne) {
  const std::string dir = test_dir();
  auto doc_for = [](const std::string& grid, const Json& light) {
    return Json{{"version", 1},
                {"camera", {{"from", {1.6, -5.0, 2.2}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 45}, {"resolution", {48, 36}}}},
                {"lights", Json::array({light})},
                {"volume", {{"path", grid}}},
                {"model", {{"name", "physical"}, {"density_scale", 1.5}}},
                {"render", {{"step", 0.5}, {"light_volume_cell", 1.0}, {"min_transmittance", 0.0}}}};
  };
  const Json sun = {{"type", "directional"}, {"direction", {0.2, 0.3, -1}}, {"intensity", 3.0}};
  const Json spot = {{"type", "spot"}, {"position", {1.6, 1.4, 9.0}}, {"direction", {0, 0, -1}},
                     {"cone_angle", 30}, {"intensity", 40.0}};
  write_two_blobs(dir + "/alone.vdb", 64, 0);
  for (const Json& light : {sun, spot}) {
    const shaft::Frame alone = render_doc(doc_for("alone.vdb", light), dir);
    for (const int gap : {2048, -2048, 16384, -16384, 131072, -131072}) {
      SCOPED_TRACE(std::string(light["type"]) + ", gap " + std::to_string(gap));
      const std::string grid = "far" + std::to_string(gap) + ".vdb";
      write_two_blobs(dir + "/" + grid, 64, gap);
      const shaft::Frame both = render_doc(doc_for(grid, light), dir);
      ASSERT_TRUE(all_finite(both));
      // Over the pixels lit above 1 % of the brightest (the reference's luminance).
      double y_max = 0;
      std::vector<double> y(alone.rgba.size() / 4);
      for (size_t i = 0; i < y.size(); ++i) {
        y[i] = 0.2126 * alone.rgba[4 * i] + 0.7152 * alone.rgba[4 * i + 1] + 0.0722 * alone.rgba[4 * i + 2];
        y_max = std::max(y_max, y[i]);
      }
      double num = 0, den = 0;
      int lit = 0;
      for (size_t i = 0; i < y.size(); ++i) {
        if (!(y[i] > 0.01 * y_max)) continue;
        ++lit;
        for (int c = 0; c < 3; ++c) {
          num += std::pow(double(both.rgba[4 * i + c]) - alone.rgba[4 * i + c], 2);
          den += std::pow(double(alone.rgba[4 * i + c]), 2);
        }
      }
      ASSERT_GT(lit, 200);
      EXPECT_LT(std::sqrt(num / den), 0.01) << both.stats.shadow.at(0);
      std::printf("[ light volume ] %s gap %d: rel_rmse %.2e, %s\n", std::string(light["type"]).c_str(), gap,
                  std::sqrt(num / den), both.stats.shadow.at(0).c_str());
    }
  }
}

}  // namespace
