// Shared fixtures of the render tests: tiny hand-built grids written as real .vdb files,
// scene files on disk, and an in-process render.
#pragma once

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <openvdb/Types.h>

#include "shaft/core/hash.h"
#include "shaft/core/progress.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/render.h"
#include "shaft/render/scene.h"
#include "tool_runner.h"

namespace shaft_test {

namespace fs = std::filesystem;

/// A fresh directory for one test under the build tree.
inline std::string test_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  fs::path dir = fs::path(SHAFT_BUILD_DIR) / "test_output" / (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

struct GridSpec {
  double voxel_size = 0.1;
  openvdb::Coord lo{0, 0, 0}, hi{31, 31, 31};  ///< inclusive voxel range
  float density = 0.5f;
  bool with_direction = true;
  std::string density_name = "density", direction_name = "direction";
  /// d̄ per voxel; when set, overrides `density`.
  std::function<float(const openvdb::Coord&)> field;
  /// The direction per voxel; when set, overrides the hashed unit vectors.
  std::function<openvdb::Vec3s(const openvdb::Coord&)> direction_field;
  /// Further active voxels outside the box (d̄ = `density`, direction +z).
  std::vector<openvdb::Coord> extra;
  /// A `velocity` Vec3SGrid (world units/s), active over [velocity_lo, velocity_hi], when set.
  std::function<openvdb::Vec3s(const openvdb::Coord&)> velocity;
  openvdb::Coord velocity_lo{0, 0, 0}, velocity_hi{0, 0, 0};
};

/// A unit vector uniform on the sphere from the hash of the voxel (z = 2u − 1, φ = 2πv).
openvdb::Vec3s hashed_direction(int x, int y, int z);

/// Writes a box of active voxels (and unit directions from the hash) to `path`.
/// Defined in render_fixtures.cpp: OpenVDB's grid and file templates are instantiated once
/// for the whole suite instead of in every test file (half of each one's compile time).
void write_grid(const std::string& path, const GridSpec& s);

/// A test whose folder dir_ holds box.vdb: the default GridSpec's box with a striped d̄ in
/// {0, 0.1, ..., 1} (neighbouring voxels differ, so any change of lookup shows).
class StripedBoxTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.field = [](const openvdb::Coord& c) { return float(((c.x() * 7 + c.y() * 13 + c.z() * 5) % 11) / 10.0); };
    write_grid(dir_ + "/box.vdb", g);
  }
  std::string dir_;
};

/// Renders a scene document in-process (relative paths resolve against `dir`).
inline shaft::Frame render_doc(const shaft::Json& doc, const std::string& dir, shaft::Scene* out_scene = nullptr) {
  const shaft::Scene scene = shaft::parse_scene(doc, dir + "/scene.json", dir);
  const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model), scene.camera.shutter_is_open());
  const shaft::Geometry geometry(scene.geometry);
  if (out_scene) *out_scene = scene;
  return shaft::render(scene, medium, geometry, shaft::null_progress());
}

// Every value finite; depth.Z is finite and ≥ 0 where a surface was hit (A > 0) and +inf
// exactly where none was (A = 0), the compositing convention.
inline bool all_finite(const shaft::Frame& f) {
  for (const auto* v : {&f.rgba, &f.io, &f.is, &f.steps})
    for (float x : *v)
      if (!std::isfinite(x)) return false;
  for (size_t i = 0; i < f.depth.size(); ++i) {
    const bool hit = f.rgba[i * 4 + 3] > 0;
    if (hit ? !(std::isfinite(f.depth[i]) && f.depth[i] >= 0) : !(std::isinf(f.depth[i]) && f.depth[i] > 0)) return false;
  }
  return f.stats.nonfinite == 0;
}

}  // namespace shaft_test
