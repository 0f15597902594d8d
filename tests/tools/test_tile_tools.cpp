// shaft-render --region/--tile/--resume and shaft-merge end to end: tiles carry the full
// frame as display window and a fingerprint of the render; merged, they are the full
// render bit for bit; shaft-merge refuses a broken set with exit 2 and writes nothing.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "render_fixtures.h"
#include "shaft/io/image_io.h"

#if defined(SHAFT_RENDER_EXE) && defined(SHAFT_MERGE_EXE) && defined(SHAFT_DIFF_EXE)

namespace {

using shaft::Json;
using namespace shaft_test;
namespace fs = std::filesystem;

class TileTools : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.hi = openvdb::Coord(15);
    g.field = [](const openvdb::Coord& c) { return float(((c.x() * 5 + c.y() * 3 + c.z()) % 7) / 6.0); };
    write_grid(dir_ + "/dust.vdb", g);
    const Json scene = {
        {"version", 1},
        {"camera", {{"from", {0.8, -3.0, 0.8}}, {"to", {0.8, 0.8, 0.8}}, {"fov", 40}, {"resolution", {33, 21}}}},
        {"lights", Json::array({{{"type", "spot"}, {"position", {0.8, 0.8, 4.0}}, {"direction", {0, 0, -1}},
                                 {"cone_angle", 20}, {"intensity", 10}}})},
        {"geometry", Json::array({{{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {5, 0, 0}}, {"v", {0, 5, 0}}}})},
        {"volume", {{"path", "dust.vdb"}}},
        {"model", {{"is_gain", 0.0}}},  // no Sun05 table per process: fast (test_region covers I_s)
        {"render", {{"spp", 2}}}};
    write_text(dir_ + "/scene.json", scene.dump());
  }
  RunResult render(const std::string& args) { return run(SHAFT_RENDER_EXE, "'" + dir_ + "/scene.json' --quiet " + args); }
  std::string tile(int i, int n) { return dir_ + "/t" + std::to_string(i) + "of" + std::to_string(n) + ".exr"; }
  std::string dir_;
};

TEST_F(TileTools, MergedTilesAreTheFullRenderBitForBit) {
  ASSERT_EQ(render("-o " + dir_ + "/full.exr").exit_code, 0);
  for (int n : {1, 4, 6}) {
    std::string tiles;
    for (int i = 0; i < n; ++i) {
      const RunResult r = render("--tile " + std::to_string(i) + "/" + std::to_string(n) + " -o " + tile(i, n));
      ASSERT_EQ(r.exit_code, 0) << r.err;
      tiles += " " + tile(i, n);
    }
    const shaft::ExrImage t = shaft::read_exr(tile(n - 1, n));
    EXPECT_EQ(t.display_width, 33);
    EXPECT_EQ(t.display_height, 21);
    EXPECT_EQ(t.x0 + t.width, 33);
    EXPECT_EQ(t.y0 + t.height, 21);
    EXPECT_EQ(t.attributes.at("shaft:fingerprint").size(), 32u);
    EXPECT_NE(t.attributes.at("shaft:inputs").find("dust.vdb"), std::string::npos);
    const RunResult m = run(SHAFT_MERGE_EXE, tiles + " -o " + dir_ + "/merged.exr");
    ASSERT_EQ(m.exit_code, 0) << m.err;
    EXPECT_NE(m.err.find(std::to_string(n) + " tiles"), std::string::npos) << m.err;
    const RunResult d = run(SHAFT_DIFF_EXE, "--exact " + dir_ + "/merged.exr " + dir_ + "/full.exr");
    EXPECT_EQ(d.exit_code, 0) << n << " tiles: " << d.out;
    EXPECT_EQ(shaft::read_exr(dir_ + "/merged.exr").attributes.at("shaft:scene"),
              shaft::read_exr(dir_ + "/full.exr").attributes.at("shaft:scene"));
  }
  // A region is the same pixels too; shaft-diff --exact sees a one-bit change.
  ASSERT_EQ(render("--region 5,3,29,17 -o " + dir_ + "/region.exr").exit_code, 0);
  ASSERT_EQ(run(SHAFT_MERGE_EXE, dir_ + "/region.exr " + tile(0, 4) + " " + tile(1, 4) + " " + tile(2, 4) + " " +
                                     tile(3, 4) + " -o " + dir_ + "/merged.exr").exit_code, 0);
  EXPECT_EQ(run(SHAFT_DIFF_EXE, "--exact " + dir_ + "/merged.exr " + dir_ + "/full.exr").exit_code, 0);
  ASSERT_EQ(render("--seed 9 -o " + dir_ + "/seed9.exr").exit_code, 0);
  const RunResult d = run(SHAFT_DIFF_EXE, "--exact " + dir_ + "/seed9.exr " + dir_ + "/full.exr");
  EXPECT_EQ(d.exit_code, 1) << d.out;
  EXPECT_NE(d.out.find("differ"), std::string::npos);
}

TEST_F(TileTools, TheFingerprintFollowsSeedSceneAndInputs) {
  auto fp = [&](const std::string& args) {
    EXPECT_EQ(render("--tile 0/2 -o " + dir_ + "/fp.exr " + args).exit_code, 0);
    return shaft::read_exr(dir_ + "/fp.exr").attributes.at("shaft:fingerprint");
  };
  const std::string base = fp("");
  EXPECT_EQ(fp(""), base);
  EXPECT_EQ(fp("--threads 1"), base);
  EXPECT_NE(fp("--seed 1"), base);
  EXPECT_NE(fp("--set render.step=0.5"), base);
  // Same grid file name, other content.
  GridSpec g;
  g.hi = openvdb::Coord(15);
  g.density = 0.25f;
  write_grid(dir_ + "/dust.vdb", g);
  EXPECT_NE(fp(""), base);
}

TEST_F(TileTools, ResumeSkipsOnlyAFinishedIdenticalRender) {
  ASSERT_EQ(render("--tile 1/4 -o " + tile(1, 4)).exit_code, 0);
  const auto t0 = fs::last_write_time(tile(1, 4));
  RunResult r = run(SHAFT_RENDER_EXE, "'" + dir_ + "/scene.json' --tile 1/4 --resume -o " + tile(1, 4));
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.err.find("is already this render"), std::string::npos) << r.err;
  EXPECT_EQ(fs::last_write_time(tile(1, 4)), t0);
  // Another tile, another seed or a damaged file is rendered again.
  for (const std::string args : {"--tile 2/4", "--tile 1/4 --seed 3"}) {
    r = run(SHAFT_RENDER_EXE, "'" + dir_ + "/scene.json' " + args + " --resume -o " + tile(1, 4));
    EXPECT_EQ(r.exit_code, 0);
    EXPECT_EQ(r.err.find("is already this render"), std::string::npos) << args;
  }
  write_text(tile(1, 4), "garbage");
  r = run(SHAFT_RENDER_EXE, "'" + dir_ + "/scene.json' --tile 1/4 --resume -o " + tile(1, 4));
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(shaft::read_exr(tile(1, 4)).x0, 16);
}

TEST_F(TileTools, BadRegionOptionsAreOneLineErrors) {
  for (const std::string args : {"--region 0,0,34,21", "--region 1,2,3", "--tile 4/4", "--tile 0/0",
                                  "--tile 1/4 --region 0,0,2,2"}) {
    const RunResult r = render(args + " -o " + dir_ + "/bad.exr");
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(dir_ + "/bad.exr")) << args;
  }
}

TEST_F(TileTools, MergeRefusesBrokenSetsWithExit2AndWritesNothing) {
  for (int i = 0; i < 4; ++i) ASSERT_EQ(render("--tile " + std::to_string(i) + "/4 -o " + tile(i, 4)).exit_code, 0);
  ASSERT_EQ(render("--tile 3/4 --seed 5 -o " + dir_ + "/other.exr").exit_code, 0);
  const std::string out = dir_ + "/merged.exr";
  struct Case {
    std::string tiles, message;
  };
  const Case cases[] = {
      {tile(0, 4) + " " + tile(1, 4) + " " + tile(2, 4), "pixels [16, 33) × [10, 21) are in no tile"},
      {tile(0, 4) + " " + tile(1, 4) + " " + tile(2, 4) + " " + dir_ + "/other.exr", "other.exr: fingerprint"},
      {tile(0, 4) + " " + dir_ + "/missing.exr", "missing.exr: "},
      {"", "missing TILES.exr"},
  };
  for (const Case& c : cases) {
    const RunResult r = run(SHAFT_MERGE_EXE, c.tiles + " -o " + out);
    EXPECT_EQ(r.exit_code, 2) << c.tiles;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
  const RunResult r = run(SHAFT_MERGE_EXE, tile(0, 4) + " " + tile(1, 4) + " -o " + tile(1, 4));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("names an input"), std::string::npos) << r.err;
}

}  // namespace

#endif
