// Reading .vdb files that are wrong in every way a user meets: wrong grid type or name,
// truncated, corrupted headers, a newer format, NaN voxels. Each is an InputError naming
// the file (and the grid), never a crash or a huge allocation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <openvdb/io/File.h>

#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;

std::string write_grids(const std::string& dir, const std::string& name, const openvdb::GridPtrVec& grids) {
  shaft::init_openvdb();
  const std::string path = dir + "/" + name;
  openvdb::io::File f(path);
  f.setCompression(openvdb::io::COMPRESS_ACTIVE_MASK);
  f.write(grids);
  f.close();
  return path;
}

openvdb::FloatGrid::Ptr small_density(float value = 0.5f) {
  auto g = openvdb::FloatGrid::create(0.0f);
  g->setName("density");
  g->setGridClass(openvdb::GRID_FOG_VOLUME);
  g->fill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(9)), value, true);
  return g;
}

std::string error_of(const std::string& path, const std::string& grid = "density") {
  try {
    shaft::read_float_grid(path, grid);
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(VdbIo, ReadsAFloatGridAndListsGrids) {
  const std::string dir = shaft_test::scratch_dir("vdbio-ok");
  const std::string path = write_grids(dir, "a.vdb", {small_density()});
  auto g = shaft::read_float_grid(path, "density");
  ASSERT_TRUE(g);
  EXPECT_EQ(g->activeVoxelCount(), 1000);
  const auto list = shaft::read_grid_infos(path);
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].name, "density");
  EXPECT_EQ(list[0].type, "float");
  EXPECT_EQ(list[0].grid_class, "fog volume");
  EXPECT_EQ(list[0].active_voxels, 1000u);
}

TEST(VdbIo, WrongNameTypeAndValuesAreNamed) {
  const std::string dir = shaft_test::scratch_dir("vdbio-wrong");
  auto vec = openvdb::Vec3SGrid::create();
  vec->setName("density");
  vec->tree().setValueOn(openvdb::Coord(0), openvdb::Vec3s(1, 0, 0));
  std::string msg = error_of(write_grids(dir, "vec.vdb", {vec}));
  EXPECT_NE(msg.find("expected a float scalar grid, found type vec3s"), std::string::npos) << msg;
  msg = error_of(write_grids(dir, "other.vdb", {small_density()}), "smoke");
  EXPECT_NE(msg.find("no grid named \"smoke\" (grids in the file: density)"), std::string::npos) << msg;
  auto bad = small_density();
  bad->tree().setValueOn(openvdb::Coord(3, 4, 5), NAN);
  msg = error_of(write_grids(dir, "nan.vdb", {bad}));
  EXPECT_NE(msg.find("non-finite value at voxel (3, 4, 5)"), std::string::npos) << msg;
  msg = error_of(dir + "/absent.vdb");
  EXPECT_NE(msg.find("absent.vdb: no such file"), std::string::npos) << msg;
}

TEST(VdbIo, EveryTruncationIsAnInputError) {
  const std::string dir = shaft_test::scratch_dir("vdbio-trunc");
  const std::string full = shaft_test::slurp(write_grids(dir, "full.vdb", {small_density()}));
  ASSERT_GT(full.size(), 200u);
  int cuts = 0;
  for (size_t len = 0; len < full.size(); len += std::max<size_t>(1, full.size() / 97)) {
    const std::string path = dir + "/cut.vdb";
    shaft_test::write_text(path, full.substr(0, len));
    const std::string msg = error_of(path);
    EXPECT_NE(msg.find("cut.vdb"), std::string::npos) << "length " << len << ": " << msg;
    ++cuts;
  }
  EXPECT_GT(cuts, 90);
}

TEST(VdbIo, CorruptedHeadersAndNewerFormatsAreInputErrors) {
  const std::string dir = shaft_test::scratch_dir("vdbio-corrupt");
  const std::string full = shaft_test::slurp(write_grids(dir, "full.vdb", {small_density()}));
  auto patched = [&](size_t at, uint32_t value) {
    std::string s = full;
    std::memcpy(&s[at], &value, 4);
    const std::string path = dir + "/patched.vdb";
    shaft_test::write_text(path, s);
    return error_of(path);
  };
  EXPECT_NE(patched(0, 0x12345678).find("bad magic number"), std::string::npos);
  EXPECT_NE(patched(8, 999).find("newer OpenVDB"), std::string::npos);
  // The first metadata count sits after magic, version, library version, flag and UUID.
  EXPECT_NE(patched(8 + 4 + 8 + 1 + 36, 0x7FFFFFFF).find("corrupted"), std::string::npos);
  // No file metadata here (count 0), then the grid count, then the first grid name's
  // length: 4 GiB, which OpenVDB itself would try to allocate.
  EXPECT_NE(patched(8 + 4 + 8 + 1 + 36 + 4, 0x7FFFFFFF).find("grid count"), std::string::npos);
  EXPECT_NE(patched(8 + 4 + 8 + 1 + 36 + 8, 0xFFFFFFF0).find("runs past the end"), std::string::npos);
  shaft_test::write_text(dir + "/text.vdb", "just text");
  EXPECT_NE(error_of(dir + "/text.vdb").find("not an OpenVDB file"), std::string::npos);
}

// Inputs that the fuzzer (scripts/fuzz.sh) once found crashing or hanging stay fixed.
TEST(VdbIo, FuzzFindingsStayFixed) {
  int files = 0;
  for (const auto& e : fs::directory_iterator(std::string(SHAFT_SOURCE_DIR) + "/tests/fuzz/corpus/vdb")) {
    const std::string path = e.path().string();
    try {
      shaft::read_grid_infos(path);
      shaft::read_float_grid(path, "density");
    } catch (const shaft::InputError&) {
    }
    ++files;
  }
  EXPECT_GE(files, 4);
}

}  // namespace
