// Shared fixtures of the render tests: tiny hand-built grids written as real .vdb files,
// scene files on disk, and an in-process render.
#pragma once

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include "shaft/hash.h"
#include "shaft/geometry.h"
#include "shaft/medium.h"
#include "shaft/progress.h"
#include "shaft/render.h"
#include "shaft/scene.h"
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
};

/// A unit vector uniform on the sphere from the hash of the voxel (z = 2u − 1, φ = 2πv).
inline openvdb::Vec3s hashed_direction(int x, int y, int z) {
  const uint64_t h = shaft::cell_hash(shaft::pack_coord(x, y, z), shaft::Channel::kDirection, 0);
  const double zc = 2 * shaft::unit_double(h) - 1, phi = 2 * M_PI * shaft::unit_double(shaft::mix64(h));
  const double r = std::sqrt(std::max(0.0, 1 - zc * zc));
  return openvdb::Vec3s(float(r * std::cos(phi)), float(r * std::sin(phi)), float(zc));
}

/// Writes a box of active voxels (and unit directions from the hash) to `path`.
inline void write_grid(const std::string& path, const GridSpec& s) {
  openvdb::initialize();
  auto xf = openvdb::math::Transform::createLinearTransform(s.voxel_size);
  auto density = openvdb::FloatGrid::create(0.f);
  density->setName(s.density_name);
  density->setGridClass(openvdb::GRID_FOG_VOLUME);
  density->setTransform(xf);
  auto dir = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
  dir->setName(s.direction_name);
  dir->setTransform(xf);
  auto da = density->getAccessor();
  auto va = dir->getAccessor();
  for (int x = s.lo.x(); x <= s.hi.x(); ++x)
    for (int y = s.lo.y(); y <= s.hi.y(); ++y)
      for (int z = s.lo.z(); z <= s.hi.z(); ++z) {
        const openvdb::Coord c(x, y, z);
        da.setValue(c, s.field ? s.field(c) : s.density);
        if (s.with_direction) {
          va.setValue(c, hashed_direction(x, y, z));
        }
      }
  openvdb::GridPtrVec grids{density};
  if (s.with_direction) grids.push_back(dir);
  openvdb::io::File(path).write(grids);
}

/// Renders a scene document in-process (relative paths resolve against `dir`).
inline shaft::Frame render_doc(const shaft::Json& doc, const std::string& dir, shaft::Scene* out_scene = nullptr) {
  const shaft::Scene scene = shaft::parse_scene(doc, dir + "/scene.json", dir);
  const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
  const shaft::Geometry geometry(scene.geometry);
  if (out_scene) *out_scene = scene;
  return shaft::render(scene, medium, geometry, shaft::null_progress());
}

inline bool all_finite(const shaft::Frame& f) {
  for (const auto* v : {&f.rgba, &f.io, &f.is, &f.depth, &f.steps})
    for (float x : *v)
      if (!std::isfinite(x)) return false;
  return f.stats.nonfinite == 0;
}

}  // namespace shaft_test
