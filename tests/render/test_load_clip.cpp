// render.load_clip (issue 29, "read on demand"): the loader reads only the leaf nodes the
// render can read (the camera's rays, and with the physical model the paths toward the
// lights) and the image is bit for bit the one of a full load. Each test also shows the
// clip does something: few leaves read, or a smaller region (frustum only, the frame's
// instant only) that renders a different image.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <optional>

#include "render_fixtures.h"
#include "shaft/render/load_region.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// A long slab of dust, 512 × 64 × 32 voxels of 0.05 (25.6 × 3.2 × 1.6 world units, 2048
// leaves), its d̄ varying from voxel to voxel.
void write_slab(const std::string& path, bool with_direction, bool moving = false) {
  GridSpec g;
  g.voxel_size = 0.05;
  g.hi = openvdb::Coord(511, 63, 31);
  g.with_direction = with_direction;
  g.field = [](const openvdb::Coord& c) {
    return float(0.45 + 0.4 * std::sin(0.37 * c.x()) * std::cos(0.23 * c.y() + 0.11 * c.z()));
  };
  if (moving) {  // drifting toward −x at 200 units/s: over a shutter of ±¼ frame at 24 frames/s a sample reads dust up to 2.1 away
    g.velocity = [](const openvdb::Coord&) { return openvdb::Vec3s(-200.f, 0.f, 0.f); };
    g.velocity_lo = g.lo;
    g.velocity_hi = g.hi;
  }
  write_grid(path, g);
}

// A camera looking at the slab's x ≈ 0 … 2.5 end, the rest of it off screen.
Json slab_doc(const std::string& model) {
  Json doc{{"version", 1},
           {"camera", {{"from", {1.0, -4.0, 0.8}}, {"to", {1.0, 1.6, 0.8}}, {"fov", 20}, {"resolution", {40, 30}}}},
           {"lights", Json::array({{{"type", "directional"}, {"direction", {0.0, 0.3, -1.0}}, {"intensity", 3.0}}})},
           {"volume", {{"path", "slab.vdb"}}},
           {"model", {{"name", model}}},
           {"render", {{"step", 1.0}, {"density_filter", "trilinear"}}}};
  if (model == "physical") doc["model"]["density_scale"] = 2.0;
  return doc;
}

struct Shot {
  shaft::Frame frame;
  shaft::MediumInfo info;
};

// The scene rendered (keys applied at `frame` when ≥ 0) with the grid loaded through `clip`
// (none: every leaf), over `pixels` (none: the whole image).
Shot shoot(const shaft::Scene& scene, const shaft::LoadRegion* clip,
           const std::optional<shaft::PixelRegion>& pixels = std::nullopt) {
  const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model), scene.camera.shutter_is_open(), clip);
  const shaft::Geometry geometry(scene.geometry);
  return {shaft::render(scene, medium, geometry, shaft::null_progress(), pixels), medium.info()};
}

shaft::Scene scene_of(const Json& doc, const std::string& dir, int64_t frame = -1) {
  shaft::Scene s = shaft::parse_scene(doc, dir + "/scene.json", dir);
  if (frame >= 0) shaft::apply_keys(s, frame);
  return s;
}

template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

// Every buffer of the frame, bit for bit.
bool identical(const shaft::Frame& a, const shaft::Frame& b) {
  return same_bits(a.rgba, b.rgba) && same_bits(a.io, b.io) && same_bits(a.is, b.is) && same_bits(a.depth, b.depth) &&
         same_bits(a.steps, b.steps);
}

// The largest difference of a beauty value, relative to the brightest one of `ref`.
double max_rel_diff(const shaft::Frame& a, const shaft::Frame& ref) {
  double top = 0, diff = 0;
  for (size_t i = 0; i < ref.rgba.size(); ++i) {
    top = std::max(top, double(std::fabs(ref.rgba[i])));
    diff = std::max(diff, double(std::fabs(a.rgba[i] - ref.rgba[i])));
  }
  return top > 0 ? diff / top : diff;
}

class LoadClip : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test_dir(); }
  std::string dir_;
};

// The sparse shot: a tenth of the slab on screen. Both models read a small fraction of the
// leaves, hold a like fraction of the bytes and render the full load's image.
TEST_F(LoadClip, SparseShotReadsFewLeavesAndRendersTheSameImage) {
  write_slab(dir_ + "/slab.vdb", true);
  for (const std::string model : {"shaft", "physical"}) {
    SCOPED_TRACE(model);
    const shaft::Scene scene = scene_of(slab_doc(model), dir_);
    const std::optional<shaft::LoadRegion> clip = shaft::LoadRegion::of_scene(scene, std::nullopt);
    ASSERT_TRUE(clip);  // render.load_clip defaults to auto
    const Shot full = shoot(scene, nullptr), part = shoot(scene, &*clip);
    EXPECT_TRUE(full.info.clipped_to.empty());
    EXPECT_EQ(part.info.leaves_total, 2048u);
    EXPECT_GT(part.info.leaves_read, 0u);
    EXPECT_LT(part.info.leaves_read, 2048u * 3 / 10) << part.info.leaves_read;
    EXPECT_LT(part.info.density_bytes, 0.4 * full.info.density_bytes);
    if (model == "shaft") {
      EXPECT_LT(part.info.direction_bytes, 0.4 * full.info.direction_bytes);
    }
    // Bounds and voxel counts come from the topology, read whole.
    EXPECT_EQ(part.info.active_voxels, full.info.active_voxels);
    EXPECT_EQ(part.info.world_min, full.info.world_min);
    EXPECT_EQ(part.info.world_max, full.info.world_max);
    EXPECT_GT(full.frame.stats.steps, 1000u);
    EXPECT_TRUE(identical(part.frame, full.frame));
  }
}

// The light part: the sun and a point light to the +x side, whose paths from the visible
// dust run through the slab off screen. The physical model (transmittance marched and from
// the light volume) renders the full load's image; a region of the frustum alone (the paper
// model's) leaves out the shadowing dust and renders a brighter one.
TEST_F(LoadClip, PathsTowardTheLightsAreRead) {
  write_slab(dir_ + "/slab.vdb", false);
  const Json sun = {{"type", "directional"}, {"direction", {-1.0, 0.0, -0.4}}, {"intensity", 3.0}};
  const Json point = {{"type", "point"}, {"position", {7.0, 1.6, 2.5}}, {"intensity", 60.0}};
  for (const Json& light : {sun, point})
    for (const std::string transmittance : {"march", "volume"}) {
      SCOPED_TRACE(std::string(light["type"]) + ", " + transmittance);
      Json doc = slab_doc("physical");
      doc["lights"] = Json::array({light});
      doc["render"]["transmittance"] = transmittance;
      const shaft::Scene scene = scene_of(doc, dir_);
      Json frustum_doc = doc;
      frustum_doc["model"] = {{"name", "shaft"}, {"is_gain", 0}};
      const shaft::Scene frustum_scene = scene_of(frustum_doc, dir_);
      const auto clip = shaft::LoadRegion::of_scene(scene, std::nullopt);
      const auto frustum = shaft::LoadRegion::of_scene(frustum_scene, std::nullopt);
      ASSERT_TRUE(clip && frustum);
      EXPECT_EQ(clip->what(), "the view and the lights");
      EXPECT_EQ(frustum->what(), "the view");
      const Shot full = shoot(scene, nullptr), part = shoot(scene, &*clip), view = shoot(scene, &*frustum);
      EXPECT_LT(part.info.leaves_read, 2048u / 2) << part.info.leaves_read;
      EXPECT_GT(part.info.leaves_read, view.info.leaves_read);
      EXPECT_TRUE(identical(part.frame, full.frame));
      EXPECT_GT(max_rel_diff(view.frame, full.frame), 0.01);  // the frustum alone is not enough
    }
}

// An open shutter over which keys sweep the camera along the slab: the region is the union
// of the camera's rays over the shutter. The image is the full load's; the region of the
// frame's instant alone reads fewer leaves and renders a different image.
TEST_F(LoadClip, MovingCameraOverTheShutterReadsTheUnion) {
  write_slab(dir_ + "/slab.vdb", true);
  Json doc = slab_doc("shaft");
  doc["camera"]["shutter"] = {-0.5, 0.5};
  doc["camera"]["resolution"] = {24, 18};
  doc["render"]["lens_spp"] = 4;
  doc["keys"] = {{"camera.from", Json::array({{{"frame", 0}, {"value", {1.0, -4.0, 0.8}}}, {{"frame", 2}, {"value", {9.0, -4.0, 0.8}}}})},
                 {"camera.to", Json::array({{{"frame", 0}, {"value", {1.0, 1.6, 0.8}}}, {{"frame", 2}, {"value", {9.0, 1.6, 0.8}}}})}};
  const shaft::Scene scene = scene_of(doc, dir_, 1);
  Json still = doc;
  still["camera"]["shutter"] = {0.0, 0.0};
  const shaft::Scene instant = scene_of(still, dir_, 1);
  const auto clip = shaft::LoadRegion::of_scene(scene, std::nullopt);
  const auto frame_only = shaft::LoadRegion::of_scene(instant, std::nullopt);
  ASSERT_TRUE(clip && frame_only);
  const Shot full = shoot(scene, nullptr), part = shoot(scene, &*clip), narrow = shoot(scene, &*frame_only);
  EXPECT_LT(part.info.leaves_read, 2048u / 2);
  EXPECT_GT(part.info.leaves_read, narrow.info.leaves_read + 100);
  EXPECT_TRUE(identical(part.frame, full.frame));
  EXPECT_FALSE(identical(narrow.frame, full.frame));
}

// A thin lens (a wide aperture focused near) and dust that moves over an open shutter: the
// lens widens the region, the velocity pads it; both renders are the full load's.
TEST_F(LoadClip, LensAndMovingDust) {
  write_slab(dir_ + "/slab.vdb", false, /*moving=*/true);
  Json doc = slab_doc("physical");
  doc["camera"]["aperture"] = 0.4;
  doc["camera"]["focus_distance"] = 1.0;
  doc["camera"]["resolution"] = {24, 18};
  const shaft::Scene lens = scene_of(doc, dir_);
  doc["camera"]["aperture"] = 0.0;
  doc["camera"]["shutter"] = {-0.25, 0.25};
  const shaft::Scene moving = scene_of(doc, dir_);
  doc["camera"]["shutter"] = {0.0, 0.0};
  const shaft::Scene pinhole = scene_of(doc, dir_);
  const auto pin = shaft::LoadRegion::of_scene(pinhole, std::nullopt);
  uint64_t pinhole_leaves = 0;
  {
    const Shot p = shoot(pinhole, &*pin);
    pinhole_leaves = p.info.leaves_read;
  }
  for (const shaft::Scene* s : {&lens, &moving}) {
    SCOPED_TRACE(s == &lens ? "lens" : "moving dust");
    const auto clip = shaft::LoadRegion::of_scene(*s, std::nullopt);
    ASSERT_TRUE(clip);
    const Shot full = shoot(*s, nullptr), part = shoot(*s, &*clip);
    ASSERT_TRUE(s == &lens || part.info.has_velocity);
    EXPECT_GT(part.info.leaves_read, pinhole_leaves);  // the lens and the drift widen it
    EXPECT_LT(part.info.leaves_read, 2048u / 2);
    EXPECT_TRUE(identical(part.frame, full.frame));
  }
}

// A pixel region (a tile, --region) clips the load to its own rays.
TEST_F(LoadClip, PixelRegionClipsToItsRays) {
  write_slab(dir_ + "/slab.vdb", true);
  const shaft::Scene scene = scene_of(slab_doc("shaft"), dir_);
  const shaft::PixelRegion tile{0, 0, 12, 10};
  const auto whole = shaft::LoadRegion::of_scene(scene, std::nullopt);
  const auto part = shaft::LoadRegion::of_scene(scene, tile);
  const Shot full = shoot(scene, nullptr, tile), clipped = shoot(scene, &*part, tile), wide = shoot(scene, &*whole, tile);
  EXPECT_LT(clipped.info.leaves_read, wide.info.leaves_read);
  EXPECT_TRUE(identical(clipped.frame, full.frame));
}

// render.load_clip off: no region, every leaf read.
TEST_F(LoadClip, OffReadsEveryLeaf) {
  write_slab(dir_ + "/slab.vdb", false);
  Json doc = slab_doc("physical");
  doc["render"]["load_clip"] = "off";
  EXPECT_FALSE(shaft::LoadRegion::of_scene(scene_of(doc, dir_), std::nullopt));
}

#if defined(SHAFT_RENDER_EXE) && defined(SHAFT_DIFF_EXE)
// The tool: the report says how many leaves it read, and shaft-diff --exact finds the
// clipped and the full load's EXRs the same, for a two-frame sequence of a moving camera.
TEST_F(LoadClip, ToolReportsTheLeavesAndMatchesOff) {
  write_slab(dir_ + "/slab.vdb", true);
  Json doc = slab_doc("shaft");
  doc["keys"] = {{"camera.from", Json::array({{{"frame", 1}, {"value", {1.0, -4.0, 0.8}}}, {{"frame", 2}, {"value", {4.0, -4.0, 0.8}}}})},
                 {"camera.to", Json::array({{{"frame", 1}, {"value", {1.0, 1.6, 0.8}}}, {{"frame", 2}, {"value", {4.0, 1.6, 0.8}}}})}};
  write_text(dir_ + "/scene.json", doc.dump());
  const RunResult a = run(SHAFT_RENDER_EXE, dir_ + "/scene.json --frames 1-2 -o " + dir_ + "/auto.#.exr");
  const RunResult b = run(SHAFT_RENDER_EXE, dir_ + "/scene.json --frames 1-2 --set render.load_clip=off -o " + dir_ + "/off.#.exr");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_NE(a.err.find(" of 2048 leaves: clipped to the view"), std::string::npos) << a.err;
  EXPECT_EQ(b.err.find("leaves: clipped"), std::string::npos) << b.err;
  for (const char* f : {"1", "2"}) {
    const RunResult d = run(SHAFT_DIFF_EXE, "--exact " + dir_ + "/auto." + f + ".exr " + dir_ + "/off." + f + ".exr");
    EXPECT_EQ(d.exit_code, 0) << d.out << d.err;
  }
}

// The memory check counts the clipped share of the grids: under a --max-memory the whole
// grids exceed, the clipped render runs and the full one is refused (exit 2, one line,
// nothing written); under a smaller limit the clipped one is refused too, naming its share.
TEST_F(LoadClip, MemoryCheckCountsTheLeavesRead) {
  write_slab(dir_ + "/slab.vdb", true);
  Json doc = slab_doc("shaft");
  doc["render"]["shadow_map_size"] = 64;
  write_text(dir_ + "/scene.json", doc.dump());
  const std::string scene = dir_ + "/scene.json --max-memory ";
  const RunResult fits = run(SHAFT_RENDER_EXE, scene + "8M -o " + dir_ + "/a.exr");
  const RunResult full = run(SHAFT_RENDER_EXE, scene + "8M --set render.load_clip=off -o " + dir_ + "/b.exr");
  const RunResult tight = run(SHAFT_RENDER_EXE, scene + "1M -o " + dir_ + "/c.exr");
  EXPECT_EQ(fits.exit_code, 0) << fits.err;
  EXPECT_TRUE(fs::exists(dir_ + "/a.exr"));
  EXPECT_EQ(full.exit_code, 2) << full.err;
  EXPECT_EQ(tight.exit_code, 2) << tight.err;
  EXPECT_EQ(line_count(full.err), 1) << full.err;
  EXPECT_EQ(line_count(tight.err), 1) << tight.err;
  // "grids X MiB" (or KiB): the clipped share is below a fifth of the whole.
  const auto grid_bytes = [](const std::string& err) {
    const size_t at = err.find(", grids ");
    if (at == std::string::npos) return -1.0;
    size_t used = 0;
    const double v = std::stod(err.substr(at + 8), &used);
    const std::string unit = err.substr(at + 8 + used + 1, 3);
    return v * (unit == "MiB" ? 1048576.0 : unit == "KiB" ? 1024.0 : 1.0);
  };
  EXPECT_GT(grid_bytes(full.err), 8e6) << full.err;
  EXPECT_GT(grid_bytes(tight.err), 0.0) << tight.err;
  EXPECT_LT(grid_bytes(tight.err), 0.2 * grid_bytes(full.err)) << tight.err;
  EXPECT_NE(tight.err.find("more than the --max-memory limit of 1.0 MiB"), std::string::npos) << tight.err;
  EXPECT_FALSE(fs::exists(dir_ + "/b.exr"));
  EXPECT_FALSE(fs::exists(dir_ + "/c.exr"));
}
#endif

}  // namespace

namespace {

// The pad: what a sample reads around itself. The paper model's neighbours (particle cells
// of 8 voxels) and the light volume's lattice (cells of 8 voxels) reach leaves off screen;
// the image is the full load's, and the region padded only for the lookup's stencil (the
// scene without I_s and particle cell / marched toward the light) renders a different one.
TEST_F(LoadClip, PadCoversWhatASampleReadsAround) {
  write_slab(dir_ + "/slab.vdb", true);
  Json paper = slab_doc("shaft");
  paper["model"]["unit"] = 0.4;
  Json physical = slab_doc("physical");
  physical["lights"] = Json::array({{{"type", "directional"}, {"direction", {-1.0, 0.0, -0.4}}, {"intensity", 3.0}}});
  physical["render"]["light_volume_cell"] = 8.0;
  physical["render"]["light_volume_unit"] = "voxel";
  for (const Json& doc : {paper, physical}) {
    SCOPED_TRACE(std::string(doc["model"]["name"]));
    Json thin = doc;
    if (doc["model"]["name"] == "shaft") thin["model"] = {{"name", "shaft"}, {"is_gain", 0}};  // the voxel's pad
    else thin["render"]["transmittance"] = "march";
    const shaft::Scene scene = scene_of(doc, dir_);
    const auto clip = shaft::LoadRegion::of_scene(scene, std::nullopt);
    const auto narrow = shaft::LoadRegion::of_scene(scene_of(thin, dir_), std::nullopt);
    ASSERT_TRUE(clip && narrow);
    const Shot full = shoot(scene, nullptr), part = shoot(scene, &*clip), less = shoot(scene, &*narrow);
    EXPECT_LT(part.info.leaves_read, 2048u * 6 / 10) << part.info.leaves_read;
    EXPECT_GT(part.info.leaves_read, less.info.leaves_read);
    EXPECT_TRUE(identical(part.frame, full.frame));
    EXPECT_FALSE(identical(less.frame, full.frame));
  }
}

}  // namespace
