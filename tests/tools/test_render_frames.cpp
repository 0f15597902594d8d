// shaft-render --frames end to end, and scene keyframes: a sequence over dust.####.vdb in
// one process; keys interpolate linearly and smoothly; bad frame input and bad keys give
// one line, exit 2 and no output; a missing frame file is named before anything renders.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "fuzz/specs_input.h"
#include "render_fixtures.h"
#include "tool_runner.h"
#include "shaft/core/error.h"
#include "shaft/io/image_io.h"
#include "shaft/render/keys.h"
#include "shaft/render/scene.h"

namespace {

using shaft::Json;
using namespace shaft_test;
namespace fs = std::filesystem;

Json scene_doc(const std::string& volume) {
  return {{"version", 1},
          {"camera", {{"from", {0.8, -3.0, 0.8}}, {"to", {0.8, 0.8, 0.8}}, {"fov", 40}, {"resolution", {24, 16}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {0.8, 0.8, 4.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 20}, {"intensity", 10}}})},
          {"volume", {{"path", volume}}},
          {"model", {{"is_gain", 0.0}}}};
}

std::string keys_error(const Json& keys) {
  try {
    shaft::parse_keys(keys, "s.json", 1);
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(Keys, LinearAndSmoothInterpolationHoldOutsideTheKeys) {
  const shaft::Keys k = shaft::parse_keys(
      Json::parse(R"({"fps": 10, "camera.fov": [{"frame": 1, "value": 20}, {"frame": 11, "value": 40, "interpolation": "smooth"},
                                               {"time": 2.0, "value": 60}]})"),
      "s.json", 1);
  ASSERT_EQ(k.tracks.size(), 1u);
  const auto& t = k.tracks[0];
  EXPECT_DOUBLE_EQ(t.at(k.time_of(1))[0], 20.0);
  EXPECT_DOUBLE_EQ(t.at(k.time_of(6))[0], 30.0);                             // linear midpoint
  EXPECT_DOUBLE_EQ(t.at(k.time_of(-5))[0], 20.0);                            // held before
  EXPECT_DOUBLE_EQ(t.at(k.time_of(11))[0], 40.0);
  EXPECT_DOUBLE_EQ(t.at(1.25)[0], 40.0 + 20.0 * (0.25 * 0.25 * (3 - 0.5)));  // smoothstep(1/4)
  EXPECT_DOUBLE_EQ(t.at(1.5)[0], 50.0);                                      // symmetric
  EXPECT_DOUBLE_EQ(t.at(99.0)[0], 60.0);                                     // held after
}

TEST(Keys, BadKeysAreRefusedWithTheirPath) {
  EXPECT_NE(keys_error(Json::parse(R"({"camera.fov": [{"frame": 5, "value": 20}, {"frame": 2, "value": 30}]})"))
                .find("out of order"), std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"camera.fov": [{"frame": 1, "value": [1, 2, 3]}]})")).find("expected a number"),
            std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"camera.from": [{"frame": 1, "value": 3}]})")).find("expected [x, y, z]"),
            std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"camera.zoom": [{"frame": 1, "value": 3}]})")).find("unknown key target"),
            std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"lights.3.intensity": [{"frame": 1, "value": 3}]})")).find("light index"),
            std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"geometry.0.translate": [{"frame": 1, "value": [0, 0, 0]}]})"))
                .find("geometry index in [0, 0)"), std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"fps": 0})")).find("keys.fps"), std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"camera.fov": [{"value": 3}]})")).find("\"frame\" and \"time\""),
            std::string::npos);
  EXPECT_NE(keys_error(Json::parse(R"({"camera.fov": [{"frame": 1, "value": 3, "interpolation": "cubic"}]})"))
                .find("interpolation"), std::string::npos);
}

// Finite keys whose interpolation overflows (or leaves ±1e15, where the scene's own
// positions must lie) are refused at the frame that reaches them (fuzz_specs finding: a
// camera keyed from [1e308, ...] to [-1e308, ...] was accepted with an infinite position).
TEST(Keys, OverflowingInterpolationIsRefused) {
  auto at = [](const char* keys, int64_t frame) -> std::string {
    Json doc = scene_doc("dust.vdb");
    doc["keys"] = Json::parse(keys);
    shaft::Scene s = shaft::parse_scene(doc, "/tmp/s.json", "/tmp");
    try {
      shaft::apply_keys(s, frame);
    } catch (const shaft::InputError& e) {
      return e.what();
    }
    return "(accepted)";
  };
  const char* from = R"({"camera.from": [{"frame": 1, "value": [1e308, -3, 1]}, {"frame": 3, "value": [-1e308, -3, 1]}]})";
  EXPECT_NE(at(from, 2).find("keys.camera.from at frame 2: the keyed value"), std::string::npos) << at(from, 2);
  EXPECT_NE(at(from, 1).find("not within [-1e15, 1e15]"), std::string::npos);
  const char* power = R"({"lights.0.intensity": [{"frame": 1, "value": -1.7e308}, {"frame": 3, "value": 1.7e308}]})";
  EXPECT_NE(at(power, 2).find("keys.lights.0.intensity"), std::string::npos) << at(power, 2);
  const char* fine = R"({"camera.from": [{"frame": 1, "value": [1e14, -3, 1]}, {"frame": 3, "value": [-1e14, -3, 1]}]})";
  EXPECT_EQ(at(fine, 2), "(accepted)");
}

// The corpus of tests/fuzz/fuzz_specs.cpp replayed (frame lists, regions, tiles, keys;
// deep and wide inputs, and the overflowing keys it found): each input parses and passes
// the target's oracles, or is refused with an InputError.
TEST(Keys, FuzzSpecsCorpusParsesOrFailsCleanly) {
  int files = 0;
  for (const auto& e : fs::directory_iterator(std::string(SHAFT_SOURCE_DIR) + "/tests/fuzz/corpus/specs")) {
    SCOPED_TRACE(e.path().string());
    ++files;
    EXPECT_NO_THROW(shaft_fuzz::run_specs(slurp(e.path().string())));
  }
  EXPECT_GE(files, 15);
}

TEST(RenderFrames, SequenceRendersEachFrameFileWithKeyedLight) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(15);
  for (int f : {1, 2, 3}) {
    g.density = 0.2f * f;
    write_grid(dir + "/dust.000" + std::to_string(f) + ".vdb", g);
  }
  Json doc = scene_doc("dust.####.vdb");
  doc["keys"] = Json::parse(R"({"lights.0.intensity": [{"frame": 1, "value": 10}, {"frame": 3, "value": 30}]})");
  std::ofstream(dir + "/scene.json") << doc.dump();
  const auto r = shaft_test::run(SHAFT_RENDER_EXE, dir + "/scene.json -o " + dir + "/out.####.exr --frames 1-3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("first frame"), std::string::npos) << r.err;
  // Against single-frame renders of the same files with the keyed value set by hand.
  for (int f : {1, 2, 3}) {
    Json one = scene_doc("dust.000" + std::to_string(f) + ".vdb");
    one["lights"][0]["intensity"] = 10.0 * f;
    const shaft::Frame ref = render_doc(one, dir);
    const shaft::ExrImage got = shaft::read_exr(dir + "/out.000" + std::to_string(f) + ".exr");
    ASSERT_EQ(got.width, ref.width);
    const auto it = got.channels.find("R");
    ASSERT_NE(it, got.channels.end());
    double worst = 0, sum = 0;
    for (size_t i = 0; i < it->second.size(); ++i) {
      worst = std::max(worst, double(std::fabs(it->second[i] - ref.rgba[4 * i])));
      sum += ref.rgba[4 * i];
    }
    EXPECT_EQ(worst, 0.0) << "frame " << f;
    EXPECT_GT(sum, 0.0);
  }
}

// The cache reuses the lights' shadow maps across frames (same images as without it) and
// rebuilds them when a light moves.
TEST(RenderFrames, CacheReusesShadowMapsUntilALightChanges) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(15);
  write_grid(dir + "/dust.vdb", g);
  Json doc = scene_doc("dust.vdb");
  doc["geometry"] = Json::array({{{"type", "box"}, {"min", {0.5, 0.5, 2.5}}, {"max", {1.0, 1.0, 2.6}}}});
  shaft::Scene scene = shaft::parse_scene(doc, dir + "/scene.json", dir);
  const shaft::Medium medium(scene.volume, true);
  const shaft::Geometry geometry(scene.geometry);
  shaft::RenderCache cache;
  const shaft::Frame plain = shaft::render(scene, medium, geometry, shaft::null_progress());
  const shaft::Frame a = shaft::render(scene, medium, geometry, shaft::null_progress(), std::nullopt, &cache);
  const shaft::Frame b = shaft::render(scene, medium, geometry, shaft::null_progress(), std::nullopt, &cache);
  EXPECT_EQ(cache.built, 1u);
  EXPECT_EQ(cache.reused, 1u);
  EXPECT_EQ(a.rgba, plain.rgba);
  EXPECT_EQ(b.rgba, plain.rgba);
  scene.lights[0].position.x += 0.3;
  const shaft::Frame moved = shaft::render(scene, medium, geometry, shaft::null_progress(), std::nullopt, &cache);
  const shaft::Frame moved_plain = shaft::render(scene, medium, geometry, shaft::null_progress());
  EXPECT_EQ(cache.built, 2u);
  EXPECT_EQ(moved.rgba, moved_plain.rgba);
  EXPECT_NE(moved.rgba, plain.rgba);
}

// Geometry keys: a transform of an obj or box item, read back through the item's own
// declaration (its ranges), refused with the key's path otherwise.
TEST(Keys, GeometryKeysNameTheItemAndItsRange) {
  auto error_of = [](const char* keys, int64_t frame) -> std::string {
    Json doc = scene_doc("dust.vdb");
    doc["geometry"] = Json::array({{{"type", "box"}}, {{"type", "quad"}}});
    doc["keys"] = Json::parse(keys);
    try {
      shaft::Scene s = shaft::parse_scene(doc, "/tmp/s.json", "/tmp");
      shaft::apply_keys(s, frame);
    } catch (const shaft::InputError& e) {
      return e.what();
    }
    return "(accepted)";
  };
  EXPECT_EQ(error_of(R"({"geometry.0.rotate": [{"frame": 1, "value": [0, 0, 90]}]})", 1), "(accepted)");
  EXPECT_NE(error_of(R"({"geometry.1.translate": [{"frame": 1, "value": [0, 0, 1]}]})", 1)
                .find("keys.geometry.1.translate: unknown key target; expected a transform of an obj or box item "
                      "(geometry[1] is a quad)"),
            std::string::npos)
      << error_of(R"({"geometry.1.translate": [{"frame": 1, "value": [0, 0, 1]}]})", 1);
  EXPECT_NE(error_of(R"({"geometry.0.albedo": [{"frame": 1, "value": [1, 1, 1]}]})", 1)
                .find("geometry.N.translate, geometry.N.rotate or geometry.N.scale"),
            std::string::npos);
  const char* shrink = R"({"geometry.0.scale": [{"frame": 1, "value": [1, 1, 1]}, {"frame": 3, "value": [-1, 1, 1]}]})";
  EXPECT_EQ(error_of(shrink, 1), "(accepted)");
  const std::string e = error_of(shrink, 2);
  EXPECT_NE(e.find("keys.geometry.0.scale at frame 2"), std::string::npos) << e;
  EXPECT_NE(e.find("geometry[0].scale"), std::string::npos) << e;
}

// A sequence moves a keyed occluder per frame (closed shutter): each frame's EXR is the
// single-frame render with the translate set by hand, and the frames differ (the shadow
// maps are rebuilt for the moved box, not reused).
TEST(RenderFrames, SequenceAppliesGeometryKeysPerFrame) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(15);
  write_grid(dir + "/dust.vdb", g);
  Json doc = scene_doc("dust.vdb");
  doc["geometry"] = Json::array({{{"type", "box"}, {"min", {0.3, 0.3, 2.5}}, {"max", {0.9, 0.9, 2.6}}}});
  doc["keys"] = Json::parse(R"({"geometry.0.translate": [{"frame": 1, "value": [0, 0, 0]}, {"frame": 3, "value": [0.6, 0, 0]}]})");
  std::ofstream(dir + "/scene.json") << doc.dump();
  const auto r = shaft_test::run(SHAFT_RENDER_EXE, dir + "/scene.json -o " + dir + "/out.####.exr --frames 1-3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::vector<float>> frames;
  for (int f : {1, 2, 3}) {
    Json one = scene_doc("dust.vdb");
    one["geometry"] = doc["geometry"];
    one["geometry"][0]["translate"] = {0.3 * (f - 1), 0.0, 0.0};
    const shaft::Frame ref = render_doc(one, dir);
    const shaft::ExrImage got = shaft::read_exr(dir + "/out.000" + std::to_string(f) + ".exr");
    const auto it = got.channels.find("R");
    ASSERT_NE(it, got.channels.end());
    ASSERT_EQ(it->second.size(), ref.rgba.size() / 4);
    for (size_t i = 0; i < it->second.size(); ++i) ASSERT_EQ(it->second[i], ref.rgba[4 * i]) << "frame " << f;
    frames.push_back(it->second);
  }
  EXPECT_NE(frames[0], frames[1]);
  EXPECT_NE(frames[1], frames[2]);
}

TEST(RenderFrames, BadSequenceInputIsOneLineExitTwoAndWritesNothing) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(15);
  write_grid(dir + "/dust.0001.vdb", g);
  write_grid(dir + "/dust.0002.vdb", g);
  std::ofstream(dir + "/scene.json") << scene_doc("dust.####.vdb").dump();
  Json bad_keys = scene_doc("dust.####.vdb");
  bad_keys["keys"] = Json::parse(R"({"camera.fov": [{"frame": 2, "value": 30}, {"frame": 1, "value": 20}]})");
  std::ofstream(dir + "/keys.json") << bad_keys.dump();
  const std::string s = dir + "/scene.json ";
  const struct {
    std::string args, message;
  } cases[] = {
      {s + "-o " + dir + "/o.####.exr --frames 1-3", "frame 3"},  // dust.0003.vdb is missing
      {s + "-o " + dir + "/o.####.exr --frames 5-1", "ends before it starts"},
      {s + "-o " + dir + "/o.exr --frames 1-2", "need a run of '#'"},
      {s + "-o " + dir + "/o.exr", "frame pattern"},
      {s + "-o " + dir + "/o.####.exr --frames 1-99999999", "more than"},
      {dir + "/keys.json -o " + dir + "/o.####.exr --frames 1-2", "out of order"},
  };
  for (const auto& c : cases) {
    const auto r = shaft_test::run(SHAFT_RENDER_EXE, c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.err;
    EXPECT_EQ(shaft_test::line_count(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    for (const auto& e : fs::directory_iterator(dir))
      EXPECT_NE(e.path().extension(), ".exr") << "written: " << e.path();
  }
}

}  // namespace
