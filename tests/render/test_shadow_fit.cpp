// Shadow maps fitted to the active voxels (docs/render.md "Shadow modes"): a far, isolated
// active voxel stretches the volume's bounds but must not coarsen a directional light's map
// (so the march proves as much darkness as without it), the tiles' dark tests stay exact,
// and RenderCache rebuilds the maps whenever a light field or the fit changes.
#include <cstring>

#include <gtest/gtest.h>

#include "render_fixtures.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// A 32³ dust box (voxel 0.1) under a directional light, half of it in the shadow of a wide
// occluder, seen from −y; k_c = 2 (reach 0.3 world units).
Json fit_scene(const std::string& grid) {
  return {{"version", 1},
          {"camera", {{"from", {1.6, -3.0, 1.0}}, {"to", {1.6, 1.6, 1.2}}, {"fov", 50}, {"resolution", {48, 32}}}},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {0.1, 0.0, -1.0}}, {"intensity", 1.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {-3, -3, 3.5}}, {"max", {1.4, 6, 3.6}}},
                                    {{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {8, 0, 0}}, {"v", {0, 8, 0}},
                                     {"casts_shadow", false}}})},
          {"volume", {{"path", grid}}},
          {"model", {{"neighbours", 2}, {"k_c", 2.0}}},
          {"render", {{"step", 1.0}, {"spp", 1}, {"shadow", "shadow_map"}}}};
}

float field(const openvdb::Coord& c) { return float(((c.x() * 7 + c.y() * 13 + c.z() * 5) % 11) / 10.0); }

class ShadowFit : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.field = field;
    write_grid(dir_ + "/box.vdb", g);
    // One active voxel 27 world units beyond the box along x (off-screen): the bounds grow
    // ~9× along the light plane's axis that follows x.
    g.extra = {openvdb::Coord(300, 16, 16)};
    write_grid(dir_ + "/far1.vdb", g);
    // Four, in four directions.
    g.extra = {openvdb::Coord(300, 16, 16), openvdb::Coord(-300, 16, 16), openvdb::Coord(16, 300, 16),
               openvdb::Coord(16, 16, 250)};
    write_grid(dir_ + "/far4.vdb", g);
  }
  std::string dir_;
};

TEST_F(ShadowFit, FarVoxelsDoNotCoarsenTheMapOrAddSteps) {
  const shaft::Frame base = render_doc(fit_scene("box.vdb"), dir_);
  ASSERT_EQ(base.stats.shadow.size(), 1u);
  EXPECT_NE(base.stats.shadow[0].find("512² orthographic"), std::string::npos) << base.stats.shadow[0];
  for (const char* grid : {"far1.vdb", "far4.vdb"}) {
    const shaft::Frame far = render_doc(fit_scene(grid), dir_);
    // The far voxels get tiles of their own; the box's tile keeps (within the fit's margin
    // of a few voxels, 1.25× at most by construction) the box map's texel. The bounds' map
    // would have a texel ≥ 9× coarser.
    ASSERT_EQ(far.stats.shadow.size(), 1u);
    // far4: the voxel straight above the box (along the light) shares the box's tile.
    EXPECT_NE(far.stats.shadow[0].find(std::string(grid) == "far1.vdb" ? "2 tile(s) fitted" : "4 tile(s) fitted"),
              std::string::npos)
        << far.stats.shadow[0];
    // The far voxels are off-screen: the camera rays march the same box, and with the map's
    // texel within 25 % the dark test proves (nearly) the same samples dark. Steps with a
    // box-fitted map here: 1.13× (far1) and 1.30× (far4), measured with the probe disabled;
    // fitted: 0.995×.
    EXPECT_LE(double(far.stats.steps), 1.05 * double(base.stats.steps)) << grid;
    EXPECT_GE(double(far.stats.steps), 0.95 * double(base.stats.steps)) << grid;
    // And the image is the box's up to the texels' placement at shadow edges.
    double num = 0, den = 0;
    for (size_t i = 0; i < base.rgba.size(); ++i) {
      num += (far.rgba[i] - base.rgba[i]) * double(far.rgba[i] - base.rgba[i]);
      den += double(base.rgba[i]) * base.rgba[i];
    }
    // Measured: 0.018 (far1) and 0.024 (far4) fitted, 0.080 and 0.121 with the bounds' map.
    EXPECT_LT(std::sqrt(num / den), 0.04) << grid;
  }
}

TEST_F(ShadowFit, TiledMapsSkipOnlyDarkSamples) {
  // The tiles' dark tests, like the single map's, skip only samples whose I_o and every I_s
  // are exactly 0: the same pixels with and without the skip.
  Json doc = fit_scene("far4.vdb");
  doc["render"]["skip_dark"] = false;
  const shaft::Frame a = render_doc(doc, dir_);
  doc["render"]["skip_dark"] = true;
  const shaft::Frame b = render_doc(doc, dir_);
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(a.is.data(), b.is.data(), a.is.size() * sizeof(float)));
  EXPECT_LT(b.stats.steps * 1.2, a.stats.steps) << "the tiled map proves (almost) nothing dark";
}

shaft::Frame render_cached(const Json& doc, const std::string& dir, shaft::RenderCache* cache) {
  const shaft::Scene scene = shaft::parse_scene(doc, dir + "/scene.json", dir);
  const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
  const shaft::Geometry geometry(scene.geometry);
  return shaft::render(scene, medium, geometry, shaft::null_progress(), std::nullopt, cache);
}

TEST_F(ShadowFit, CacheRebuildsWhenTheDustMovesInsideFixedBounds) {
  // Two frames with the same bounds (the same far corner voxels) and the dust in different
  // halves: the fit differs, so the second frame must not reuse the first one's tiles (its
  // image is the fresh render's, bit for bit).
  GridSpec g;
  g.field = field;
  g.extra = {openvdb::Coord(300, 16, 16), openvdb::Coord(-300, 16, 16)};
  g.hi = openvdb::Coord(15, 31, 31);
  write_grid(dir_ + "/left.vdb", g);
  g.lo = openvdb::Coord(16, 0, 0);
  g.hi = openvdb::Coord(31, 31, 31);
  write_grid(dir_ + "/right.vdb", g);
  shaft::RenderCache cache;
  render_cached(fit_scene("left.vdb"), dir_, &cache);
  const shaft::Frame cached = render_cached(fit_scene("right.vdb"), dir_, &cache);
  const shaft::Frame fresh = render_cached(fit_scene("right.vdb"), dir_, nullptr);
  EXPECT_EQ(cache.built, 2u);
  EXPECT_EQ(0, std::memcmp(cached.rgba.data(), fresh.rgba.data(), fresh.rgba.size() * sizeof(float)));
  // The same volume again: reused.
  render_cached(fit_scene("right.vdb"), dir_, &cache);
  EXPECT_EQ(cache.reused, 1u);
}

TEST_F(ShadowFit, CacheKeyCoversEveryLightField) {
  // Every field of a light that the resolved scene states (the declarations of
  // light_schema(), the cache key's source), changed alone, rebuilds the lights. A new Light
  // member changes sizeof(Light): declare it in light_schema() (the reader, the EXR header,
  // the replay and the key all follow), then update this.
  static_assert(sizeof(shaft::Light) == 120, "a new Light member: declare it in light_schema(), then update this");
  const Json lights[] = {
      {{"type", "spot"}, {"position", {1.6, 1.6, 6.0}}, {"direction", {0, 0, -1}}, {"cone_angle", 25},
       {"soft_edge", 5}, {"intensity", 20.0}},
      {{"type", "point"}, {"position", {1.6, 1.6, 6.0}}, {"intensity", 20.0}},
      {{"type", "directional"}, {"direction", {0.1, 0.0, -1.0}}, {"intensity", 1.0}, {"distance", 50}}};
  for (const Json& light : lights) {
    Json doc = fit_scene("box.vdb");
    doc["camera"]["resolution"] = {8, 6};
    doc["render"]["shadow_map_size"] = 64;
    doc["lights"][0] = light;
    const shaft::Scene scene = shaft::parse_scene(doc, dir_ + "/scene.json", dir_);
    const Json resolved = shaft::scene_to_json(scene)["lights"][0];
    shaft::RenderCache cache;
    render_cached(doc, dir_, &cache);
    size_t fields = 0;
    for (auto it = resolved.begin(); it != resolved.end(); ++it) {
      if (it.key() == "type") continue;
      Json changed = resolved;
      Json& v = changed[it.key()];
      if (v.is_boolean()) v = !v.get<bool>();
      else if (v.is_number()) v = v.get<double>() + (it.key() == "soft_edge" ? -1.0 : 1.0);
      else if (v.is_array()) v[0] = v[0].get<double>() + (v[0].get<double>() > 0.5 ? -0.25 : 0.25);
      Json d = doc;
      d["lights"][0] = changed;
      const size_t before = cache.built;
      render_cached(d, dir_, &cache);
      EXPECT_EQ(cache.built, before + 1) << light["type"] << "." << it.key() << " left out of the cache key";
      render_cached(doc, dir_, &cache);  // back to the original: rebuilt again
      ++fields;
    }
    EXPECT_GE(fields, 3u) << light["type"];
  }
}

}  // namespace
