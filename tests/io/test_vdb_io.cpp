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

// The buffered path (BufferedVdb, what shaft-render loads through) against OpenVDB's
// io::File on the same files: the same grids, voxel for voxel.
template <typename GridT>
void expect_same_grid(const openvdb::GridBase::Ptr& a_base, const openvdb::GridBase::Ptr& b_base) {
  auto a = openvdb::gridPtrCast<GridT>(a_base);
  auto b = openvdb::gridPtrCast<GridT>(b_base);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->getName(), b->getName());
  EXPECT_EQ(a->transform(), b->transform());
  EXPECT_EQ(a->metaCount(), b->metaCount());
  EXPECT_EQ(a->background(), b->background());
  EXPECT_EQ(a->tree().leafCount(), b->tree().leafCount());
  EXPECT_EQ(a->activeVoxelCount(), b->activeVoxelCount());
  EXPECT_TRUE(a->tree().hasSameTopology(b->tree()));
  auto acc = b->getConstAccessor();
  size_t differ = 0;
  for (auto it = a->cbeginValueAll(); it; ++it)
    if (!(acc.getValue(it.getCoord()) == *it) || acc.isValueOn(it.getCoord()) != it.isValueOn()) ++differ;
  EXPECT_EQ(differ, 0u);
}

TEST(VdbIo, BufferedReadsAreFileReads) {
  const std::string dir = shaft_test::scratch_dir("vdbio-buffered");
  auto density = openvdb::FloatGrid::create(0.0f);
  density->setName("density");
  density->setTransform(openvdb::math::Transform::createLinearTransform(0.05));
  density->fill(openvdb::CoordBBox(openvdb::Coord(-40), openvdb::Coord(40)), 0.25f, true);  // tiles and leaves
  for (int i = 0; i < 5000; ++i) {
    const openvdb::Coord c((i * 37) % 101 - 50, (i * 53) % 97 - 48, (i * 71) % 89 - 44);
    density->tree().setValueOn(c, float(i % 113) / 113.f);
  }
  density->tree().setValueOff(openvdb::Coord(3, 3, 3), 0.75f);
  density->insertMeta("shaft:note", openvdb::StringMetadata("kept"));
  auto direction = openvdb::Vec3SGrid::create();
  direction->setName("direction");
  for (int i = 0; i < 3000; ++i)
    direction->tree().setValueOn(openvdb::Coord(i % 31, (i / 31) % 29, i / 899), openvdb::Vec3s(0.6f, -0.8f, float(i) * 1e-3f));
  auto half = density->deepCopy();
  half->setName("half");
  half->setSaveFloatAsHalf(true);
  const std::pair<const char*, shaft::VdbCompression> kinds[] = {
      {"none", shaft::VdbCompression::kNone}, {"zip", shaft::VdbCompression::kZip}, {"blosc", shaft::VdbCompression::kBlosc}};
  for (const auto& [label, compression] : kinds) {
    SCOPED_TRACE(label);
    const std::string path = dir + "/" + label + ".vdb";
    shaft::write_vdb(path, {density, direction, half}, openvdb::MetaMap(), compression);
    openvdb::io::File file = shaft::open_vdb(path);
    const shaft::BufferedVdb buffered(path);
    expect_same_grid<openvdb::FloatGrid>(buffered.read_grid("density"), file.readGrid("density"));
    expect_same_grid<openvdb::Vec3SGrid>(buffered.read_grid("direction"), file.readGrid("direction"));
    expect_same_grid<openvdb::FloatGrid>(buffered.read_grid("half"), file.readGrid("half"));
    EXPECT_EQ(buffered.read_grid("smoke"), nullptr);
  }
  // Left to io::File: a name that two grids share, and an instance (a grid sharing another's tree).
  auto twin = density->deepCopy();
  const std::string twins = write_grids(dir, "twins.vdb", {density, twin});
  EXPECT_EQ(shaft::BufferedVdb(twins).read_grid("density"), nullptr);
  auto instance = density->copyGrid();  // shallow: the same tree, written as an instance
  instance->setName("instance");
  const std::string inst = write_grids(dir, "instance.vdb", {density, instance});
  const shaft::BufferedVdb m(inst);
  EXPECT_NE(m.read_grid("density"), nullptr);
  EXPECT_EQ(m.read_grid("instance"), nullptr);
}

// Many leaves (several parallel runs of the buffer pass), a non-zero background and inactive
// values of their own, in every compression: the parallel read is File's, leaf for leaf; a
// clip reads the leaves it keeps as File does and leaves the others with their value masks
// and no buffer.
TEST(VdbIo, ParallelAndClippedReadsAreFileReads) {
  const std::string dir = shaft_test::scratch_dir("vdbio-parallel");
  auto g = openvdb::FloatGrid::create(0.125f);
  g->setName("density");
  for (int i = 0; i < 3000; ++i) {
    const openvdb::Coord o(8 * (i % 20), 8 * ((i / 20) % 15), 8 * (i / 300));
    for (int k = 0; k < 40; ++k) g->tree().setValueOn(o.offsetBy(k % 8, (k * 3) % 8, (k * 5) % 8), float((i * 7 + k) % 97) / 97.f);
    g->tree().setValueOff(o.offsetBy(7, 7, 7), float(i % 5) / 5.f);
  }
  ASSERT_EQ(g->tree().leafCount(), 3000u);
  const std::pair<const char*, shaft::VdbCompression> kinds[] = {
      {"none", shaft::VdbCompression::kNone}, {"zip", shaft::VdbCompression::kZip}, {"blosc", shaft::VdbCompression::kBlosc}};
  for (const auto& [label, compression] : kinds) {
    SCOPED_TRACE(label);
    const std::string path = dir + "/" + label + ".vdb";
    shaft::write_vdb(path, {g}, openvdb::MetaMap(), compression);
    openvdb::io::File file = shaft::open_vdb(path);
    const auto ref = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("density"));
    const shaft::BufferedVdb buffered(path);
    expect_same_grid<openvdb::FloatGrid>(buffered.read_grid("density"), ref);
    shaft::BufferedVdb::LeafCount count;
    const shaft::BufferedVdb::LeafClip clip = [](const openvdb::GridBase&) {
      return [](const openvdb::Coord& o) { return o.x() < 64; };
    };
    const auto part = openvdb::gridPtrCast<openvdb::FloatGrid>(buffered.read_grid("density", clip, count));
    ASSERT_TRUE(part);
    EXPECT_EQ(count.total, 3000u);
    EXPECT_EQ(count.read, 1200u);
    EXPECT_TRUE(part->tree().hasSameTopology(ref->tree()));
    size_t kept = 0, differ = 0;
    for (auto it = part->tree().cbeginLeaf(); it; ++it) {
      const auto* r = ref->tree().probeConstLeaf(it->origin());
      ASSERT_TRUE(r);
      EXPECT_EQ(it->getValueMask(), r->getValueMask());
      EXPECT_EQ(it->buffer().empty(), it->origin().x() >= 64);
      if (it->buffer().empty()) continue;
      ++kept;
      differ += std::memcmp(it->buffer().data(), r->buffer().data(), sizeof(float) * 512) != 0;
    }
    EXPECT_EQ(kept, 1200u);
    EXPECT_EQ(differ, 0u);
  }
}

// Every cut of a file that open_vdb() lets through reads to a grid or an InputError naming
// the file through the buffered path too: never a crash, a hang or another exception.
TEST(VdbIo, BufferedReadsOfCutFilesAreInputErrors) {
  const std::string dir = shaft_test::scratch_dir("vdbio-buffered-cut");
  const std::string full = shaft_test::slurp(write_grids(dir, "full.vdb", {small_density()}));
  int refused = 0;
  for (size_t len = 0; len < full.size(); len += std::max<size_t>(1, full.size() / 97)) {
    const std::string path = dir + "/cut.vdb";
    shaft_test::write_text(path, full.substr(0, len));
    try {
      shaft::open_vdb(path);
      const shaft::BufferedVdb buffered(path);
      buffered.read_grid("density");
    } catch (const shaft::InputError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.vdb"), std::string::npos) << "length " << len << ": " << e.what();
      ++refused;
    }
  }
  EXPECT_GT(refused, 90);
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
