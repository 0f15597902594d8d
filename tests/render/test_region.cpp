// Region renders (the tiles of a farm render): the tile grid partitions the frame, region
// parsing refuses what is not a part of the frame, and every pixel of a region render is
// bit-identical to the same pixel of the full render, for both models and every preset.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "render_fixtures.h"
#include "shaft/core/error.h"
#include "shaft/render/region.h"
#include "shaft/render/render.h"

namespace {

using shaft::Json;
using shaft::PixelRegion;
using namespace shaft_test;

TEST(TileRegion, TilesPartitionTheFrameExactly) {
  // Brute force: every pixel in exactly one tile, for awkward sizes and counts.
  for (int w : {1, 7, 64, 641})
    for (int h : {1, 5, 36, 359})
      for (int n : {1, 2, 3, 4, 6, 7, 12, 16}) {
        const shaft::TileGrid g = shaft::tile_grid(n, w, h);
        if (g.columns > w || g.rows > h) {
          EXPECT_THROW(shaft::tile_region(0, n, w, h), shaft::InputError) << w << "x" << h << " / " << n;
          continue;
        }
        std::vector<int> count(size_t(w) * h, 0);
        for (int i = 0; i < n; ++i) {
          const PixelRegion r = shaft::tile_region(i, n, w, h);
          ASSERT_GT(r.width(), 0);
          ASSERT_GT(r.height(), 0);
          for (int y = r.y0; y < r.y1; ++y)
            for (int x = r.x0; x < r.x1; ++x) ++count[size_t(y) * w + x];
        }
        for (int c : count) ASSERT_EQ(c, 1) << w << "x" << h << " / " << n;
      }
}

TEST(TileRegion, GridIsClosestToSquare) {
  EXPECT_EQ(shaft::tile_grid(4, 1920, 1080).columns, 2);
  EXPECT_EQ(shaft::tile_grid(16, 1920, 1080).columns, 4);
  EXPECT_EQ(shaft::tile_grid(2, 1920, 1080).columns, 2);  // wide frame: side by side
  EXPECT_EQ(shaft::tile_grid(2, 100, 400).rows, 2);        // tall frame: stacked
  EXPECT_EQ(shaft::tile_grid(7, 100, 100).columns * shaft::tile_grid(7, 100, 100).rows, 7);
}

TEST(TileRegion, ParsingRefusesWhatIsNotPartOfTheFrame) {
  EXPECT_EQ(shaft::parse_region("1,2,30,40", 64, 48), (PixelRegion{1, 2, 30, 40}));
  EXPECT_EQ(shaft::parse_region("0,0,64,48", 64, 48), shaft::full_region(64, 48));
  for (const char* bad : {"", "1,2,3", "1,2,3,4,5", "a,0,4,4", "0,0,65,4", "4,0,4,4", "5,0,4,4", "-1,0,4,4", "0,0,4,49",
                          "1.5,0,4,4", "0,0,4,4x"})
    EXPECT_THROW(shaft::parse_region(bad, 64, 48), shaft::InputError) << bad;
  EXPECT_EQ(shaft::parse_tile("3/4", 64, 48), (PixelRegion{32, 24, 64, 48}));
  for (const char* bad : {"4/4", "-1/4", "0/0", "1", "1/2/3", "a/4", "1/x"})
    EXPECT_THROW(shaft::parse_tile(bad, 64, 48), shaft::InputError) << bad;
  try {
    shaft::parse_region("0,0,65,4", 64, 48);
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("64×48"), std::string::npos) << e.what();
  }
}

// A spot light shadowed by two slats over a box of varying dust, a floor: every term of
// both models (I_o, I_s, shadow maps, surfaces, the physical light volume) shows up.
Json region_scene(const std::string& model, const std::string& preset) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -3.0, 1.0}}, {"to", {1.6, 1.6, 1.2}}, {"fov", 50}, {"resolution", {37, 23}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {1.6, 1.6, 6.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 25}, {"soft_edge", 5}, {"intensity", 20.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {1.0, -1, 4.0}}, {"max", {1.3, 4, 4.05}}},
                                    {{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {8, 0, 0}}, {"v", {0, 8, 0}},
                                     {"casts_shadow", false}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"name", model}}},
          {"render", {{"preset", preset}}}};
}

shaft::Frame render_region(const Json& doc, const std::string& dir, const std::optional<PixelRegion>& region,
                           const shaft::PixelLattice& lattice = {}) {
  shaft::SceneOptions so;
  so.overrides = {"render.spp=3"};  // applied after the preset: more than one sample everywhere
  const shaft::Scene scene = shaft::parse_scene(doc, dir + "/scene.json", dir, so);
  EXPECT_EQ(scene.render.spp, 3);
  const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
  const shaft::Geometry geometry(scene.geometry);
  return shaft::render(scene, medium, geometry, shaft::null_progress(), region, nullptr, lattice);
}

// Pixel (x, y) of `part` (a region render) against the same pixel of `full`, every layer.
void expect_same_pixels(const shaft::Frame& full, const shaft::Frame& part, const std::string& what) {
  ASSERT_EQ(part.full_width, full.width);
  ASSERT_EQ(part.full_height, full.height);
  size_t differing = 0;
  for (int y = 0; y < part.height; ++y)
    for (int x = 0; x < part.width; ++x) {
      const size_t p = size_t(y) * part.width + x, f = size_t(y + part.y0) * full.width + (x + part.x0);
      differing += std::memcmp(&part.rgba[p * 4], &full.rgba[f * 4], 4 * sizeof(float)) != 0;
      differing += std::memcmp(&part.io[p * 3], &full.io[f * 3], 3 * sizeof(float)) != 0;
      differing += std::memcmp(&part.is[p * 3], &full.is[f * 3], 3 * sizeof(float)) != 0;
      differing += std::memcmp(&part.depth[p], &full.depth[f], sizeof(float)) != 0;
      differing += std::memcmp(&part.steps[p], &full.steps[f], sizeof(float)) != 0;
    }
  EXPECT_EQ(differing, 0u) << what;
}

class RegionRender : public StripedBoxTest {};

TEST_F(RegionRender, BitIdenticalToTheFullRenderForBothModelsAndEveryPreset) {
  for (const char* model : {"shaft", "physical"})
    for (const std::string& preset : shaft::preset_names()) {
      const Json doc = region_scene(model, preset);
      const shaft::Frame full = render_region(doc, dir_, std::nullopt);
      double sum = 0;
      for (float v : full.rgba) sum += v;
      ASSERT_GT(sum, 0) << model << " " << preset << ": a black frame tests nothing";
      const std::string what = std::string(model) + " " + preset;
      // A tile of the 2×2 grid, an odd rectangle, the last pixel.
      for (const PixelRegion& r :
           {shaft::tile_region(3, 4, 37, 23), PixelRegion{3, 5, 17, 11}, PixelRegion{36, 22, 37, 23}}) {
        const shaft::Frame part = render_region(doc, dir_, r);
        ASSERT_EQ(part.width, r.width());
        ASSERT_EQ(part.height, r.height());
        ASSERT_EQ(part.x0, r.x0);
        ASSERT_EQ(part.y0, r.y0);
        ASSERT_EQ(part.rgba.size(), r.pixels() * 4);
        expect_same_pixels(full, part, what + " " + r.text());
      }
    }
}

TEST_F(RegionRender, ATileOfEmptySkyIsRenderedNotRefused) {
  // The camera-sees-volume check looks at the whole frame: a tile without dust is valid.
  Json doc = region_scene("shaft", "draft");
  const shaft::Frame full = render_region(doc, dir_, std::nullopt);
  const shaft::Frame corner = render_region(doc, dir_, PixelRegion{0, 0, 2, 2});
  expect_same_pixels(full, corner, "corner");
  EXPECT_THROW(render_region(doc, dir_, PixelRegion{0, 0, 38, 2}), shaft::InputError);
  EXPECT_THROW(render_region(doc, dir_, PixelRegion{4, 0, 4, 2}), shaft::InputError);
}

// A progressive render's levels (the Python module's render(progressive=f)): every 4th
// pixel from (2, 2), then the every-2nd pixels from (0, 0) it skipped, then the rest, merged,
// are the full render bit for bit with its counts; and so is step 3 (odd) from (1, 1).
TEST_F(RegionRender, LatticeLevelsMergedAreTheFullRender) {
  using shaft::PixelLattice;
  for (const char* model : {"shaft", "physical"})
    for (const std::string preset : {"draft", "preview"}) {
      const Json doc = region_scene(model, preset);
      const shaft::Frame full = render_region(doc, dir_, std::nullopt);
      const std::string what = std::string(model) + " " + preset;
      for (const std::vector<PixelLattice>& levels :
           {std::vector<PixelLattice>{{4, 2, 0, 0}, {2, 0, 4, 2}, {1, 0, 2, 0}}, {{3, 1, 0, 0}, {1, 0, 3, 1}}}) {
        shaft::Frame last = render_region(doc, dir_, std::nullopt, levels[0]);
        // The first level is every step-th pixel of the full frame, a picture of its own.
        ASSERT_EQ(last.width, (37 - levels[0].phase + levels[0].step - 1) / levels[0].step);
        ASSERT_EQ(last.full_width, last.width);
        for (int y = 0; y < last.height; ++y)
          for (int x = 0; x < last.width; ++x) {
            const size_t p = size_t(y) * last.width + x;
            const size_t f = size_t(levels[0].phase + y * levels[0].step) * full.width + levels[0].phase + x * levels[0].step;
            ASSERT_EQ(std::memcmp(&last.rgba[p * 4], &full.rgba[f * 4], 4 * sizeof(float)), 0) << what;
          }
        for (size_t k = 1; k < levels.size(); ++k) {
          shaft::Frame next = render_region(doc, dir_, std::nullopt, levels[k]);
          shaft::merge_lattice(next, levels[k], last, levels[k - 1]);
          last = std::move(next);
        }
        expect_same_pixels(full, last, what + " levels from step " + std::to_string(levels[0].step));
        EXPECT_EQ(last.stats.pixels, full.stats.pixels) << what;
        EXPECT_EQ(last.stats.camera_rays, full.stats.camera_rays) << what;
        EXPECT_EQ(last.stats.steps, full.stats.steps) << what;
        EXPECT_EQ(last.stats.shadow_queries, full.stats.shadow_queries) << what;
      }
    }
}

TEST_F(RegionRender, LatticesThatAreNotPartOfTheFrameAreRefused) {
  const Json doc = region_scene("shaft", "draft");
  using shaft::PixelLattice;
  for (const PixelLattice& bad : {PixelLattice{4, 4, 0, 0}, PixelLattice{0, 0, 0, 0}, PixelLattice{2, -1, 0, 0},
                                  PixelLattice{64, 40, 0, 0}})
    EXPECT_THROW(render_region(doc, dir_, std::nullopt, bad), shaft::InputError) << bad.step << " " << bad.phase;
  EXPECT_THROW(render_region(doc, dir_, PixelRegion{0, 0, 4, 4}, PixelLattice{2, 0, 0, 0}), shaft::InputError);
  // merge_lattice: only the lattice the finer one skipped.
  const shaft::Frame coarse = render_region(doc, dir_, std::nullopt, {4, 2, 0, 0});
  shaft::Frame fine = render_region(doc, dir_, std::nullopt, {2, 0, 4, 2});
  EXPECT_THROW(shaft::merge_lattice(fine, {2, 0, 4, 2}, coarse, {4, 1, 0, 0}), shaft::InputError);
  EXPECT_THROW(shaft::merge_lattice(fine, {2, 1, 4, 2}, coarse, {4, 2, 0, 0}), shaft::InputError);
  EXPECT_NO_THROW(shaft::merge_lattice(fine, {2, 0, 4, 2}, coarse, {4, 2, 0, 0}));
}

}  // namespace
