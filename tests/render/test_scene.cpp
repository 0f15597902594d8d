// Scene parsing: defaults filled in, presets and their precedence, strictness.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>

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
// --help-scene shows what a render gets: a preset is always applied, so the preset knobs'
// default is preview's, with every preset's value listed; "(required)" only where a scene
// without the key is refused.
TEST(Scene, ReferenceShowsPresetValuesAndTruthfulRequired) {
  const std::string ref = shaft::scene_reference();
  const auto line = [&](const std::string& key) {
    const auto at = ref.find("\n  " + key + " ");
    EXPECT_NE(at, std::string::npos) << key;
    return at == std::string::npos ? std::string() : ref.substr(at + 1, ref.find('\n', at + 1) - at - 1);
  };
  const Json preview = shaft::preset_values("preview");
  const std::string filter = line("render.density_filter");
  EXPECT_NE(filter.find(preview["density_filter"].dump()), std::string::npos) << filter;
  EXPECT_EQ(filter.find("\"nearest\" "), std::string::npos) << filter;  // the unused built-in default
  for (const auto& p : shaft::preset_names())
    EXPECT_NE(filter.find(p + " " + shaft::preset_values(p)["density_filter"].dump()), std::string::npos) << filter;
  const std::string neighbours = line("model.neighbours");
  EXPECT_NE(neighbours.find("  " + preview["neighbours"].dump() + " "), std::string::npos) << neighbours;
  EXPECT_NE(neighbours.find("final " + shaft::preset_values("final")["neighbours"].dump()), std::string::npos);
  // Every "(required)" key is refused when missing, and only those are marked.
  std::vector<std::string> required;
  std::istringstream lines(ref);
  for (std::string l; std::getline(lines, l);)
    if (l.rfind("  ", 0) == 0 && l.find("(required)") != std::string::npos)
      required.push_back(l.substr(2, l.find(' ', 2) - 2));
  EXPECT_EQ(required, (std::vector<std::string>{"lights", "geometry[].path", "volume", "volume.path"}));
  Json doc = minimal();
  doc.erase("lights");
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }), "");
  EXPECT_EQ(input_error_of([&] { shaft::parse_scene(minimal(), "s.json", "."); }), "");  // camera etc. optional
}

// Shorthands work on the command line as in a file; --set render.preset behaves as --preset;
// a bad preset names where it came from.
TEST(Scene, SetShorthandsAndPresetSources) {
  shaft::SceneOptions o;
  o.overrides = {"model=physical"};
  shaft::Scene s = shaft::parse_scene(minimal(), "s.json", ".", o);
  EXPECT_EQ(s.model.kind, shaft::ModelKind::kPhysical);
  EXPECT_EQ(s.model.neighbours, shaft::preset_values("preview")["neighbours"].get<int>());
  o.overrides = {"render.preset=reference"};
  s = shaft::parse_scene(minimal(), "s.json", ".", o);
  EXPECT_EQ(s.render.step_voxels, shaft::preset_values("reference")["step"].get<double>());
  EXPECT_EQ(s.model.neighbours, 4);
  o.overrides = {"lights[0].intensity=3"};
  EXPECT_EQ(shaft::parse_scene(minimal(), "s.json", ".", o).lights[0].intensity, 3.0);
  o.overrides = {"lights[0].intensty=3"};
  std::string msg = input_error_of([&] { shaft::parse_scene(minimal(), "s.json", ".", o); });
  EXPECT_EQ(msg.rfind("--set lights[0].intensty=3: lights[0].intensty: unknown key (did you mean \"intensity\"?)", 0), 0u)
      << msg;
  Json doc = minimal();
  doc["render"] = {{"preset", "fnal"}};
  msg = input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); });
  EXPECT_NE(msg.find("s.json: render.preset: "), std::string::npos) << msg;
  EXPECT_NE(msg.find("did you mean \"final\""), std::string::npos) << msg;
  o.overrides = {};
  o.preset = "prevue";
  msg = input_error_of([&] { shaft::parse_scene(minimal(), "s.json", ".", o); });
  EXPECT_EQ(msg.rfind("--preset prevue: ", 0), 0u) << msg;
}

// One rule for colours: fractions in [0, 1] (light colour and albedo); the refusal says how
// to write an 8-bit colour. Ambient lights take only intensity and colour.
TEST(Scene, ColoursAreFractionsAndAmbientLights) {
  Json doc = minimal();
  doc["lights"][0]["color"] = {255, 200, 150};
  std::string msg = input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); });
  EXPECT_NE(msg.find("lights[0].color: expected an array of 3 numbers, each in [0, 1]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("[1, 0.784, 0.588] with intensity × 255"), std::string::npos) << msg;
  doc = minimal();
  doc["geometry"] = Json::array({{{"type", "quad"}, {"albedo", {1.5, 0.5, 0.5}}}});
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("geometry[0].albedo"), std::string::npos);
  doc = minimal();
  doc["lights"].push_back({{"type", "ambient"}, {"intensity", 0.1}, {"color", {0.5, 0.6, 1}}});
  const shaft::Scene s = shaft::parse_scene(doc, "s.json", ".");
  ASSERT_EQ(s.lights.size(), 2u);
  EXPECT_EQ(s.lights[1].type, shaft::LightType::kAmbient);
  EXPECT_EQ(s.resolved["lights"][1], Json({{"type", "ambient"}, {"intensity", 0.1}, {"color", {0.5, 0.6, 1.0}}}));
  EXPECT_EQ(shaft::parse_scene(s.resolved, "s.json", ".").resolved, s.resolved);
  doc["lights"][1]["position"] = {0, 0, 1};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("lights[1].position: unknown key"),
            std::string::npos);
}

// render.exposure: stops or "auto" (the default); anything else is refused.
TEST(Scene, ExposureIsStopsOrAuto) {
  shaft::Scene s = shaft::parse_scene(minimal(), "s.json", ".");
  EXPECT_TRUE(s.render.exposure_auto);
  EXPECT_EQ(s.resolved["render"]["exposure"], "auto");
  Json doc = minimal();
  doc["render"] = {{"exposure", -2.5}};
  s = shaft::parse_scene(doc, "s.json", ".");
  EXPECT_FALSE(s.render.exposure_auto);
  EXPECT_EQ(s.render.exposure, -2.5);
  EXPECT_EQ(shaft::parse_scene(s.resolved, "s.json", ".").render.exposure, -2.5);
  doc["render"] = {{"exposure", "bright"}};
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, "s.json", "."); }).find("render.exposure: expected a number of stops"),
            std::string::npos);
}

// The EXR camera matrices against the pinhole as docs/render.md states it: a world point on
// the ray through image position (x, y) projects to NDC (x / w, y / h), at camera depth z.
TEST(Scene, CameraMatricesProjectLikeThePinhole) {
  shaft::Camera c;
  c.from = {1, -4, 2};
  c.to = {0.5, 1, 0.7};
  c.up = {0, 0.1, 1};
  c.fov_deg = 50;
  c.width = 320;
  c.height = 200;
  const glm::dvec3 fwd = glm::normalize(c.to - c.from);
  const glm::dvec3 right = glm::normalize(glm::cross(fwd, c.up));
  const glm::dvec3 up = glm::cross(right, fwd);
  const double t = std::tan(c.fov_deg * M_PI / 360.0), aspect = double(c.width) / c.height;
  const auto cam = shaft::world_to_camera(c), ndc = shaft::world_to_ndc(c);
  const auto mul = [](const std::array<double, 16>& m, const glm::dvec3& p) {
    std::array<double, 4> out{};
    for (int j = 0; j < 4; ++j) out[j] = p.x * m[j] + p.y * m[4 + j] + p.z * m[8 + j] + m[12 + j];
    return out;
  };
  for (const auto& [x, y, depth] : {std::array<double, 3>{0, 0, 1}, {160, 100, 3}, {320, 37, 0.5}, {12.5, 200, 7}}) {
    const double u = (2 * x / c.width - 1) * t * aspect, v = (1 - 2 * y / c.height) * t;
    const glm::dvec3 p = c.from + depth * (fwd + u * right + v * up);
    const auto q = mul(cam, p);
    EXPECT_NEAR(q[0], depth * u, 1e-9);
    EXPECT_NEAR(q[1], depth * v, 1e-9);
    EXPECT_NEAR(q[2], depth, 1e-9);
    EXPECT_NEAR(q[3], 1, 1e-12);
    const auto n = mul(ndc, p);
    EXPECT_NEAR(n[0] / n[3], x / c.width, 1e-9);
    EXPECT_NEAR(n[1] / n[3], y / c.height, 1e-9);
    EXPECT_NEAR(n[2] / n[3], 1 / depth, 1e-9);
  }
}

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
  o.overrides = {"render.step=1e999"};  // beyond double: refused, saying so
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(minimal(), "s.json", ".", o); })
                .find("--set render.step=1e999: the number is too large"),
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
