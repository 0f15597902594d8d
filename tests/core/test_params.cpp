// Strict parameter reading: syntax errors with line:column, unknown keys with suggestions,
// typed values with ranges, and --set overrides.
#include <gtest/gtest.h>

#include "shaft/core/error.h"
#include "shaft/core/params.h"

namespace {

using shaft::InputError;
using shaft::Json;
using shaft::ParamReader;
using shaft::Range;

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Params, SyntaxErrorNamesLineAndColumn) {
  const std::string msg = error_of([] { shaft::parse_json_text("{\n  \"a\": 1,\n  \"b\": ]\n}", "r.json"); });
  EXPECT_NE(msg.find("r.json:3:8"), std::string::npos) << msg;
}

TEST(Params, NumberOverflowIsAnInputErrorWithPosition) {
  // Found by fuzzing: nlohmann throws out_of_range (not parse_error) for 1e999.
  const std::string msg = error_of([] { shaft::parse_json_text("{\"a\":\n 1e999}", "r.json"); });
  EXPECT_NE(msg.find("r.json:2:2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("number overflow"), std::string::npos) << msg;
}

// Issue 17: a file of a few hundred thousand `[` inside an object crashed shaft-bake and
// shaft-render with SIGSEGV (the parse succeeded; recursive copies and dump() of the
// parsed value overflowed the stack). Nesting is now bounded before parsing.
TEST(Params, DeepNestingIsRefusedBeforeParsing) {
  const std::string deep = "{\"density\":\n" + std::string(300000, '[') + std::string(300000, ']') + "}";
  const std::string msg = error_of([&] { shaft::parse_json_text(deep, "r.json"); });
  // The 64th '[' is level 65: line 2, column 64.
  EXPECT_NE(msg.find("r.json:2:64: JSON nesting deeper than 64 levels"), std::string::npos) << msg;
  // Exactly at the limit parses; one more level does not.
  const auto nest = [](int levels) { return std::string(size_t(levels), '[') + std::string(size_t(levels), ']'); };
  EXPECT_EQ(error_of([&] { shaft::parse_json_text(nest(shaft::kMaxJsonDepth), "r.json"); }), "");
  EXPECT_NE(error_of([&] { shaft::parse_json_text(nest(shaft::kMaxJsonDepth + 1), "r.json"); }).find("nesting"),
            std::string::npos);
  // Objects count as levels too.
  std::string objects;
  for (int i = 0; i <= shaft::kMaxJsonDepth; ++i) objects += "{\"a\":";
  objects += "1" + std::string(size_t(shaft::kMaxJsonDepth) + 1, '}');
  EXPECT_NE(error_of([&] { shaft::parse_json_text(objects, "r.json"); }).find("nesting deeper"), std::string::npos);
}

TEST(Params, BracketsInStringsAndCommentsDoNotCountAsNesting) {
  const std::string many(1000, '[');
  const std::string text = "{\"name\": \"" + many + "\\\"" + many + "\", // " + many + "\n /* " + many +
                           " */ \"b\": [[1]]}";
  const Json j = shaft::parse_json_text(text, "r.json");
  EXPECT_EQ(j["name"].get<std::string>(), many + "\"" + many);
  EXPECT_EQ(j["b"][0][0].get<int>(), 1);
}

TEST(Params, WideInputsParse) {
  // Wide is fine: a 200,000-element array and an object of 20,000 keys at depth 2.
  std::string arr = "{\"a\": [";
  for (int i = 0; i < 200000; ++i) arr += (i ? ",[" : "[") + std::to_string(i) + "]";
  arr += "]}";
  EXPECT_EQ(shaft::parse_json_text(arr, "w.json")["a"].size(), 200000u);
  std::string obj = "{";
  for (int i = 0; i < 20000; ++i) obj += (i ? ",\"k" : "\"k") + std::to_string(i) + "\": {\"v\": " + std::to_string(i) + "}";
  obj += "}";
  EXPECT_EQ(shaft::parse_json_text(obj, "w.json").size(), 20000u);
}

TEST(Params, DeepSetOverrideIsRefused) {
  Json doc = Json::object();
  const std::string msg =
      error_of([&] { shaft::apply_override(doc, "density.mu=" + std::string(5000, '[') + std::string(5000, ']')); });
  EXPECT_NE(msg.find("--set density.mu:1:65: JSON nesting deeper than 64 levels"), std::string::npos) << msg;
}

TEST(Params, UnknownKeySuggestsNearest) {
  const Json j = Json::parse(R"({"sigma": 1, "mue": 2})");
  ParamReader r(j, "r.json", "density");
  r.number("sigma", 0.5, "", "σ");
  r.number("mu", 0.5, "", "μ");
  const std::string msg = error_of([&] { r.finish(); });
  EXPECT_NE(msg.find("r.json: density.mue: unknown key"), std::string::npos) << msg;
  EXPECT_NE(msg.find("did you mean \"mu\""), std::string::npos) << msg;
}

TEST(Params, WrongTypeAndRangeNameValueAndExpectation) {
  const Json j = Json::parse(R"({"sigma": -1, "name": 3, "mode": "gabr"})");
  ParamReader r(j, "r.json");
  std::string msg = error_of([&] { r.number("sigma", 0.5, "", "σ", Range::positive()); });
  EXPECT_NE(msg.find("r.json: sigma: expected a number in (0, inf), found -1"), std::string::npos) << msg;
  msg = error_of([&] { r.string("name", "x", "a name"); });
  EXPECT_NE(msg.find("expected a string, found 3"), std::string::npos) << msg;
  msg = error_of([&] { r.choice("mode", "white", {"white", "gabor"}, "driver"); });
  EXPECT_NE(msg.find("did you mean \"gabor\""), std::string::npos) << msg;
}

TEST(Params, DefaultsApplyAndDocsAreGathered) {
  shaft::ParamDocs docs;
  ParamReader r(Json::object(), "r.json", "", &docs);
  EXPECT_EQ(r.number("voxel_size", 0.05, "world units", "voxel edge"), 0.05);
  EXPECT_EQ(r.integer("seed", 7, "", "seed"), 7);
  auto child = r.object("density", "density model");
  EXPECT_EQ(child.number("mu", 0.5, "", "μ"), 0.5);
  ASSERT_EQ(docs.size(), 4u);
  EXPECT_EQ(docs[3].path, "density.mu");
  EXPECT_NE(shaft::format_param_docs(docs).find("world units"), std::string::npos);
}

TEST(Params, IntegersRejectFractionsAndOverflow) {
  const Json j = Json::parse(R"({"a": 2.5, "b": 1e30, "c": 4.0})");
  ParamReader r(j, "r.json");
  EXPECT_FALSE(error_of([&] { r.integer("a", 0, "", ""); }).empty());
  EXPECT_FALSE(error_of([&] { r.integer("b", 0, "", ""); }).empty());
  EXPECT_EQ(r.integer("c", 0, "", ""), 4);
}

TEST(Params, OverridesSetNestedValues) {
  Json doc = Json::parse(R"({"density": {"mu": 0.5}, "lights": [{"i": 1}]})");
  shaft::apply_override(doc, "density.mu=2");
  shaft::apply_override(doc, "density.model=gabor");
  shaft::apply_override(doc, "lights.0.i=5");
  shaft::apply_override(doc, "domain.size=[1,2,3]");
  EXPECT_EQ(doc["density"]["mu"], 2);
  EXPECT_EQ(doc["density"]["model"], "gabor");
  EXPECT_EQ(doc["lights"][0]["i"], 5);
  EXPECT_EQ(doc["domain"]["size"][2], 3);
  EXPECT_FALSE(error_of([&] { shaft::apply_override(doc, "nokey"); }).empty());
  EXPECT_FALSE(error_of([&] { shaft::apply_override(doc, "lights.3.i=1"); }).empty());
}

TEST(Params, NonObjectRootIsAnError) {
  EXPECT_FALSE(error_of([] { ParamReader r(Json::parse("[1,2]"), "r.json"); }).empty());
}

// One convention: a key path as messages print it ("lights[0].x") is accepted by --set,
// as is the dotted form ("lights.0.x"); both reach the same element.
TEST(Params, OverrideAcceptsBracketAndDottedIndices) {
  Json a = Json::parse(R"({"lights": [{"x": 1}, {"x": 2}]})"), b = a;
  shaft::apply_override(a, "lights[1].x=5");
  shaft::apply_override(b, "lights.1.x=5");
  EXPECT_EQ(a["lights"][1]["x"], 5);
  EXPECT_EQ(a, b);
  EXPECT_EQ(shaft::override_key_path("lights.1.x=5"), "lights[1].x");
  EXPECT_EQ(shaft::override_key_path("lights[1].x=5"), "lights[1].x");
  const std::string msg = error_of([&] { shaft::apply_override(a, "lights[7].x=1"); });
  EXPECT_NE(msg.find("lights[7]: expected an index below 2"), std::string::npos) << msg;
}

// Text that is meant as a number or array but is not JSON is refused with how to write it;
// a bare word stays a string.
TEST(Params, MalformedJsonValuesAreRefusedWithAHint) {
  Json doc = Json::object();
  for (const char* bad : {"a.b=.02", "a.b=1,5", "a.b=[1, 2", "a.b={x}", "a.b=-.5"}) {
    const std::string msg = error_of([&] { shaft::apply_override(doc, bad); });
    EXPECT_NE(msg.find("is not valid JSON"), std::string::npos) << bad << ": " << msg;
    EXPECT_NE(msg.find("0.02 (not .02"), std::string::npos) << msg;
  }
  shaft::apply_override(doc, "a.b=table");
  EXPECT_EQ(doc["a"]["b"], "table");
  shaft::apply_override(doc, "a.c=0.02");
  EXPECT_EQ(doc["a"]["c"], 0.02);
}

// A message about a key that a --set gave names the option, not the file; a bare word where
// a number is expected says it was read as a string.
TEST(Params, ErrorsFromOverridesNameTheOption) {
  Json doc = Json::parse(R"({"density": {"mu": 1}})");
  const std::vector<std::string> sets{"density.sigma=-1", "density.x_max=wide"};
  for (const auto& o : sets) shaft::apply_override(doc, o);
  std::string msg = error_of([&] {
    ParamReader r(doc, "r.json");
    r.attribute_overrides({sets[0]});
    ParamReader d = r.object("density", "");
    d.number("mu", 0.5, "", "");
    d.number("sigma", 0.5, "", "", Range::positive());
  });
  EXPECT_EQ(msg.rfind("--set density.sigma=-1: density.sigma: expected a number in (0, inf)", 0), 0u) << msg;
  msg = error_of([&] {
    ParamReader r(doc, "r.json");
    r.attribute_overrides(sets);
    ParamReader d = r.object("density", "");
    d.number("x_max", 10, "", "");
  });
  EXPECT_EQ(msg.rfind("--set density.x_max=wide: density.x_max: expected", 0), 0u) << msg;
  EXPECT_NE(msg.find("not valid JSON, so it was read as a string"), std::string::npos) << msg;
  // Keys the file gave still name the file.
  msg = error_of([&] {
    ParamReader r(Json::parse(R"({"density": {"mu": "x"}})"), "r.json");
    r.attribute_overrides(sets);
    r.object("density", "").number("mu", 0.5, "", "");
  });
  EXPECT_EQ(msg.rfind("r.json: density.mu: expected", 0), 0u) << msg;
  // An unknown key from a --set names the option as well.
  msg = error_of([&] {
    Json d2 = Json::object();
    shaft::apply_override(d2, "densty.mu=1");
    ParamReader r(d2, "r.json");
    r.attribute_overrides({"densty.mu=1"});
    r.object("density", "");
    r.finish();
  });
  EXPECT_EQ(msg.rfind("--set densty.mu=1: densty: unknown key (did you mean \"density\"?)", 0), 0u) << msg;
}

// Choices suggest by meaning where spelling would mislead: a "cube" is a box, not a "cone".
TEST(Params, ChoiceSuggestsByMeaning) {
  const Json j = Json::parse(R"({"shape": "cube", "type": "sun", "other": "bxo"})");
  ParamReader r(j, "r.json");
  std::string msg = error_of([&] { r.choice("shape", "box", {"box", "sphere", "cone"}, ""); });
  EXPECT_NE(msg.find("did you mean \"box\""), std::string::npos) << msg;
  msg = error_of([&] { r.choice("type", "spot", {"spot", "point", "directional", "ambient"}, ""); });
  EXPECT_NE(msg.find("did you mean \"directional\""), std::string::npos) << msg;
  msg = error_of([&] { r.choice("other", "box", {"box", "sphere", "cone"}, ""); });
  EXPECT_NE(msg.find("did you mean \"box\""), std::string::npos) << msg;
}

}  // namespace
