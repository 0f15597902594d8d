// The physical model's light volume on a grid whose particle cells are larger than its voxels
// (issue 29): render.light_volume_unit "particle" counts the cell and the column samples in
// particle cells there. Checked against the marched transmittance (an independent
// computation: a shadow ray through the grid at every sample, no volume) and against the
// volume counted in voxels; off (bit for bit) where the grid records no coarser field.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "render_fixtures.h"
#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/render/light_volume.h"
#include "shaft/render/lights.h"

namespace {

using shaft::Json;
using namespace shaft_test;

constexpr double kUnit = 0.06;
// Measured (2026-12-25): U/3 counted in U against U, 0.0151 / 0.0135 (cell 1) and 0.1261 / 0.1033
// (cell 4): ratios 1.12 and 1.22, left from the camera march (half a voxel: finer at U/3) and
// the domain edges, which the finer bake draws a voxel sharper.
constexpr double kErrorRatio = 1.35, kErrorFloor = 0.002;

// 15³ particle cells of kUnit at `voxel`; no directions (the physical model reads none).
std::string bake_cells(const std::string& dir, const std::string& name, double voxel) {
  const Json doc = {{"version", 1},
                    {"seed", 5},
                    {"domain", {{"shape", "box"}, {"min", {-7.5 * kUnit, -7.5 * kUnit, -7.5 * kUnit}},
                                {"max", {7.5 * kUnit, 7.5 * kUnit, 7.5 * kUnit}}, {"voxel_size", voxel},
                                {"unit", kUnit}}},
                    {"density", {{"mu", 1.2}, {"sigma", 0.6}}},
                    {"direction", {{"model", "none"}}}};
  const shaft::Recipe recipe = shaft::parse_recipe(doc, dir + "/" + name + ".recipe.json");
  const std::string path = dir + "/" + name + ".vdb";
  shaft::write_baked(recipe, shaft::bake(recipe, shaft::null_progress()), path);
  return path;
}

// The sun from above and aside, the camera outside: the dust shadows itself.
Json scene_for(const std::string& vdb, const std::string& transmittance, const std::string& unit, double cell) {
  return {{"version", 1},
          {"camera", {{"from", {0.3, -2.2, 0.5}}, {"to", {0.0, 0.0, 0.0}}, {"fov", 30}, {"resolution", {48, 40}}}},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {0.3, 0.4, -1.0}}, {"intensity", 3.0}}})},
          {"volume", {{"path", vdb}}},
          {"model", {{"name", "physical"}, {"density_scale", 4.0}}},
          {"render", {{"step", 0.5}, {"transmittance", transmittance}, {"light_volume_cell", cell},
                      {"light_volume_unit", unit}, {"min_transmittance", 0.0}}}};
}

// rel. RMSE of a against b over the pixels b lights above 1 % of its brightest (RGB).
double lit_rel_rmse(const shaft::Frame& a, const shaft::Frame& b, int* lit_out = nullptr) {
  const size_t n = b.rgba.size() / 4;
  double y_max = 0;
  for (size_t i = 0; i < n; ++i) y_max = std::max(y_max, 0.2126 * b.rgba[4 * i] + 0.7152 * b.rgba[4 * i + 1] + 0.0722 * b.rgba[4 * i + 2]);
  double num = 0, den = 0;
  int lit = 0;
  for (size_t i = 0; i < n; ++i) {
    const double y = 0.2126 * b.rgba[4 * i] + 0.7152 * b.rgba[4 * i + 1] + 0.0722 * b.rgba[4 * i + 2];
    if (!(y > 0.01 * y_max)) continue;
    ++lit;
    for (int c = 0; c < 3; ++c) {
      num += std::pow(double(a.rgba[4 * i + c]) - b.rgba[4 * i + c], 2);
      den += std::pow(double(b.rgba[4 * i + c]), 2);
    }
  }
  if (lit_out) *lit_out = lit;
  return den > 0 ? std::sqrt(num / den) : 0;
}

bool same_pixels(const shaft::Frame& a, const shaft::Frame& b) {
  return a.rgba == b.rgba;
}

TEST(LightVolumeUnit, CellFollowsTheParticleCellOnlyWhereTheGridRecordsACoarserField) {
  const std::string dir = test_dir();
  const std::string fine = bake_cells(dir, "fine", kUnit / 3);
  shaft::VolumeDesc vd;
  vd.path = fine;
  const shaft::Medium medium(vd, false);
  EXPECT_TRUE(medium.info().trilinear_field);
  EXPECT_NEAR(medium.info().unit_voxels, 3.0, 1e-12);
  shaft::RenderParams render;
  render.light_volume_cell = 1.0;
  shaft::LightVolumeOptions vo = shaft::light_volume_options(render, medium.info());
  EXPECT_DOUBLE_EQ(vo.cell, kUnit);
  EXPECT_DOUBLE_EQ(vo.sample, 0.5 * kUnit);
  render.light_volume_unit = shaft::LightVolumeUnit::kVoxel;
  vo = shaft::light_volume_options(render, medium.info());
  EXPECT_DOUBLE_EQ(vo.cell, medium.info().voxel_size);
  EXPECT_DOUBLE_EQ(vo.sample, 0.5 * medium.info().voxel_size);
  // A grid that records no unit (written by another tool): the voxel, whatever the key says.
  GridSpec g;
  g.with_direction = false;
  g.voxel_size = 0.02;
  g.hi = openvdb::Coord(15);
  g.field = [](const openvdb::Coord& c) { return 0.3f + 0.05f * float((c.x() + 2 * c.y() + 3 * c.z()) % 7); };
  write_grid(dir + "/foreign.vdb", g);
  vd.path = dir + "/foreign.vdb";
  const shaft::Medium foreign(vd, false);
  render.light_volume_unit = shaft::LightVolumeUnit::kParticle;
  vo = shaft::light_volume_options(render, foreign.info());
  EXPECT_DOUBLE_EQ(vo.cell, 0.02);
  EXPECT_DOUBLE_EQ(vo.sample, 0.01);
}

TEST(LightVolumeUnit, UnitEqualToTheVoxelRendersBitForBitAsVoxels) {
  const std::string dir = test_dir();
  const std::string grid = bake_cells(dir, "same", kUnit);  // unit = voxel: the feature is off
  const shaft::Frame p = render_doc(scene_for(grid, "volume", "particle", 1.0), dir);
  const shaft::Frame v = render_doc(scene_for(grid, "volume", "voxel", 1.0), dir);
  ASSERT_TRUE(all_finite(p));
  EXPECT_TRUE(same_pixels(p, v));
}

// At voxel = U/3 the volume counted in particle cells holds 27× fewer nodes and takes 3×
// fewer samples a column than one counted in voxels. Its error against the marched
// transmittance (shadow rays at a quarter voxel: no volume) is the error the same volume
// makes at the bake of voxel = U, where particle cells are voxels: the field changes only at
// U, so counting the volume in U keeps what the preset gives at unit voxels.
TEST(LightVolumeUnit, ParticleCellsKeepTheVolumesErrorAtUnitVoxels) {
  const std::string dir = test_dir();
  const std::string third = bake_cells(dir, "third", kUnit / 3), unit = bake_cells(dir, "unit", kUnit);
  for (const double cell : {1.0, 4.0}) {
    SCOPED_TRACE("light_volume_cell " + std::to_string(cell));
    const shaft::Frame march = render_doc(scene_for(third, "march", "voxel", 0.25), dir);
    const shaft::Frame particle = render_doc(scene_for(third, "volume", "particle", cell), dir);
    const shaft::Frame voxel = render_doc(scene_for(third, "volume", "voxel", cell), dir);
    const shaft::Frame unit_march = render_doc(scene_for(unit, "march", "voxel", 0.25), dir);
    const shaft::Frame unit_volume = render_doc(scene_for(unit, "volume", "voxel", cell), dir);
    ASSERT_TRUE(all_finite(particle));
    int lit = 0;
    const double e_particle = lit_rel_rmse(particle, march, &lit), e_voxel = lit_rel_rmse(voxel, march);
    const double e_unit = lit_rel_rmse(unit_volume, unit_march);
    std::printf("light volume unit, cell %g: rel. RMSE over %d lit pixels vs the march: voxel U/3 counted in U %.4f, "
                "in voxels %.4f; voxel U %.4f\n",
                cell, lit, e_particle, e_voxel, e_unit);
    ASSERT_GT(lit, 500);
    EXPECT_FALSE(same_pixels(particle, voxel));  // the key is on here
    EXPECT_LT(e_voxel, e_particle);               // finer cells do better, as they should
    EXPECT_LT(e_particle, kErrorRatio * e_unit + kErrorFloor);
  }
}

}  // namespace
