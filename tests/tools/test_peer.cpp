// shaft-render's physical model against OpenVDB's vdb_render (docs/peer.md): a small
// (nearly) homogeneous box under a directional light, rendered by both at a tiny resolution, must
// agree within the tolerance that bench/peer_vdb_render.py states for the fog scene.
// Skipped when vdb_render is not on PATH (CI installs libopenvdb-tools, so it runs there).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include "render_fixtures.h"
#include "shaft/io/compare.h"
#include "shaft/io/image_io.h"
#include "shaft/render/scene.h"

#ifdef SHAFT_RENDER_EXE

namespace {

using shaft_test::run;

bool have_vdb_render() { return std::system("command -v vdb_render >/dev/null 2>&1") == 0; }

constexpr double kPi = 3.14159265358979323846;

/// The box scene, and what the test needs to set up vdb_render the same way.
struct BoxCase {
  double voxel = 0.05, density_scale = 1.2, absorption = 0.4;  // per world unit
  double intensity = 3.0;                                       // irradiance E, W/m²
  glm::dvec3 from{3.2, -2.6, 2.2}, to{0.75, 0.75, 0.7}, up{0, 0, 1}, travel{0.5, 0.35, -0.8};
  int width = 24, height = 18;
  double vfov = 28;

  std::string scene_json(const std::string& vdb, double step, int cell, int spp) const {
    std::ostringstream s;
    s.precision(17);
    s << R"({"version": 1, "camera": {"from": [)" << from.x << "," << from.y << "," << from.z << R"(], "to": [)"
      << to.x << "," << to.y << "," << to.z << R"(], "up": [0, 0, 1], "fov": )" << vfov << R"(, "resolution": [)"
      << width << "," << height << R"(]}, "lights": [{"type": "directional", "direction": [)" << travel.x << ","
      << travel.y << "," << travel.z << R"(], "intensity": )" << intensity << R"(, "color": [1, 1, 1]}],
      "geometry": [], "volume": {"path": ")" << vdb << R"("},
      "model": {"name": "physical", "density_scale": )" << density_scale << R"(, "absorption": )" << absorption
      << R"(, "g": 0.0},
      "render": {"step": )" << step << R"(, "transmittance": "volume", "light_volume_cell": )" << cell
      << R"(, "min_transmittance": 1e-4, "density_filter": "trilinear", "spp": )" << spp << "}}";
    return s.str();
  }

  /// vdb_render options for the same picture (the mapping of docs/peer.md).
  std::string vdb_args(double step) const {
    const double hfov = 2 * std::atan(std::tan(vfov * kPi / 360) * width / height) * 180 / kPi;
    const glm::dvec3 to_light = -glm::normalize(travel);  // vdb_render: toward the light
    const double c = intensity / (4 * kPi);               // E = 4π × light colour
    std::ostringstream s;
    s.precision(17);
    s << "-res " << width << "x" << height << " -translate " << from.x << "," << from.y << "," << from.z
      << " -lookat " << to.x << "," << to.y << "," << to.z << " -up 0,0,1 -fov " << hfov << " -light " << to_light.x
      << "," << to_light.y << "," << to_light.z << "," << c << "," << c << "," << c << " -scatter "
      << density_scale * voxel << " -absorb " << absorption * voxel << " -gain 0 -cutoff 1e-9 -step " << step
      << " -shadowstep " << step << " -cpus 2 -compression none -name density";
    return s.str();
  }
};

shaft::ExrImage vdb_render(const std::string& dir, const std::string& vdb, const BoxCase& box, double step) {
  const std::string out = dir + "/vdb_" + std::to_string(step) + ".exr";
  const auto r = run("vdb_render", "'" + vdb + "' '" + out + "' " + box.vdb_args(step));
  EXPECT_EQ(r.exit_code, 0) << r.err << r.out;
  return shaft::read_exr(out);
}

TEST(Peer, HomogeneousBoxAgreesWithVdbRender) {
  if (!have_vdb_render()) GTEST_SKIP() << "vdb_render is not on PATH (Debian: libopenvdb-tools)";
  const std::string dir = shaft_test::test_dir();
  const BoxCase box;
  shaft_test::GridSpec g;
  g.voxel_size = box.voxel;
  g.lo = {3, 3, 3};  // not on a leaf boundary: vdb_render drops half a voxel there (docs/peer.md)
  g.hi = {28, 28, 26};
  // Uniform inside, tapering to 0 over the 4 voxels next to each face: the two renderers
  // treat a hard edge differently (vdb_render samples the whole trilinear ramp beyond the
  // last active voxel, shaft only up to that voxel's half-width; docs/peer.md), and the
  // test is about the integrals, not about that convention.
  g.field = [&](const openvdb::Coord& c) {
    const int d = std::min({c.x() - g.lo.x(), g.hi.x() - c.x(), c.y() - g.lo.y(), g.hi.y() - c.y(), c.z() - g.lo.z(),
                            g.hi.z() - c.z()});
    return float(std::min(1.0, d / 4.0));  // 0 on the outermost active voxels
  };
  g.with_direction = false;
  const std::string vdb = dir + "/box.vdb";
  shaft_test::write_grid(vdb, g);

  // vdb_render's error is first order in its steps: Richardson-extrapolate two of them.
  const shaft::ExrImage coarse = vdb_render(dir, vdb, box, 0.2), fine = vdb_render(dir, vdb, box, 0.1);
  shaft::ExrImage ref = fine;
  for (const char* c : {"R", "G", "B"})
    for (size_t i = 0; i < ref.channels[c].size(); ++i)
      ref.channels[c][i] = 2 * fine.channels.at(c)[i] - coarse.channels.at(c)[i];

  shaft_test::write_text(dir + "/scene.json", box.scene_json(vdb, 0.25, 1, 1));
  const auto r = run(SHAFT_RENDER_EXE, "'" + dir + "/scene.json' -o '" + dir + "/shaft.exr' --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const shaft::ExrImage mine = shaft::read_exr(dir + "/shaft.exr");

  const shaft::CompareResult cmp = shaft::compare_images(mine, ref, {}, "shaft", "vdb_render");
  EXPECT_GT(cmp.lit_pixels, 100u);  // the box fills a good part of the frame
  // the fog's tolerance (bench/peer_vdb_render.py AGREE_RMSE, AGREE_BIAS)
  EXPECT_LT(cmp.rel_rmse, 2e-3);
  EXPECT_LT(std::fabs(cmp.rel_bias), 1e-3);
  // and the check can fail: the same box with the light reversed is far off
  BoxCase reversed = box;
  reversed.travel = -box.travel;
  shaft_test::write_text(dir + "/reversed.json", reversed.scene_json(vdb, 0.25, 1, 1));
  const auto r2 = run(SHAFT_RENDER_EXE, "'" + dir + "/reversed.json' -o '" + dir + "/reversed.exr' --quiet");
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  const shaft::CompareResult bad = shaft::compare_exr(dir + "/reversed.exr", dir + "/vdb_0.100000.exr");
  EXPECT_GT(bad.rel_rmse, 0.1);
}

// Issue 12 §6: a hard-edged box of density 1 (what modelling tools and simulators write),
// with no taper. vdb_render integrates the trilinear ramp into the inactive zero voxels
// beyond each face; shaft samples the same full support now. Before, shaft read 0 wherever
// the nearest voxel was inactive and came out ~3% dark (a band at the silhouette black).
TEST(Peer, HardEdgedBoxAgreesWithVdbRender) {
  if (!have_vdb_render()) GTEST_SKIP() << "vdb_render is not on PATH (Debian: libopenvdb-tools)";
  const std::string dir = shaft_test::test_dir();
  const BoxCase box;
  shaft_test::GridSpec g;
  g.voxel_size = box.voxel;
  g.lo = {3, 3, 3};  // not on a leaf boundary: vdb_render drops half a voxel there (docs/peer.md)
  g.hi = {28, 28, 26};
  g.density = 1.0f;
  g.with_direction = false;
  const std::string vdb = dir + "/hard.vdb";
  shaft_test::write_grid(vdb, g);
  const shaft::ExrImage coarse = vdb_render(dir, vdb, box, 0.2), fine = vdb_render(dir, vdb, box, 0.1);
  shaft::ExrImage ref = fine;
  for (const char* c : {"R", "G", "B"})
    for (size_t i = 0; i < ref.channels[c].size(); ++i)
      ref.channels[c][i] = 2 * fine.channels.at(c)[i] - coarse.channels.at(c)[i];
  shaft_test::write_text(dir + "/scene.json", box.scene_json(vdb, 0.25, 1, 1));
  const auto r = run(SHAFT_RENDER_EXE, "'" + dir + "/scene.json' -o '" + dir + "/shaft.exr' --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const shaft::CompareResult cmp = shaft::compare_images(shaft::read_exr(dir + "/shaft.exr"), ref, {}, "shaft", "vdb_render");
  std::printf("hard-edged box vs vdb_render: rel_rmse %.3g, rel_bias %+.3g, lit %zu\n", cmp.rel_rmse, cmp.rel_bias,
              size_t(cmp.lit_pixels));
  EXPECT_GT(cmp.lit_pixels, 100u);
  // Measured: 1.9e-3 RMSE, −7e-5 bias. The RMSE bound is twice the soft box's: at a hard
  // edge vdb_render's two steps differ by 3.7e-3, and the ramp's kinks leave part of that
  // in the Richardson extrapolation. The old reading (0 beyond the last voxel's half-width)
  // was 3.7e-2 RMSE and −2.7e-2 bias against the same reference, ten times these bounds.
  EXPECT_LT(cmp.rel_rmse, 4e-3);
  EXPECT_LT(std::fabs(cmp.rel_bias), 1e-3);
}

}  // namespace

#endif  // SHAFT_RENDER_EXE
