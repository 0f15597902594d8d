// Presets are ordered: on a small shadowed scene the error against the `reference` render
// falls from draft to preview to final, and the reference against itself is exactly 0
// (docs/trade.md measures the same on the bundled scenes, with times).
#include <gtest/gtest.h>

#include "render_fixtures.h"
#include "shaft/io/compare.h"
#include "shaft/io/image_io.h"

namespace {

using namespace shaft_test;

// 16³ voxels of 0.1 with a hashed density in [0.2, 0.8] (so the density filter matters),
// a spot from above half-blocked by a slab well outside the neighbour reach (so the
// shadow knobs matter), a floor that does not cast, a camera from the side at 24×16.
shaft::Json small_scene() {
  return shaft::Json::parse(R"({
    "version": 1,
    "camera": {"from": [0.8, -2.6, 1.1], "to": [0.8, 0.8, 0.7], "fov": 45, "resolution": [24, 16]},
    "lights": [{"type": "spot", "position": [0.8, 0.8, 4.0], "direction": [0, 0, -1], "cone_angle": 25,
                "soft_edge": 3, "intensity": 6.0}],
    "geometry": [{"type": "box", "min": [-1.0, -1.0, 2.6], "max": [0.85, 2.6, 2.65]},
                 {"type": "quad", "corner": [-1, -1, -0.05], "u": [3.6, 0, 0], "v": [0, 3.6, 0],
                  "casts_shadow": false}],
    "volume": {"path": "grid.vdb"}
  })");
}

shaft::Frame render_preset(const std::string& dir, const std::string& preset) {
  shaft::SceneOptions so;
  so.preset = preset;
  // The reference's fine Sun05 tables take seconds to build (more under ASan); the default
  // table is ~1e-4 off in G0, far below the differences between presets.
  so.overrides = {"render.sun05=table"};
  const shaft::Scene scene = shaft::parse_scene(small_scene(), dir + "/scene.json", dir, so);
  const shaft::Medium medium(scene.volume, true);
  const shaft::Geometry geometry(scene.geometry);
  return shaft::render(scene, medium, geometry, shaft::null_progress());
}

TEST(Presets, ErrorFallsFromDraftToFinalAndReferenceIsExact) {
  const std::string dir = test_dir();
  GridSpec g;
  g.lo = openvdb::Coord(0, 0, 0);
  g.hi = openvdb::Coord(15, 15, 15);
  g.field = [](const openvdb::Coord& c) {
    const uint64_t h = shaft::cell_hash(shaft::pack_coord(c.x(), c.y(), c.z()), shaft::Channel::kDirection, 7);
    return float(0.2 + 0.6 * shaft::unit_double(h));
  };
  write_grid(dir + "/grid.vdb", g);

  std::map<std::string, double> err;
  const std::string ref = dir + "/reference.exr";
  shaft::write_exr(ref, render_preset(dir, "reference"), {});
  for (const std::string preset : {"draft", "preview", "final"}) {
    const shaft::Frame f = render_preset(dir, preset);
    ASSERT_TRUE(all_finite(f)) << preset;
    shaft::write_exr(dir + "/" + preset + ".exr", f, {});
    const shaft::CompareResult r = shaft::compare_exr(dir + "/" + preset + ".exr", ref);
    EXPECT_GT(r.lit_pixels, 50u) << preset;  // the comparison sees the shaft, not a few pixels
    err[preset] = r.rel_rmse;
  }
  EXPECT_GT(err["draft"], err["preview"]);
  EXPECT_GT(err["preview"], err["final"]);
  EXPECT_GT(err["final"], 0.0);
  // The reference's own error is 0 by construction (renders are a pure function of the
  // scene and seed, tests/render/test_render.cpp; a second reference render would double the cost).
  const shaft::CompareResult self = shaft::compare_exr(ref, ref);
  EXPECT_EQ(self.rel_rmse, 0.0);
  EXPECT_EQ(self.max_err, 0.0);
  RecordProperty("draft", std::to_string(err["draft"]));
  RecordProperty("preview", std::to_string(err["preview"]));
  RecordProperty("final", std::to_string(err["final"]));
}

}  // namespace
