// The declared schema (core/schema.h): reading, writing, conditions, help, cache keys; and
// the scene's and recipe's declarations on every bundled file.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/schema.h"
#include "shaft/render/scene.h"

namespace {

using shaft::Json;
using shaft::ParamReader;
using shaft::Range;
using shaft::ReadContext;
using shaft::Schema;

enum class Mode { kA, kB };

struct Knobs {
  Mode mode = Mode::kA;
  double gain = 1.0;
  int count = 2;
  bool on = false;
  std::array<double, 3> where{0, 0, 0};
  std::string file;
};

const Schema<Knobs>& knobs_schema() {
  static const Schema<Knobs> s = [] {
    Schema<Knobs> k("test knobs");
    k.choice<Mode>("mode", &Knobs::mode, {{"a", Mode::kA}, {"b", Mode::kB}}, "a", "which mode");
    k.number("gain", &Knobs::gain, 1.0, "stops", "a gain", Range::positive()).feeding(shaft::kFeedsShadows);
    k.integer("count", &Knobs::count, 2, "", "a count", 1, 9).when("mode", {"b"});
    k.boolean("on", &Knobs::on, false, "a switch");
    k.vec3("where", &Knobs::where, {0, 0, 0}, "world units", "a point");
    k.path("file", &Knobs::file, "an input").when("mode", {"b"});
    return k;
  }();
  return s;
}

Knobs read_knobs(const Json& doc) { return knobs_schema().parse(ParamReader(doc, "k.json"), ReadContext{"/data", true}); }

std::string error_of(const Json& doc) {
  try {
    read_knobs(doc);
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Schema, ReadsDefaultsWritesResolvedAndRoundTrips) {
  const Knobs k = read_knobs(Json::object());
  EXPECT_EQ(k.mode, Mode::kA);
  EXPECT_EQ(k.gain, 1.0);
  const Json resolved = knobs_schema().write(k);
  // Mode a: count and file do not exist, so they are neither read nor written.
  EXPECT_EQ(resolved, Json::parse(R"({"mode": "a", "gain": 1.0, "on": false, "where": [0.0, 0.0, 0.0]})"));
  const Knobs b = read_knobs(Json::parse(R"({"mode": "b", "count": 7, "file": "x/../in.vdb", "gain": 0.5})"));
  EXPECT_EQ(b.count, 7);
  EXPECT_EQ(b.file, "/data/in.vdb");
  const Json rb = knobs_schema().write(b);
  EXPECT_EQ(rb["count"], 7);
  EXPECT_EQ(knobs_schema().write(read_knobs(rb)).dump(), rb.dump());
}

TEST(Schema, ErrorsNameTheKeyTheValueAndWhatIsAllowed) {
  EXPECT_NE(error_of({{"gian", 2}}).find("k.json: gian: unknown key (did you mean \"gain\"?)"), std::string::npos)
      << error_of({{"gian", 2}});
  // A key of another mode is unknown here.
  EXPECT_NE(error_of({{"count", 3}}).find("count: unknown key"), std::string::npos);
  EXPECT_NE(error_of({{"gain", -1}}).find("gain: expected a number in (0, inf) (stops), found -1"), std::string::npos)
      << error_of({{"gain", -1}});
  EXPECT_NE(error_of({{"mode", "c"}}).find("expected one of \"a\", \"b\""), std::string::npos);
  EXPECT_NE(error_of({{"mode", "b"}}).find("file: expected a non-empty string (required)"), std::string::npos);
}

TEST(Schema, HelpAndJsonSchemaComeFromTheDeclarations) {
  shaft::ParamDocs docs;
  knobs_schema().document("k", docs);
  ASSERT_EQ(docs.size(), 6u);
  EXPECT_EQ(docs[1].path, "k.gain");
  EXPECT_EQ(docs[1].unit, "stops");
  EXPECT_NE(docs[2].doc.find("(mode b)"), std::string::npos) << docs[2].doc;
  const Json js = knobs_schema().json_schema();
  EXPECT_EQ(js["unevaluatedProperties"], false);
  EXPECT_EQ(js["properties"]["gain"]["exclusiveMinimum"], 0.0);
  EXPECT_EQ(js["properties"]["gain"]["unit"], "stops");
  EXPECT_EQ(js["properties"]["gain"]["feeds"], Json::array({"shadows"}));
  // count and file exist only in mode b: under an if/then, required there.
  ASSERT_TRUE(js.contains("allOf"));
  const Json& cond = js["allOf"][0];
  EXPECT_EQ(cond["if"]["properties"]["mode"]["enum"], Json::array({"b"}));
  EXPECT_EQ(cond["if"]["required"], Json::array({"mode"}));  // the default "a" does not satisfy it
  EXPECT_TRUE(cond["then"]["properties"].contains("count"));
  EXPECT_EQ(cond["then"]["required"], Json::array({"file"}));
}

TEST(Schema, CacheKeysHoldExactlyTheFieldsThatFeedThem) {
  const Json a = knobs_schema().write(read_knobs({{"gain", 2.0}}));
  const Json b = knobs_schema().write(read_knobs({{"gain", 2.0}, {"on", true}}));
  const Json c = knobs_schema().write(read_knobs({{"gain", 3.0}}));
  EXPECT_EQ(knobs_schema().key(a, shaft::kFeedsShadows), Json({{"gain", 2.0}}));
  EXPECT_EQ(knobs_schema().key(a, shaft::kFeedsShadows), knobs_schema().key(b, shaft::kFeedsShadows));
  EXPECT_NE(knobs_schema().key(a, shaft::kFeedsShadows), knobs_schema().key(c, shaft::kFeedsShadows));
  EXPECT_TRUE(knobs_schema().key(a, shaft::kFeedsGrids).is_null());
}

// A light declared with one more field, in a test-only declaration that extends the
// scene's own: the field is in the shadow cache key by being declared, not by being listed.
struct KnobbedLight {
  shaft::Light light;
  double knob = 1.0;
  double label = 0.0;
};

TEST(Schema, ANewLightFieldChangesTheShadowKeyByBeingDeclared) {
  Schema<KnobbedLight> s("a light with a knob");
  s.flatten(&KnobbedLight::light, shaft::light_schema());
  s.feeds_all(shaft::kFeedsShadows);
  s.number("knob", &KnobbedLight::knob, 1.0, "", "a new light field", Range::any());
  s.feeds_all(shaft::kFeedsNothing);
  s.number("label", &KnobbedLight::label, 0.0, "", "a field the shadows do not depend on", Range::any());
  const auto key = [&](const Json& doc) {
    const KnobbedLight l = s.parse(ParamReader(doc, "l.json"), ReadContext{});
    return s.key(s.write(l), shaft::kFeedsShadows).dump();
  };
  const Json base = {{"type", "spot"}, {"position", {0, 0, 3}}};
  Json knob = base, label = base;
  knob["knob"] = 2.0;
  label["label"] = 5.0;
  EXPECT_NE(key(base), key(knob));
  EXPECT_EQ(key(base), key(label));
  // Every declared field of the light itself is in the key too.
  Json cone = base;
  cone["cone_angle"] = 20.0;
  EXPECT_NE(key(base), key(cone));
}

Json minimal_scene() {
  return {{"lights", {{{"type", "spot"}, {"position", {0, 0, 3}}}}}, {"volume", {{"path", "dust.vdb"}}}};
}

// Every field a light of each type declares, changed alone, changes the scene's shadow key;
// a camera change does not.
TEST(Schema, TheSceneShadowKeyCoversEveryDeclaredLightField) {
  for (const char* type : {"spot", "point", "directional", "ambient"}) {
    Json doc = minimal_scene();
    doc["lights"][0] = {{"type", type}};
    const shaft::Scene scene = shaft::parse_scene(doc, "/s/scene.json", "/s");
    const std::string key = shaft::scene_key(scene, shaft::kFeedsShadows).dump();
    const Json light = scene.resolved["lights"][0];
    size_t changed = 0;
    for (const auto& f : shaft::light_schema().fields()) {
      if (!light.contains(f.key) || f.key == "type") continue;
      Json l = light;
      Json& v = l[f.key];
      if (v.is_boolean()) v = !v.get<bool>();
      else if (v.is_number()) v = v.get<double>() * 0.5 + (f.key == "soft_edge" ? 0.0 : 0.25);
      else if (v.is_array()) v[0] = v[0].get<double>() > 0.5 ? 0.25 : 0.5;
      Json d = doc;
      d["lights"][0] = l;
      const shaft::Scene s2 = shaft::parse_scene(d, "/s/scene.json", "/s");
      EXPECT_NE(shaft::scene_key(s2, shaft::kFeedsShadows).dump(), key) << type << "." << f.key;
      ++changed;
    }
    EXPECT_GE(changed, 2u) << type;
    Json cam = doc;
    cam["camera"]["fov"] = 30;
    EXPECT_EQ(shaft::scene_key(shaft::parse_scene(cam, "/s/scene.json", "/s"), shaft::kFeedsShadows).dump(), key);
  }
}

// Every bundled scene and recipe: parse → resolve → parse gives the identical resolved document.
TEST(Schema, EveryBundledFileRoundTripsToItsResolvedDocument) {
  namespace fs = std::filesystem;
  size_t scenes = 0, recipes = 0;
  for (const char* dir : {"/grids", "/bench/trade"}) {
    for (const auto& e : fs::directory_iterator(std::string(SHAFT_SOURCE_DIR) + dir)) {
      const std::string path = e.path().string();
      if (e.path().extension() != ".json") continue;
      if (path.find(".recipe.json") != std::string::npos) {
        const shaft::Recipe r = shaft::load_recipe(path, {});
        const shaft::Recipe again = shaft::parse_recipe(r.resolved, path);
        EXPECT_EQ(again.resolved.dump(), r.resolved.dump()) << path;
        ++recipes;
      } else {
        const shaft::Scene s = shaft::load_scene(path);
        const shaft::Scene again = shaft::parse_scene(s.resolved, path, e.path().parent_path().string());
        EXPECT_EQ(again.resolved.dump(), s.resolved.dump()) << path;
        ++scenes;
      }
    }
  }
  EXPECT_GE(scenes, 7u);
  EXPECT_GE(recipes, 7u);
}

// The presets are per-field declarations: preset_values gathers them, the help lists them.
TEST(Schema, PresetsAreDeclaredOnTheirFields) {
  const Json final_ = shaft::preset_values("final");
  EXPECT_EQ(final_["spp"], 8);
  EXPECT_EQ(final_["neighbours"], 4);
  size_t declared = 0;
  for (const auto* node : {static_cast<const shaft::SchemaNode*>(&shaft::model_schema()),
                           static_cast<const shaft::SchemaNode*>(&shaft::render_schema())})
    for (const auto& f : node->fields())
      for (const auto& [name, value] : f.presets) {
        EXPECT_EQ(shaft::preset_values(name)[f.key], value) << name << " " << f.key;
        ++declared;
      }
  EXPECT_EQ(declared, final_.size() * shaft::preset_names().size());
}

}  // namespace
