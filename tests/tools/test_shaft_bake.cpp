// The shaft-bake tool end to end: real process, real files. Bad input gets one line on
// stderr, a non-zero exit and no output; a failed run leaves the previous output intact.
#include <gtest/gtest.h>

#include <filesystem>

#include <nlohmann/json.hpp>
#include <openvdb/io/File.h>

#include "shaft/io/vdb_io.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;
using shaft_test::run;
using shaft_test::write_text;

const std::string kBake = SHAFT_BAKE_EXE;

struct BadCase {
  const char* name;
  const char* recipe;   // written to r.json (nullptr: no recipe file)
  const char* args;     // after the recipe
  const char* message;  // expected in the error line
};

TEST(ShaftBake, BadInputGetsOneLineAndNoOutput) {
  const std::string dir = shaft_test::scratch_dir("bake-bad");
  const BadCase cases[] = {
      {"syntax", "{\n  \"density\": {\"mu\": 2,,}\n}", "", "r.json:2:"},
      {"type", R"({"density": {"mu": "two"}})", "", "density.mu: expected a number"},
      {"unknown", R"({"density": {"muu": 2}})", "", "did you mean \"mu\""},
      {"sigma0", R"({"density": {"sigma": 0}})", "", "density.sigma"},
      {"sigma<0", R"({"density": {"sigma": -0.5}})", "", "density.sigma"},
      {"range", R"({"density": {"x_min": 3, "x_max": 1}})", "", "density.x_max: expected a value above x_min"},
      {"voxel0", R"({"domain": {"voxel_size": 0}})", "", "domain.voxel_size"},
      {"voxelNaN", R"({})", "--set domain.voxel_size=nan", "domain.voxel_size"},
      {"huge", R"({"domain": {"min": [-1e3,-1e3,-1e3], "max": [1e3,1e3,1e3], "voxel_size": 1e-3}})", "",
       "would need about"},
      {"grid", R"({"density": {"drivers": [{"type": "grid", "file": "nope.vdb"}]}})", "", "nope.vdb"},
      {"option", R"({})", "--frobnicate", "--help"},
      {"threads", R"({})", "--threads -3", "--threads"},
  };
  for (const auto& c : cases) {
    write_text(dir + "/r.json", c.recipe);
    const std::string out = dir + "/out.vdb";
    const auto r = run(kBake, "'" + dir + "/r.json' -o '" + out + "' " + c.args);
    EXPECT_EQ(r.exit_code, 2) << c.name << ": " << r.err;
    EXPECT_EQ(shaft_test::line_count(r.err), 1) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.name << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.name;
  }
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

TEST(ShaftBake, UnwritableOutputAndOutputOverInputAreRefused) {
  const std::string dir = shaft_test::scratch_dir("bake-paths");
  write_text(dir + "/r.json", R"({"domain": {"voxel_size": 0.1}})");
  auto r = run(kBake, "'" + dir + "/r.json' -o /nonexistent-dir/out.vdb");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("/nonexistent-dir"), std::string::npos) << r.err;
  r = run(kBake, "'" + dir + "/r.json' -o '" + dir + "/../bake-paths/r.json'");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("names an input"), std::string::npos) << r.err;
  EXPECT_EQ(shaft_test::slurp(dir + "/r.json"), R"({"domain": {"voxel_size": 0.1}})");
}

TEST(ShaftBake, FailedRunLeavesThePreviousOutputIntact) {
  const std::string dir = shaft_test::scratch_dir("bake-keep");
  write_text(dir + "/out.vdb", "previous output");
  const auto r = run(kBake, "-o '" + dir + "/out.vdb' --set density.sigma=-1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(shaft_test::slurp(dir + "/out.vdb"), "previous output");
}

TEST(ShaftBake, BakesWithOverridesAndReportsASummary) {
  const std::string dir = shaft_test::scratch_dir("bake-ok");
  const auto r = run(kBake, "-o '" + dir + "/d.vdb' --set domain.voxel_size=0.1 --set density.mu=2 --threads 1 --seed 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("active voxels  9261"), std::string::npos) << r.err;  // 21³
  // Voxels −10..10 at 0.1: their outer edges, as shaft-render reports bounds.
  EXPECT_NE(r.err.find("world bounds   (-1.05, -1.05, -1.05) .. (1.05, 1.05, 1.05) (active voxels' outer edges)"),
            std::string::npos)
      << r.err;
  shaft::init_openvdb();
  openvdb::io::File f(dir + "/d.vdb");
  f.open();
  EXPECT_TRUE(f.hasGrid("density"));
  // A small bake keeps its uniform directions as a grid (direction.store auto: hashed only
  // above 2^23 voxels in the domain's box).
  EXPECT_TRUE(f.hasGrid("direction"));
  EXPECT_EQ(f.getMetadata()->metaValue<double>("shaft:density.mu"), 2.0);
  EXPECT_EQ(f.getMetadata()->metaValue<int64_t>("shaft:seed"), 3);
}

// The resolved recipe names the default driver that is used (one white driver), and a
// recipe that writes it out bakes the same grid.
TEST(ShaftBake, PrintRecipeShowsTheDefaultDriver) {
  const auto r = run(kBake, "--print-recipe");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["density"]["drivers"].size(), 1u) << r.out;
  EXPECT_EQ(j["density"]["drivers"][0]["type"], "white");
  const std::string dir = shaft_test::scratch_dir("bake-driver");
  write_text(dir + "/explicit.json", R"({"density": {"drivers": [{"type": "white"}]}, "domain": {"voxel_size": 0.2}})");
  ASSERT_EQ(run(kBake, "'" + dir + "/explicit.json' -o '" + dir + "/a.vdb' --quiet").exit_code, 0);
  ASSERT_EQ(run(kBake, "-o '" + dir + "/b.vdb' --set domain.voxel_size=0.2 --quiet").exit_code, 0);
  shaft::init_openvdb();
  const auto grid = [](const std::string& path) {
    openvdb::io::File f(path);
    f.open();
    auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid("density"));
    std::vector<float> v;
    for (auto it = g->cbeginValueOn(); it; ++it) v.push_back(*it);
    return v;
  };
  EXPECT_EQ(grid(dir + "/a.vdb"), grid(dir + "/b.vdb"));
}

// A --set value that is wrong names the option, not the recipe file.
TEST(ShaftBake, SetErrorsNameTheOption) {
  const auto r = run(kBake, "-o /tmp/never.vdb --set density.sigma=0");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--set density.sigma=0: density.sigma: expected"), std::string::npos) << r.err;
  const auto shape = run(kBake, "-o /tmp/never.vdb --set domain.shape=cube");
  EXPECT_NE(shape.err.find("did you mean \"box\""), std::string::npos) << shape.err;
}

TEST(ShaftBake, HelpRecipeListsKeysWithUnits) {
  const auto r = run(kBake, "--help-recipe");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("domain.voxel_size"), std::string::npos);
  EXPECT_NE(r.out.find("[world units]"), std::string::npos);
  // No key is marked required that a recipe may leave out: the bake of the empty recipe
  // works, and the one required key is a grid driver's file.
  size_t at = 0, count = 0;
  while ((at = r.out.find("(required)", at)) != std::string::npos) {
    const auto start = r.out.rfind("\n  ", at) + 3;
    EXPECT_EQ(r.out.substr(start, r.out.find(' ', start) - start), "density.drivers[].file");
    ++at;
    ++count;
  }
  EXPECT_EQ(count, 1u) << r.out;
}

// Every bundled recipe bakes (coarsened for speed) and opens in OpenVDB's own vdb_print
// with the expected grids and classes.
TEST(ShaftBake, BundledRecipesOpenInVdbPrint) {
  const std::string dir = shaft_test::scratch_dir("bake-bundled");
  const bool have_vdb_print = std::system("command -v vdb_print >/dev/null 2>&1") == 0;
  int recipes = 0;
  for (const auto& e : fs::directory_iterator(std::string(SHAFT_SOURCE_DIR) + "/grids")) {
    const std::string name = e.path().filename().string();
    if (name.size() < 12 || name.substr(name.size() - 12) != ".recipe.json") continue;
    ++recipes;
    const std::string out = dir + "/" + name + ".vdb";
    const auto r = run(kBake, "'" + e.path().string() + "' -q -o '" + out + "' --set domain.voxel_size=0.08");
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    if (!have_vdb_print) continue;
    const auto p = run("vdb_print", "-l -m '" + out + "'");
    ASSERT_EQ(p.exit_code, 0) << name << ": " << p.err;
    EXPECT_NE(p.out.find("Name: density"), std::string::npos) << name;
    EXPECT_NE(p.out.find("class: fog volume"), std::string::npos) << name;
    EXPECT_NE(p.out.find("creator: shaft-bake"), std::string::npos) << name;
    EXPECT_NE(p.out.find("shaft:recipe"), std::string::npos) << name;
  }
  EXPECT_GE(recipes, 4);
  EXPECT_TRUE(have_vdb_print || std::getenv("CI") == nullptr) << "CI must have vdb_print (libopenvdb-tools)";
}

}  // namespace

namespace {

// SIGINT stops a long bake within a second, with exit 130 and no output file.
TEST(ShaftBake, InterruptStopsCleanly) {
  const std::string dir = shaft_test::scratch_dir("bake-int");
  const std::string out = dir + "/big.vdb";
  write_text(out, "previous");
  // Kill once the bake reports progress (so the handler is surely installed), then time
  // how long the process takes to exit.
  const std::string cmd = "'" + kBake + "' -o '" + out + "' --set domain.voxel_size=0.004 --set direction.model=none 2>'" +
                          dir + "/err' & pid=$!; for i in $(seq 600); do grep -q baking '" + dir +
                          "/err' && break; sleep 0.05; done; start=$(date +%s%N); kill -INT $pid; wait $pid; "
                          "code=$?; end=$(date +%s%N); echo $code $(( (end - start) / 1000000 )) > '" + dir + "/result'";
  write_text(dir + "/run.sh", cmd + "\n");
  ASSERT_EQ(std::system(("bash '" + dir + "/run.sh'").c_str()), 0);
  int code = -1, ms = -1;
  std::istringstream(shaft_test::slurp(dir + "/result")) >> code >> ms;
  EXPECT_EQ(code, 130) << shaft_test::slurp(dir + "/err");
  EXPECT_LT(ms, 1000);
  EXPECT_TRUE(shaft_test::slurp(out) == "previous") << "the previous output was replaced";
}

}  // namespace
