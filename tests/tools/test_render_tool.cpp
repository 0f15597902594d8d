// The shaft-render binary end to end: bad scenes give one clear line, a non-zero exit and
// no output file; a good scene writes an EXR with every layer and the resolved scene in
// its header, and an sRGB PNG preview.
#include <gtest/gtest.h>

#include <array>
#include <cstdlib>
#include <limits>
#include <map>
#include <vector>
#include <fstream>
#include <sstream>

#include "render_fixtures.h"
#include "shaft/io/image_io.h"

#ifdef SHAFT_RENDER_EXE

namespace {

using shaft::Json;
using namespace shaft_test;

struct ToolRun {
  int code = 0;
  std::string err, out;
};

std::string slurp(const std::string& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

ToolRun run(const std::string& dir, const std::string& args) {
  const std::string cmd = std::string(SHAFT_RENDER_EXE) + " " + args + " >" + dir + "/stdout.txt 2>" + dir + "/stderr.txt";
  const int status = std::system(cmd.c_str());
  ToolRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.err = slurp(dir + "/stderr.txt");
  r.out = slurp(dir + "/stdout.txt");
  return r;
}

Json good_scene() {
  return {{"version", 1},
          {"camera", {{"from", {0.8, -3.0, 0.8}}, {"to", {0.8, 0.8, 0.8}}, {"fov", 40}, {"resolution", {32, 24}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {0.8, 0.8, 4.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 20}, {"intensity", 10}}})},
          {"geometry", Json::array({{{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {5, 0, 0}}, {"v", {0, 5, 0}}}})},
          {"volume", {{"path", "dust.vdb"}}},
          {"model", {{"is_gain", 0.0}}}};
}

class Tool : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.hi = openvdb::Coord(15);
    write_grid(dir_ + "/dust.vdb", g);
    GridSpec nodir = g;
    nodir.with_direction = false;
    write_grid(dir_ + "/nodir.vdb", nodir);
  }
  // Writes `scene` (text), runs the tool on it and checks the one-line failure.
  void expect_failure(const std::string& name, const std::string& text, const std::string& message,
                      const std::string& extra = "", int code = 2) {
    SCOPED_TRACE(name);
    const std::string scene = dir_ + "/" + name + ".json", out = dir_ + "/" + name + ".exr";
    write_text(scene, text);
    const ToolRun r = run(dir_, scene + " -o " + out + " --quiet " + extra);
    EXPECT_EQ(r.code, code) << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.err.rfind("shaft-render: error: ", 0), 0u) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
  std::string dir_;
};

TEST_F(Tool, BadScenesFailWithOneClearLine) {
  Json j = good_scene();
  expect_failure("syntax", "{\"version\": 1,\n \"camera\": {]\n}", "syntax.json:2:13: JSON syntax error");
  j = good_scene();
  j["camera"]["fov"] = "wide";
  expect_failure("type", j.dump(), "type.json: camera.fov: expected a number in (0, 179)");
  j = good_scene();
  j["camrea"] = j["camera"];
  expect_failure("unknown", j.dump(), "unknown.json: camrea: unknown key (did you mean \"camera\"?)");
  j = good_scene();
  j["lights"][0]["cone_angel"] = 3;
  expect_failure("unknown_light_key", j.dump(), "lights[0].cone_angel: unknown key (did you mean \"cone_angle\"?)");
  j = good_scene();
  j["volume"]["path"] = "missing.vdb";
  expect_failure("missing_vdb", j.dump(), "missing.vdb: no such file");
  j = good_scene();
  j["geometry"].push_back({{"type", "obj"}, {"path", "missing.obj"}});
  expect_failure("missing_obj", j.dump(), "missing.obj: cannot open OBJ file");
  j = good_scene();
  j["volume"]["density_grid"] = "direction";
  expect_failure("wrong_type", j.dump(), "dust.vdb: grid \"direction\": expected a FloatGrid, found vec3s");
  j = good_scene();
  j["volume"]["density_grid"] = "dens";
  expect_failure("wrong_name", j.dump(), "dust.vdb: no grid named \"dens\"; the file holds \"density\" (float)");
  j = good_scene();
  j["volume"]["path"] = "nodir.vdb";
  j["model"]["is_gain"] = 1.0;
  expect_failure("no_direction", j.dump(), "nodir.vdb: no grid named \"direction\" (needed by the I_s term");
  j = good_scene();
  j["camera"]["resolution"] = {0, 24};
  expect_failure("resolution", j.dump(), "camera.resolution: expected an array [width, height] of integers in [1, 16384]");
  j = good_scene();
  j["camera"]["to"] = {0.8, -9.0, 0.8};
  expect_failure("looking_away", j.dump(), "sees none of the volume");
  j = good_scene();
  j["version"] = 2;
  expect_failure("version", j.dump(), "version: expected 1");
  j = good_scene();
  j["render"] = {{"preset", "fnal"}};
  expect_failure("preset", j.dump(), "did you mean \"final\"");
  expect_failure("no_dir", good_scene().dump(), "does not exist", "--preview /nonexistent/dir/p.png");
  expect_failure("bad_set", good_scene().dump(), "--set render.step=0: render.step: expected a number in [0.001, 1000]",
                 "--set render.step=0");
  expect_failure("bad_set_json", good_scene().dump(), "--set render.step=.5: the value is not valid JSON",
                 "--set render.step=.5");
}

TEST_F(Tool, OutputOverAnInputIsRefused) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  const std::string before = slurp(dir_ + "/dust.vdb");
  for (const std::string& target : {scene, dir_ + "/dust.vdb"}) {
    const ToolRun r = run(dir_, scene + " -o " + target + " --quiet");
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_NE(r.err.find("-o"), std::string::npos) << r.err;
  }
  EXPECT_EQ(slurp(dir_ + "/dust.vdb"), before);
}

TEST_F(Tool, WritesExrLayersHeaderAndPreview) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  const ToolRun r = run(dir_, scene + " -o " + dir_ + "/out.exr --preview " + dir_ + "/out.png --seed 3 --threads 2 --set render.spp=2");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("active voxels"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("march steps"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("peak memory"), std::string::npos) << r.err;
  const shaft::ExrImage img = shaft::read_exr(dir_ + "/out.exr");
  EXPECT_EQ(img.width, 32);
  EXPECT_EQ(img.height, 24);
  for (const char* c : {"R", "G", "B", "A", "Io.R", "Io.G", "Io.B", "Is.R", "Is.G", "Is.B", "depth.Z", "steps.Y"})
    EXPECT_EQ(img.channels.count(c), 1u) << c;
  const Json resolved = Json::parse(img.attributes.at("shaft:scene"));
  EXPECT_EQ(resolved["render"]["seed"], 3);
  EXPECT_EQ(resolved["render"]["spp"], 2);
  EXPECT_EQ(resolved["render"]["preset"], "preview");
  EXPECT_EQ(resolved["model"]["k_c"], 7.0);  // defaults filled in
  EXPECT_NE(img.attributes.at("shaft:libraries").find("OpenVDB"), std::string::npos);
  EXPECT_EQ(img.attributes.at("shaft:seed"), "3");
  EXPECT_TRUE(img.attributes.count("shaft:render_seconds"));
  // The setup is part of the render time; without the I_s term no Sun05 table is built,
  // so the header has no table time (bench/trade_study.py subtracts it where there is one).
  EXPECT_LE(std::stod(img.attributes.at("shaft:setup_seconds")), std::stod(img.attributes.at("shaft:render_seconds")));
  EXPECT_EQ(img.attributes.count("shaft:sun05_table_seconds"), 0u);
  double sum = 0;
  for (float v : img.channels.at("R")) {
    ASSERT_TRUE(std::isfinite(v));
    sum += v;
  }
  EXPECT_GT(sum, 0);
  const std::string png = slurp(dir_ + "/out.png");
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  // No temporaries left behind.
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

TEST_F(Tool, PresetRecordedAndSetOverridesIt) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  const ToolRun r = run(dir_, scene + " -o " + dir_ + "/out.exr --quiet --preset draft --set render.step=1.5");
  ASSERT_EQ(r.code, 0) << r.err;
  const Json resolved = Json::parse(shaft::read_exr(dir_ + "/out.exr").attributes.at("shaft:scene"));
  EXPECT_EQ(resolved["render"]["preset"], "draft");
  EXPECT_EQ(resolved["render"]["step"], 1.5);
  EXPECT_EQ(resolved["render"]["shadow_map_size"], shaft::preset_values("draft")["shadow_map_size"]);
}

TEST_F(Tool, ListGridsAndHelpScene) {
  ToolRun r = run(dir_, "--list-grids " + dir_ + "/dust.vdb");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("density  type=float  class=fog volume  active=4096"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("direction  type=vec3s"), std::string::npos) << r.out;
  r = run(dir_, "--list-grids " + dir_ + "/none.vdb");
  EXPECT_EQ(r.code, 2);
  r = run(dir_, "--help-scene");
  ASSERT_EQ(r.code, 0);
  for (const char* key : {"camera.fov", "VERTICAL", "lights[].cone_angle", "model.k_c", "render.shadow", "degrees"})
    EXPECT_NE(r.out.find(key), std::string::npos) << key;
}

// Hostile OBJ files through the real binary: each fails with one line naming the file
// (and line) and exit 2, before any output exists; a mesh with some zero-area faces renders
// with a warning that counts them.
TEST_F(Tool, HostileObjFilesFailWithOneClearLine) {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  const std::vector<std::array<std::string, 3>> cases{
      {"empty", "", "empty.obj: the OBJ file is empty"},
      {"nan", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "nan.obj:2: expected \"v x y z\" with finite numbers"},
      {"inf", "v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", "inf.obj:2: expected \"v x y z\" with finite numbers"},
      {"overflow", "v 0 0 1e999\n", "overflow.obj:1: expected \"v x y z\" with finite numbers"},
      {"huge", "v 0 0 0\nv 1e300 0 0\nv 0 1 0\nf 1 2 3\n", "huge.obj:2: vertex (1e+300, 0, 0) lies beyond the ±1e15"},
      {"zero", tri + "f 0 1 2\n", "zero.obj:4: bad vertex reference \"0\""},
      {"range", tri + "f 1 2 4\n", "range.obj:4: vertex index 4 out of range (3 vertices so far)"},
      {"relative", tri + "f -1 -2 -4\n", "relative.obj:4: vertex index -4 out of range"},
      {"degenerate", tri + "f 1 1 2\nv 2 0 0\nf 1 2 4\n", "degenerate.obj: all 2 triangles are degenerate"},
      {"nofaces", tri, "nofaces.obj: no faces in OBJ file"}};
  for (const auto& [name, text, message] : cases) {
    write_text(dir_ + "/" + name + ".obj", text);
    Json j = good_scene();
    j["geometry"].push_back({{"type", "obj"}, {"path", name + ".obj"}});
    expect_failure("obj_" + name, j.dump(), message);
  }
  // Too big to read: refused by its size before a byte is parsed (a sparse file, no disk).
  { std::ofstream(dir_ + "/big.obj") << "v 0 0 0\n"; }
  fs::resize_file(dir_ + "/big.obj", uint64_t(1) << 31);
  Json j = good_scene();
  j["geometry"].push_back({{"type", "obj"}, {"path", "big.obj"}});
  expect_failure("obj_big", j.dump(), "big.obj: the OBJ file is 2147483648 bytes, more than the 1 GiB");
  fs::remove(dir_ + "/big.obj");
  j = good_scene();
  j["geometry"].push_back({{"type", "obj"}, {"path", "."}});
  expect_failure("obj_dir", j.dump(), "cannot open OBJ file for reading: not a regular file");
  // A box scaled beyond what float geometry holds.
  j = good_scene();
  j["geometry"].push_back({{"type", "box"}, {"scale", {1e20, 1, 1}}});
  expect_failure("box_huge", j.dump(), "geometry[1]: box: corner lies at (-5e+19, 0, 0) in world space");

  // Some degenerate faces among good ones: rendered, and the warning counts them.
  write_text(dir_ + "/mixed.obj", "v 5 5 2\nv 6 5 2\nv 5 6 2\nv 7 5 2\nf 1 2 3\nf 1 2 4\nf 3 3 1\n");
  j = good_scene();
  j["geometry"].push_back({{"type", "obj"}, {"path", "mixed.obj"}});
  write_text(dir_ + "/mixed.json", j.dump());
  const ToolRun r = run(dir_, dir_ + "/mixed.json -o " + dir_ + "/mixed.exr");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: 2 degenerate (zero-area) OBJ triangles were skipped"), std::string::npos) << r.err;
}

// --max-memory: the frame, shadow maps and grids are estimated before anything is loaded,
// and a render over the limit is refused with one line that names both sizes.
TEST_F(Tool, MaxMemoryRefusesBeforeRendering) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  // 1024² shadow maps: 6 faces × 4 float layers = 96 MiB, far over 10M.
  expect_failure("over", good_scene().dump(), "would need about", "--max-memory 10M");
  ToolRun r = run(dir_, scene + " -o " + dir_ + "/o.exr --quiet --max-memory 10M");
  EXPECT_NE(r.err.find("more than the --max-memory limit of 10.0 MiB"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("lower camera.resolution or render.shadow_map_size"), std::string::npos) << r.err;
  // The same scene with small shadow maps fits in 10M (the 16³ grid is a few hundred KiB).
  r = run(dir_, scene + " -o " + dir_ + "/o.exr --quiet --max-memory 10M --set render.shadow_map_size=64");
  EXPECT_EQ(r.code, 0) << r.err;
  // The grids count: a 1M limit with the tiniest frame is exceeded by the grids alone.
  GridSpec g;
  g.hi = openvdb::Coord(63);
  write_grid(dir_ + "/big.vdb", g);  // 64³ voxels: 1 MiB of density + 3 MiB of directions
  Json j = good_scene();
  j["volume"]["path"] = "big.vdb";
  j["camera"]["resolution"] = {4, 4};
  j["render"] = {{"shadow_map_size", 16}};
  j["model"]["is_gain"] = 1.0;
  // 28.0 KiB: the 16² map's cube (27744 bytes), the frame's one band (48 bytes a pixel) and
  // its luminance (8 bytes a pixel).
  expect_failure("grids", j.dump(), "(frame and 1 shadow map(s) 28.0 KiB, grids ", "--max-memory 1M");
  expect_failure("bad_size", good_scene().dump(), "--max-memory", "--max-memory lots");
}

// SIGINT stops a long render within a second: exit 130, the previous output untouched,
// no temporary file left behind.
TEST_F(Tool, InterruptStopsCleanly) {
  Json j = good_scene();
  j["camera"]["resolution"] = {1600, 1200};
  j["render"] = {{"spp", 64}, {"step", 0.25}};
  write_text(dir_ + "/long.json", j.dump());
  const std::string out = dir_ + "/long.exr";
  write_text(out, "previous");
  // Signal once the progress line shows the render is under way, then time the exit.
  const std::string cmd = "'" + std::string(SHAFT_RENDER_EXE) + "' '" + dir_ + "/long.json' -o '" + out + "' 2>'" + dir_ +
                          "/err' & pid=$!; for i in $(seq 1200); do grep -q 'rendering:' '" + dir_ +
                          "/err' && break; sleep 0.05; done; start=$(date +%s%N); kill -INT $pid; wait $pid; "
                          "code=$?; end=$(date +%s%N); echo $code $(( (end - start) / 1000000 )) > '" + dir_ + "/result'";
  write_text(dir_ + "/run.sh", cmd + "\n");
  ASSERT_EQ(std::system(("bash '" + dir_ + "/run.sh'").c_str()), 0);
  int code = -1, ms = -1;
  std::istringstream(slurp(dir_ + "/result")) >> code >> ms;
  const std::string err = slurp(dir_ + "/err");
  EXPECT_NE(err.find("rendering:"), std::string::npos) << "the render never started: " << err;
  EXPECT_EQ(code, 130) << err;
  EXPECT_LT(ms, 1000);
  EXPECT_EQ(slurp(out), "previous") << "the previous output was replaced";
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

// d̄ outside [0, 1] in a foreign grid renders (clamped) with a warning that counts it.
TEST_F(Tool, OutOfRangeDensityWarnsAndClamps) {
  GridSpec g;
  g.hi = openvdb::Coord(15);
  g.field = [](const openvdb::Coord& c) { return c.x() < 4 ? 1.5f : c.x() < 8 ? -0.25f : 0.5f; };
  write_grid(dir_ + "/wild.vdb", g);
  Json j = good_scene();
  j["volume"]["path"] = "wild.vdb";
  write_text(dir_ + "/wild.json", j.dump());
  const ToolRun r = run(dir_, dir_ + "/wild.json -o " + dir_ + "/wild.exr --quiet");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: " + dir_ + "/wild.vdb: grid \"density\": 2048 active voxels hold d̄ outside [0, 1] "
                       "(range [-0.25, 1.5]); the paper's model clamps them to [0, 1]"),
            std::string::npos)
      << r.err;
  // The physical model does not clamp above 1 and says so: the 1.5 voxels scatter more
  // than a box of 1.0 would (the warning's claim is checked against the image).
  j["model"] = {{"name", "physical"}, {"density_scale", 0.5}};
  write_text(dir_ + "/wild_phys.json", j.dump());
  const ToolRun p = run(dir_, dir_ + "/wild_phys.json -o " + dir_ + "/wild_phys.exr --quiet");
  EXPECT_EQ(p.code, 0) << p.err;
  EXPECT_NE(p.err.find("the physical model reads values below 0 as 0 and uses values above 1 as they are"),
            std::string::npos)
      << p.err;
  GridSpec one = g;
  one.field = [](const openvdb::Coord& c) { return c.x() < 4 ? 1.0f : c.x() < 8 ? 0.0f : 0.5f; };
  write_grid(dir_ + "/one.vdb", one);
  j["volume"]["path"] = "one.vdb";
  write_text(dir_ + "/one_phys.json", j.dump());
  ASSERT_EQ(run(dir_, dir_ + "/one_phys.json -o " + dir_ + "/one_phys.exr --quiet").code, 0);
  const auto wild = shaft::read_exr(dir_ + "/wild_phys.exr").channels.at("R");
  const auto unit = shaft::read_exr(dir_ + "/one_phys.exr").channels.at("R");
  double sw = 0, su = 0;
  for (float v : wild) sw += v;
  for (float v : unit) su += v;
  EXPECT_NE(sw, su) << "a d̄ of 1.5 rendered as if clamped to 1";
}

// Output names: -o is an EXR, --preview a PNG or JPEG by its extension; anything else is
// refused before the render and writes nothing.
TEST_F(Tool, OutputNamesFollowTheirExtension) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  ToolRun r = run(dir_, scene + " -o " + dir_ + "/x.png --quiet");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("-o " + dir_ + "/x.png: the output is a multi-layer float EXR"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ + "/x.png"));
  r = run(dir_, scene + " -o " + dir_ + "/x.exr --preview " + dir_ + "/x.tiff --quiet");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("expected a name ending in .png, .jpg or .jpeg"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ + "/x.exr"));
  r = run(dir_, scene + " -o " + dir_ + "/x.EXR --preview " + dir_ + "/x.jpg --quiet");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string jpg = slurp(dir_ + "/x.jpg");
  ASSERT_GT(jpg.size(), 3u);
  EXPECT_EQ(uint8_t(jpg[0]), 0xFF);
  EXPECT_EQ(uint8_t(jpg[1]), 0xD8);  // JPEG start-of-image, not a PNG
}

// The header carries what compositing and provenance need: the standard camera matrices,
// the scene file, the command line and a SHA-256 of each input (checked against
// sha256sum); depth.Z is +inf exactly where no surface was hit.
TEST_F(Tool, HeaderProvenanceCameraAndInfiniteDepth) {
  const std::string scene = dir_ + "/s.json";
  write_text(scene, good_scene().dump());
  const ToolRun r = run(dir_, scene + " -o " + dir_ + "/h.exr --quiet --threads 1 --set 'render.spp=1'");
  ASSERT_EQ(r.code, 0) << r.err;
  const shaft::ExrImage img = shaft::read_exr(dir_ + "/h.exr");
  EXPECT_EQ(img.matrices.count("worldToCamera"), 1u);
  EXPECT_EQ(img.matrices.count("worldToNDC"), 1u);
  EXPECT_EQ(img.attributes.at("shaft:scene_file"), fs::absolute(scene).lexically_normal().string());
  const std::string cmd = img.attributes.at("shaft:command_line");
  EXPECT_NE(cmd.find("--threads 1"), std::string::npos) << cmd;
  EXPECT_NE(cmd.find("render.spp=1"), std::string::npos) << cmd;
  const Json hashes = Json::parse(img.attributes.at("shaft:input_hashes"));
  for (const std::string& in : {scene, dir_ + "/dust.vdb"}) {
    const std::string key = fs::absolute(in).lexically_normal().string();
    ASSERT_TRUE(hashes.contains(key)) << hashes.dump();
    std::system(("sha256sum '" + in + "' > '" + dir_ + "/sum.txt'").c_str());
    EXPECT_EQ(hashes[key].get<std::string>(), "sha256:" + slurp(dir_ + "/sum.txt").substr(0, 64));
  }
  const auto& depth = img.channels.at("depth.Z");
  const auto& alpha = img.channels.at("A");
  size_t inf = 0;
  for (size_t i = 0; i < depth.size(); ++i) {
    if (alpha[i] > 0) {
      EXPECT_TRUE(std::isfinite(depth[i]) && depth[i] > 0) << i;
    } else {
      EXPECT_TRUE(std::isinf(depth[i]) && depth[i] > 0) << i;
      ++inf;
    }
  }
  EXPECT_GT(inf, 0u);  // the camera sees sky above the floor
  EXPECT_LT(inf, depth.size());
}

// Pictures that would come out black say why before (and after) the render, with the key
// to change; a good scene gets none of these warnings, and the report has the luminance
// percentiles, the preview exposure and the Sun05 table phase.
TEST_F(Tool, WarningsForBlackAndOpaqueRenders) {
  const auto render = [&](const Json& j, const std::string& name, const std::string& extra = "") {
    write_text(dir_ + "/" + name + ".json", j.dump());
    const ToolRun r = run(dir_, dir_ + "/" + name + ".json -o " + dir_ + "/" + name + ".exr " + extra);
    EXPECT_EQ(r.code, 0) << r.err;
    return r.err;
  };
  Json j = good_scene();
  j["model"]["is_gain"] = 1.0;
  std::string err = render(j, "good", "--preview " + dir_ + "/good.png");
  EXPECT_EQ(err.find("warning"), std::string::npos) << err;
  // How the tables came: loaded from the cache file, or built and stored in it.
  EXPECT_TRUE(err.find("Sun05 tables: loaded in ") != std::string::npos ||
              err.find("Sun05 tables: built in ") != std::string::npos)
      << err;
  EXPECT_NE(err.find("luminance: median"), std::string::npos) << err;
  EXPECT_NE(err.find("preview exposure"), std::string::npos) << err;
  EXPECT_NE(err.find("(auto:"), std::string::npos) << err;

  j = good_scene();
  j["lights"][0]["intensity"] = 0;
  err = render(j, "zero", "--quiet");
  EXPECT_NE(err.find("lights[0].intensity is 0"), std::string::npos) << err;
  EXPECT_NE(err.find("warning: the whole image is 0"), std::string::npos) << err;

  j = good_scene();
  j["lights"][0]["direction"] = {0, 0, 1};  // the spot points at the ceiling, away from the dust
  err = render(j, "away", "--quiet");
  EXPECT_NE(err.find("lights[0] reaches no active voxel of the dust"), std::string::npos) << err;
  EXPECT_NE(err.find("aim lights[0].direction at the volume"), std::string::npos) << err;

  j = good_scene();
  j["model"] = {{"name", "physical"}, {"density_scale", 200}};
  err = render(j, "thick", "--quiet");
  // Light crosses the 1.6-unit box of d̄ = 0.5 (σ_t·d̄·ℓ up to 160) from above: thick.
  EXPECT_NE(err.find("the medium is optically thick toward lights[0]: optical depth"), std::string::npos) << err;
  EXPECT_NE(err.find("lower model.density_scale (now 200)"), std::string::npos) << err;
  // A coloured medium: the densest channel's depth (red here: 200 as above), all channels
  // of density_scale scaled alike.
  j["model"]["density_scale"] = {200, 20, 2};
  err = render(j, "thick_rgb", "--quiet");
  EXPECT_NE(err.find("the medium is optically thick toward lights[0]: optical depth"), std::string::npos) << err;
  EXPECT_NE(err.find("median, the densest channel"), std::string::npos) << err;
  EXPECT_NE(err.find("lower model.density_scale (now [200, 20, 2]) to about ["), std::string::npos) << err;
  j["model"]["density_scale"] = {0.5, 5, 0.5};  // thin in every channel (green: 10× the 0.5 below)
  err = render(j, "thin_rgb", "--quiet");
  EXPECT_EQ(err.find("optically thick"), std::string::npos) << err;
  j["model"]["density_scale"] = 0.5;
  err = render(j, "thin", "--quiet");
  EXPECT_EQ(err.find("optically thick"), std::string::npos) << err;
}

// An ambient light: a uniform, unshadowed sky of radiance L. A floor pixel outside the spot
// gets exactly albedo·L; in the physical model a ray through the box of dust gains
// L·(σ_s/σ_t)·(1 − e^{−σ_t d̄ ℓ}).
TEST_F(Tool, AmbientLightLightsSurfacesAndThePhysicalMedium) {
  Json j = good_scene();
  write_text(dir_ + "/key.json", j.dump());
  ASSERT_EQ(run(dir_, dir_ + "/key.json -o " + dir_ + "/key.exr --quiet").code, 0);
  j["lights"].push_back({{"type", "ambient"}, {"intensity", 0.2}, {"color", {1.0, 0.5, 0.25}}});
  write_text(dir_ + "/amb.json", j.dump());
  ASSERT_EQ(run(dir_, dir_ + "/amb.json -o " + dir_ + "/amb.exr --quiet").code, 0);
  const shaft::ExrImage key = shaft::read_exr(dir_ + "/key.exr"), amb = shaft::read_exr(dir_ + "/amb.exr");
  const size_t corner = size_t(23) * 32;  // bottom-left pixel: floor, outside the spot's cone
  ASSERT_EQ(key.channels.at("R")[corner], 0.f);
  ASSERT_GT(key.channels.at("A")[corner], 0.f);
  EXPECT_NEAR(amb.channels.at("R")[corner], 0.5 * 0.2 * 1.0, 1e-6);
  EXPECT_NEAR(amb.channels.at("G")[corner], 0.5 * 0.2 * 0.5, 1e-6);
  EXPECT_NEAR(amb.channels.at("B")[corner], 0.5 * 0.2 * 0.25, 1e-6);

  // Physical, ambient only, the centre pixel of a 33×25 image looks along +y through the
  // box (voxels 0..15 of 0.1: edges −0.05 .. 1.55, ℓ = 1.6) at sky.
  Json p = good_scene();
  p["camera"]["resolution"] = {33, 25};
  p["lights"] = Json::array({{{"type", "ambient"}, {"intensity", 0.3}}});
  p["geometry"] = Json::array();
  p["model"] = {{"name", "physical"}, {"density_scale", 1.0}, {"absorption", 1.0}};
  p["render"] = {{"density_filter", "nearest"}, {"step", 0.05}, {"min_transmittance", 0}};
  write_text(dir_ + "/pamb.json", p.dump());
  const ToolRun r = run(dir_, dir_ + "/pamb.json -o " + dir_ + "/pamb.exr --quiet");
  ASSERT_EQ(r.code, 0) << r.err;
  const shaft::ExrImage img = shaft::read_exr(dir_ + "/pamb.exr");
  const size_t centre = size_t(12) * 33 + 16;
  const double expected = 0.3 * 0.5 * (1.0 - std::exp(-2.0 * 0.5 * 1.6));
  // Segments straddling the box's faces: at most ±½ step of 0.05 voxels of optical depth.
  EXPECT_NEAR(img.channels.at("Io.R")[centre], expected, 2e-3 * expected + 1e-4) << expected;
  EXPECT_EQ(img.channels.at("Is.R")[centre], 0.f);
}

// The digests (fingerprint, input hashes) read the inputs as tasks beside the load and render: a
// grid the load refuses still gives one error line, the load's, exit 2 and no output, at one
// thread and at two; a good render's header holds the same hashes and fingerprint at either
// thread count, and its report names the phases.
TEST_F(Tool, ConcurrentDigestsKeepOneErrorAndTheHeader) {
  GridSpec g;
  g.hi = openvdb::Coord(15);
  g.field = [](const openvdb::Coord& c) {
    return c == openvdb::Coord(3, 4, 5) ? std::numeric_limits<float>::quiet_NaN() : 0.5f;
  };
  write_grid(dir_ + "/nan.vdb", g);
  Json j = good_scene();
  j["volume"]["path"] = "nan.vdb";
  for (const char* t : {"1", "2"})
    for (int run = 0; run < 2; ++run)
      expect_failure(std::string("nan_") + t + "_" + std::to_string(run), j.dump(),
                     "nan.vdb: grid \"density\": non-finite value (nan) at voxel (3, 4, 5)",
                     std::string("--threads ") + t);
  write_text(dir_ + "/good.json", good_scene().dump());
  std::map<std::string, std::string> first;
  for (const char* t : {"1", "2"}) {
    SCOPED_TRACE(t);
    const std::string out = dir_ + "/good_" + t + ".exr";
    const ToolRun r = run(dir_, dir_ + "/good.json -o " + out + " --threads " + t);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("shaft-render: time: load "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(", digests "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(", write exr "), std::string::npos) << r.err;
    const shaft::ExrImage img = shaft::read_exr(out);
    const std::string hashes = img.attributes.at("shaft:input_hashes");
    EXPECT_NE(hashes.find(dir_ + "/dust.vdb\":\"sha256:"), std::string::npos) << hashes;
    EXPECT_NE(hashes.find(dir_ + "/good.json\":\"sha256:"), std::string::npos) << hashes;
    if (first.empty()) {
      first = {{"h", hashes}, {"f", img.attributes.at("shaft:fingerprint")}, {"i", img.attributes.at("shaft:inputs")}};
    } else {
      EXPECT_EQ(hashes, first["h"]);
      EXPECT_EQ(img.attributes.at("shaft:fingerprint"), first["f"]);
      EXPECT_EQ(img.attributes.at("shaft:inputs"), first["i"]);
    }
  }
}

}  // namespace

#endif  // SHAFT_RENDER_EXE
