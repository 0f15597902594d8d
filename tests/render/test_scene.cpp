// Scene parsing: defaults filled in, presets and their precedence, strictness.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "fuzz/scene_input.h"
#include "tool_runner.h"
#include "shaft/render/scene.h"

namespace {

using shaft::Json;

Json minimal() {
  return {{"version", 1}, {"lights", Json::array({{{"type", "point"}}})}, {"volume", {{"path", "d.vdb"}}}};
}

using shaft_test::input_error_of;

TEST(Scene, DefaultsAndPathsResolved) {
  const shaft::Scene s = shaft::parse_scene(minimal(), "/x/s.json", "/x");
  EXPECT_EQ(s.volume.path, "/x/d.vdb");
  EXPECT_EQ(s.camera.width, 640);
  EXPECT_EQ(s.model.k_c, 7.0);
  EXPECT_EQ(s.model.c1, 0.05);
  EXPECT_EQ(s.model.c2.x, 0.03);
  EXPECT_EQ(s.model.exponent, 0.4);
  EXPECT_EQ(s.render.preset, "preview");
  EXPECT_EQ(s.resolved["render"]["step"], 1.0);
  EXPECT_EQ(s.resolved["lights"][0]["type"], "point");
  // The resolved scene parses back to the same resolved scene.
  const shaft::Scene again = shaft::parse_scene(s.resolved, "/x/s.json", "/x");
  EXPECT_EQ(again.resolved.dump(), s.resolved.dump());
}

TEST(Scene, PresetsAreCoherentAndOverridable) {
  Json doc = minimal();
  doc["render"] = {{"step", 0.7}};
  shaft::SceneOptions o;
  // The file's value wins over its own preset's default...
  EXPECT_EQ(shaft::parse_scene(doc, "s.json", ".", o).render.step_voxels, 0.7);
  // ...--preset wins over the file...
  o.preset = "reference";
  shaft::Scene s = shaft::parse_scene(doc, "s.json", ".", o);
  EXPECT_EQ(s.render.step_voxels, 0.25);
  EXPECT_EQ(s.render.shadow, shaft::ShadowMode::kExact);
  EXPECT_EQ(s.render.sun05, shaft::Sun05Mode::kFine);
  EXPECT_EQ(s.render.filter, shaft::DensityFilter::kTrilinear);
  EXPECT_EQ(s.model.neighbours, 4);
  EXPECT_EQ(s.resolved["render"]["preset"], "reference");
  // ...and --set wins over both.
  o.overrides = {"render.step=0.3", "model.neighbours=3"};
  s = shaft::parse_scene(doc, "s.json", ".", o);
  EXPECT_EQ(s.render.step_voxels, 0.3);
  EXPECT_EQ(s.model.neighbours, 3);
  // Finer presets never take a coarser step or fewer samples.
  double prev_step = 1e9;
  int prev_spp = 0;
  for (const auto& name : shaft::preset_names()) {
    const Json v = shaft::preset_values(name);
    EXPECT_LE(v["step"].get<double>(), prev_step) << name;
    EXPECT_GE(v["spp"].get<int>(), prev_spp) << name;
    prev_step = v["step"];
    prev_spp = v["spp"];
  }
}

TEST(Scene, StrictErrorsNameKeyAndExpectation) {
  Json doc = minimal();
  doc["lights"][0]["cone_angle"] = 20;  // not a key of a point light
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("s.json: lights[0].cone_angle: unknown key"),
            std::string::npos);
  doc = minimal();
  doc["lights"] = Json::array();
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("lights: expected at least one light"),
            std::string::npos);
  doc = minimal();
  doc["camera"] = {{"from", {0, 0, 0}}, {"to", {0, 0, 5}}};  // looking along up
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("camera.up"), std::string::npos);
  doc = minimal();
  doc["geometry"] = Json::array({{{"type", "box"}, {"min", {0, 0, 0}}, {"max", {1, -1, 1}}}});
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("geometry[0].max"), std::string::npos);
  doc = minimal();
  doc["model"] = {{"t_sp", "sun"}};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("did you mean \"sun05\""), std::string::npos);
  doc = minimal();
  doc.erase("volume");
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("volume.path"), std::string::npos);
}

TEST(Scene, ReferenceDocumentsEveryKeyWithUnits) {
  const std::string ref = shaft::scene_reference();
  for (const char* k : {"camera.fov", "lights[].soft_edge", "geometry[].casts_shadow", "volume.direction_grid",
                        "model.t_sp_max", "render.shadow_pcf", "[voxels]", "[degrees]"})
    EXPECT_NE(ref.find(k), std::string::npos) << k;
}

// Fuzz findings, spelled out: each is refused by name or comes out usable.
TEST(Scene, OverflowingVectorsAndInvalidUtf8) {
  Json doc = minimal();
  doc["lights"][0] = {{"type", "spot"}, {"direction", {1e200, 1e200, 0}}};
  const shaft::Scene s = shaft::parse_scene(doc, "s.json", ".");
  EXPECT_NEAR(s.lights[0].direction.x, std::sqrt(0.5), 1e-12);  // not the zero vector
  EXPECT_NEAR(glm::length(s.lights[0].direction), 1.0, 1e-12);
  doc = minimal();
  doc["camera"] = {{"from", {-1e308, 0, 0}}, {"to", {1e308, 0, 0}}};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); })
                .find("s.json: camera.from: expected an array of 3 numbers, each a number in [-1e+15, 1e+15]"),
            std::string::npos)
      << input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); });
  doc = minimal();
  doc["camera"] = {{"up", {1e200, 1e200, 1e200}}};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("camera.up"), std::string::npos);
  shaft::SceneOptions o;
  o.overrides = {"model.t_sp=\xCAsun05"};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(minimal(), "s.json", ".", o); }).find("not valid UTF-8"),
            std::string::npos);
  o.overrides = {"render.step=1e999"};  // beyond double: a string, then refused as not a number
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(minimal(), "s.json", ".", o); }).find("render.step: expected a number"),
            std::string::npos);
}

// The fuzz corpus of tests/fuzz/fuzz_scene.cpp, replayed: every input (scene text, then
// NUL-separated --set overrides) parses to a scene whose resolved form parses back to
// itself, or fails with an InputError. Inputs that once broke the parser are kept here.
TEST(Scene, FuzzCorpusParsesOrFailsCleanly) {
  int files = 0, accepted = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::string(SHAFT_SOURCE_DIR) + "/tests/fuzz/corpus/scene")) {
    SCOPED_TRACE(e.path().string());
    const std::string bytes = shaft_test::slurp(e.path().string());
    const size_t nul = bytes.find('\0');
    shaft::SceneOptions options;
    options.overrides = shaft_fuzz::scene_overrides(bytes);
    ++files;
    try {
      const shaft::Scene s = shaft::parse_scene(shaft::parse_json_text(bytes.substr(0, nul), "fuzz.json"),
                                                "/tmp/fuzz/scene.json", "/tmp/fuzz", options);
      EXPECT_EQ(shaft::parse_scene(s.resolved, "/tmp/fuzz/scene.json", "/tmp/fuzz").resolved.dump(), s.resolved.dump());
      for (const auto& l : s.lights) EXPECT_NEAR(glm::length(l.direction), 1.0, 1e-9);
      ++accepted;
    } catch (const shaft::InputError&) {
    }
  }
  EXPECT_GE(files, 7);
  EXPECT_GE(accepted, 6);  // the bundled scenes and the seeds are valid
}

}  // namespace
