// The bake recipe: defaults, validation messages, overrides, and the generated reference.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/params.h"

namespace {

using shaft::Json;

std::string error_of(const std::string& text) {
  try {
    shaft::parse_recipe(Json::parse(text), "r.json");
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Recipe, DefaultIsThePapersSetting) {
  const shaft::Recipe r = shaft::parse_recipe(Json::object(), "r.json");
  EXPECT_EQ(r.density.mu, 0.5);
  EXPECT_EQ(r.density.sigma, 0.5);
  ASSERT_EQ(r.density.drivers.size(), 1u);
  EXPECT_EQ(r.density.drivers[0].type, shaft::DriverSpec::Type::kWhite);
  EXPECT_EQ(r.direction.model, shaft::DirectionSpec::Model::kUniform);
  // The resolved document carries every default, so a file says how to re-bake it.
  EXPECT_EQ(r.resolved["density"]["mu"], 0.5);
  EXPECT_EQ(r.resolved["domain"]["voxel_size"], 0.02);
  EXPECT_EQ(r.resolved["seed"], 0);
}

TEST(Recipe, RejectsBadValuesNamingKeyValueAndExpectation) {
  EXPECT_NE(error_of(R"({"density": {"sigma": 0}})").find("density.sigma: expected a number in (0"), std::string::npos);
  EXPECT_NE(error_of(R"({"density": {"sigma": -1}})").find("found -1"), std::string::npos);
  EXPECT_NE(error_of(R"({"density": {"x_min": 5, "x_max": 1}})").find("density.x_max: expected a value above x_min"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"domain": {"voxel_size": 0}})").find("domain.voxel_size"), std::string::npos);
  EXPECT_NE(error_of(R"({"domain": {"voxel_size": "fine"}})").find("found \"fine\""), std::string::npos);
  EXPECT_NE(error_of(R"({"domain": {"min": [0, 0, 0], "max": [1, -1, 1]}})").find("domain.max"), std::string::npos);
  EXPECT_NE(error_of(R"({"density": {"drivers": [{"type": "grid", "file": "g.vdb", "min": 1, "max": 0}]}})")
                .find("density.drivers[0].max"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"version": 99})").find("newer than this shaft-bake"), std::string::npos);
}

TEST(Recipe, UnknownKeysAreErrorsWithSuggestions) {
  const std::string msg = error_of(R"({"density": {"sigam": 0.1}})");
  EXPECT_NE(msg.find("density.sigam: unknown key (did you mean \"sigma\"?)"), std::string::npos) << msg;
  EXPECT_NE(error_of(R"({"denisty": {}})").find("did you mean \"density\""), std::string::npos);
  EXPECT_NE(error_of(R"({"density": {"drivers": [{"type": "radial", "raduis": 2}]}})").find("did you mean \"radius\""),
            std::string::npos);
  // A key of another branch is unknown here: `radius` belongs to the sphere, not the box.
  EXPECT_NE(error_of(R"({"domain": {"shape": "box", "radius": 2}})").find("domain.radius: unknown key"),
            std::string::npos);
}

TEST(Recipe, OverridesAndSeed) {
  const uint64_t seed = 42;
  const shaft::Recipe r = shaft::load_recipe("", {"density.mu=2", "density.sigma=0.1", "domain.shape=sphere"}, &seed);
  EXPECT_EQ(r.density.mu, 2.0);
  EXPECT_EQ(r.density.sigma, 0.1);
  EXPECT_EQ(r.domain.shape, shaft::DomainSpec::Shape::kSphere);
  EXPECT_EQ(r.seed, 42u);
}

TEST(Recipe, GridDriverPathIsRelativeToTheRecipe) {
  const shaft::Recipe r = shaft::parse_recipe(
      Json::parse(R"({"density": {"drivers": [{"type": "grid", "file": "smoke.vdb"}]}})"), "/data/recipes/r.json");
  EXPECT_EQ(r.density.drivers[0].file, "/data/recipes/smoke.vdb");
  ASSERT_EQ(r.inputs().size(), 2u);
  EXPECT_EQ(r.inputs()[1], "/data/recipes/smoke.vdb");
}

TEST(Recipe, ReferenceListsEveryBranch) {
  const std::string ref = shaft::recipe_reference();
  for (const char* key : {"domain.voxel_size", "domain.radius", "domain.half_angle", "density.mu",
                          "density.drivers[].falloff", "density.drivers[].file", "density.gabor.frequency",
                          "direction.count", "output.half_float"})
    EXPECT_NE(ref.find(key), std::string::npos) << key;
  EXPECT_NE(ref.find("world units"), std::string::npos);
}

}  // namespace

namespace {

// The fuzz corpus of tests/fuzz/fuzz_recipe.cpp replayed (deep and wide seeds included,
// issue 17): every input is a recipe or one InputError, never a crash.
TEST(Recipe, FuzzCorpusParsesOrFailsCleanly) {
  int parsed = 0, refused = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::string(SHAFT_SOURCE_DIR) + "/tests/fuzz/corpus/recipe")) {
    std::ifstream in(e.path(), std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    try {
      const shaft::Recipe r = shaft::parse_recipe(shaft::parse_json_text(text, "fuzz.json"), "/tmp/fuzz/recipe.json");
      (void)r.resolved.dump();
      ++parsed;
    } catch (const shaft::InputError&) {
      ++refused;
    }
  }
  EXPECT_GT(parsed, 0);
  EXPECT_GT(refused, 0);
}

}  // namespace
