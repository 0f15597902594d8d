// Compact directions in the renderer (docs/bake.md "Stored directions"): a hashed bake's
// lookups and paper-model renders are the stored grid's bit for bit; octahedral codes
// decode within their bound and the render differs by less than a stated bound; the
// physical model and is_gain = 0 do not care.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "render_fixtures.h"
#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/io/direction_store.h"
#include "shaft/core/error.h"

namespace {

using namespace shaft_test;
using shaft::Json;

// A 0.6-wide box of dust, voxel 0.02, unit `unit`, seed 3.
Json dust_recipe(double unit, const std::string& model, const std::string& store) {
  Json r = {{"version", 1},
            {"seed", 3},
            {"domain", {{"shape", "box"}, {"min", {-0.3, -0.3, -0.3}}, {"max", {0.3, 0.3, 0.3}}, {"voxel_size", 0.02},
                        {"unit", unit}}},
            {"density", {{"mu", 1.2}, {"sigma", 0.6}}},
            {"direction", {{"model", model}}}};
  if (model != "none") r["direction"]["store"] = store;
  return r;
}

std::string bake_to(const std::string& dir, const std::string& name, const Json& recipe_doc) {
  const shaft::Recipe recipe = shaft::parse_recipe(recipe_doc, dir + "/" + name + ".recipe.json");
  const std::string path = dir + "/" + name + ".vdb";
  shaft::write_baked(recipe, shaft::bake(recipe), path);
  return path;
}

// A spot of light across the box, the camera outside; I_o and I_s on, 4 neighbours.
Json paper_scene(const std::string& vdb, const Json& model) {
  return {{"version", 1},
          {"camera", {{"from", {0.15, -1.6, 0.2}}, {"to", {0.0, 0.0, 0.0}}, {"fov", 30}, {"resolution", {40, 32}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {0.1, 0.2, 1.2}}, {"intensity", 4.0}}})},
          {"volume", {{"path", vdb}}},
          {"model", model},
          {"render", {{"spp", 1}}}};
}

double layer_sum(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += x;
  return s;
}

TEST(CompactDirections, HashedLookupsAreTheStoredGridsBitForBit) {
  const std::string dir = test_dir();
  for (const auto& [unit, model] : std::vector<std::pair<double, std::string>>{
           {0.02, "uniform"}, {0.05, "uniform"}, {0.06, "fibonacci"}}) {
    const std::string g = bake_to(dir, "grid", dust_recipe(unit, model, "grid"));
    const std::string h = bake_to(dir, "hashed", dust_recipe(unit, model, "hashed"));
    shaft::VolumeDesc vg, vh;
    vg.path = g;
    vh.path = h;
    const shaft::Medium mg(vg, true), mh(vh, true);
    EXPECT_EQ(mg.info().direction_store, "grid");
    EXPECT_EQ(mh.info().direction_store, "hashed");
    EXPECT_TRUE(mh.info().has_direction);
    EXPECT_FALSE(mh.info().direction_in_file);
    EXPECT_EQ(mh.info().direction_bytes, 0.0);
    EXPECT_GT(mg.info().direction_bytes, 1.8 * mg.info().density_bytes);  // 12 of 4 bytes, plus fixed node bytes
    const auto sg = mg.make_sampler(), sh = mh.make_sampler();
    size_t n = 0, nonzero = 0;
    // Voxels inside, on and beyond the box's faces (15 voxels each side of 0), with offsets.
    for (int x = -18; x <= 18; x += 1)
      for (int y = -18; y <= 18; y += 3)
        for (int z = -18; z <= 18; z += 2) {
          const shaft::dvec3 p = shaft::dvec3(x + 0.31, y - 0.27, z + 0.4) * 0.02;
          for (const glm::ivec3 off : {glm::ivec3(0), glm::ivec3(1, 0, 0), glm::ivec3(-1, 1, 0), glm::ivec3(1, 1, -1)}) {
            const shaft::dvec3 a = sg->direction(p, off), b = sh->direction(p, off);
            ASSERT_EQ(a, b) << unit << " " << model << " " << x << " " << y << " " << z;
            nonzero += a != shaft::dvec3(0);
            ++n;
          }
          bool active = false;  // after a density lookup (its voxel reused)
          ASSERT_EQ(sg->density(p, true, active), sh->density(p, true, active));
          ASSERT_EQ(sg->direction(p, glm::ivec3(0)), sh->direction(p, glm::ivec3(0)));
          const glm::ivec3 cell = sg->cell(p, unit / 0.02);
          ASSERT_EQ(sg->cell_direction(cell, unit / 0.02), sh->cell_direction(cell, unit / 0.02));
        }
    EXPECT_GT(n, 30000u);
    EXPECT_GT(nonzero, n / 2);
    EXPECT_LT(nonzero, n);  // the zero directions outside the dust were compared too
  }
}

TEST(CompactDirections, HashedPaperRenderIsTheStoredGridsBitForBit) {
  const std::string dir = test_dir();
  for (const double unit : {0.02, 0.05}) {
    const std::string g = bake_to(dir, "grid", dust_recipe(unit, "uniform", "grid"));
    const std::string h = bake_to(dir, "hashed", dust_recipe(unit, "uniform", "hashed"));
    const Json model = {{"neighbours", 4}};
    const shaft::Frame a = render_doc(paper_scene(g, model), dir), b = render_doc(paper_scene(h, model), dir);
    ASSERT_EQ(a.rgba.size(), b.rgba.size());
    EXPECT_GT(layer_sum(a.is), 0.05 * layer_sum(a.io));  // I_s (the directions) is a visible part
    for (size_t i = 0; i < a.rgba.size(); ++i) ASSERT_EQ(a.rgba[i], b.rgba[i]) << unit << " " << i;
    for (size_t i = 0; i < a.is.size(); ++i) ASSERT_EQ(a.is[i], b.is[i]) << unit << " " << i;
  }
}

TEST(CompactDirections, OctahedralRenderIsWithinItsBound) {
  const std::string dir = test_dir();
  const std::string g = bake_to(dir, "grid", dust_recipe(0.02, "gabor", "grid"));
  const std::string o = bake_to(dir, "oct", dust_recipe(0.02, "gabor", "octahedral"));
  shaft::VolumeDesc vg, vo;
  vg.path = g;
  vo.path = o;
  const shaft::Medium mg(vg, true), mo(vo, true);
  EXPECT_EQ(mo.info().direction_store, "octahedral");
  // 4 of 12 bytes a voxel, plus the internal nodes' fixed bytes (large at this size).
  EXPECT_LT(mo.info().direction_bytes, 0.6 * mg.info().direction_bytes);
  const auto sg = mg.make_sampler(), so = mo.make_sampler();
  double worst = 0;
  for (int x = -17; x <= 17; ++x)
    for (int y = -17; y <= 17; y += 2)
      for (int z = -17; z <= 17; z += 2) {
        const shaft::dvec3 p = shaft::dvec3(x, y, z) * 0.02;
        const shaft::dvec3 a = sg->direction(p, glm::ivec3(0)), b = so->direction(p, glm::ivec3(0));
        ASSERT_EQ(a == shaft::dvec3(0), b == shaft::dvec3(0)) << x << " " << y << " " << z;
        if (a != shaft::dvec3(0)) worst = std::max(worst, std::acos(std::min(1.0, glm::dot(a, b))));
      }
  // acos near 1 loses half the digits: 1e-7 of slack on the bound.
  EXPECT_LE(worst, shaft::octahedral::max_error_radians() + 1e-7);
  // The image: each neighbour particle moves by D·θ ≤ 7 units · 6.5e-5 = 4.6e-4 units, far
  // below a voxel, so the shadow lookups and the phase barely change. Stated bound: every
  // pixel within 1e-3 relative of the grid's render (measured ~1e-5).
  const Json model = {{"neighbours", 4}};
  const shaft::Frame a = render_doc(paper_scene(g, model), dir), b = render_doc(paper_scene(o, model), dir);
  double max_rel = 0, diff = 0;
  for (size_t i = 0; i < a.rgba.size(); ++i) {
    if (i % 4 == 3) continue;
    diff += std::fabs(double(a.rgba[i]) - b.rgba[i]);
    if (a.rgba[i] > 1e-4f) max_rel = std::max(max_rel, std::fabs(double(a.rgba[i]) - b.rgba[i]) / a.rgba[i]);
  }
  EXPECT_LT(max_rel, 1e-3);
  EXPECT_GT(layer_sum(a.is), 0.05 * layer_sum(a.io));
  std::printf("octahedral vs grid: max relative pixel difference %.3g, sum |diff| %.3g\n", max_rel, diff);
}

TEST(CompactDirections, WithoutDirectionsTheModelsThatDoNotReadThemAreUnchanged) {
  const std::string dir = test_dir();
  const std::string g = bake_to(dir, "grid", dust_recipe(0.02, "uniform", "grid"));
  const std::string h = bake_to(dir, "hashed", dust_recipe(0.02, "uniform", "hashed"));
  for (const Json& model : {Json{{"name", "physical"}}, Json{{"is_gain", 0.0}}}) {
    const shaft::Frame a = render_doc(paper_scene(g, model), dir), b = render_doc(paper_scene(h, model), dir);
    for (size_t i = 0; i < a.rgba.size(); ++i) ASSERT_EQ(a.rgba[i], b.rgba[i]) << model.dump() << " " << i;
  }
  // A file with neither a direction grid nor hashed metadata: the error says both.
  const std::string none = bake_to(dir, "none", dust_recipe(0.02, "none", "auto"));
  shaft::VolumeDesc vd;
  vd.path = none;
  try {
    const shaft::Medium m(vd, true);
    ADD_FAILURE();
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no hashed directions recorded"), std::string::npos) << e.what();
  }
}

}  // namespace
