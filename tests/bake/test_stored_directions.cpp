// Stored directions (docs/bake.md "Stored directions"): the hashed recomputation against
// the baked Vec3f grid bit for bit, the octahedral codes against their analytic error bound,
// the recipe key and the metadata round trip through a real .vdb file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include <openvdb/io/File.h>

#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/io/direction_store.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
namespace oct = shaft::octahedral;

shaft::Recipe recipe_from(const std::string& text) { return shaft::parse_recipe(Json::parse(text), "test.json"); }

// A small box recipe: voxel 0.02, the given unit and direction section.
std::string box_recipe(double unit, const std::string& direction) {
  return R"({"seed": 7, "domain": {"min": [-0.1, 0.05, -0.13], "max": [0.43, 0.51, 0.37], "voxel_size": 0.02,
             "unit": )" + std::to_string(unit) + R"(}, "direction": )" + direction + "}";
}

// The angle between two vectors, in double, robust near 0 (atan2 of |a×b| and a·b).
double angle(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  const double cx = a[1] * b[2] - a[2] * b[1], cy = a[2] * b[0] - a[0] * b[2], cz = a[0] * b[1] - a[1] * b[0];
  return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

TEST(StoredDirections, HashedIsTheBakedGridBitForBit) {
  // unit = voxel (the default recipe's case), between cells (2.5 and 0.4 voxels: trilinear
  // and coarse), Fibonacci per cell.
  for (const auto& [unit, dir] : std::vector<std::pair<double, std::string>>{
           {0.02, R"({"model": "uniform", "store": "grid"})"},
           {0.05, R"({"model": "uniform", "store": "grid"})"},
           {0.008, R"({"model": "uniform", "store": "grid"})"},
           {0.02, R"({"model": "fibonacci", "count": 37, "store": "grid"})"},
           {0.06, R"({"model": "fibonacci", "count": 37, "store": "grid"})"}}) {
    const shaft::Recipe r = recipe_from(box_recipe(unit, dir));
    const auto grid = shaft::bake(r);
    shaft::Recipe rh = r;
    rh.direction.store = shaft::DirectionSpec::Store::kHashed;
    const auto hashed = shaft::bake(rh);
    ASSERT_TRUE(grid.direction && !grid.hashed);
    ASSERT_TRUE(hashed.hashed && !hashed.direction && !hashed.direction_octahedral);
    // The density is the same grid either way.
    ASSERT_EQ(hashed.density->activeVoxelCount(), grid.density->activeVoxelCount());
    auto hd = hashed.density->getConstAccessor();
    size_t n = 0;
    for (auto it = grid.direction->cbeginValueOn(); it; ++it, ++n) {
      const openvdb::Coord c = it.getCoord();
      ASSERT_TRUE(hd.isValueOn(c));
      const std::array<float, 3> h = hashed.hashed->at(c.x(), c.y(), c.z());
      ASSERT_EQ(openvdb::Vec3s(h[0], h[1], h[2]), *it) << "unit " << unit << " " << dir << " at " << c;
    }
    EXPECT_EQ(n, grid.density->activeVoxelCount());
    EXPECT_GT(n, 10000u);
    // 4 of 16 bytes a voxel, plus the internal nodes' fixed bytes (large at this size).
    EXPECT_LT(hashed.stats.memory_bytes, 0.4 * grid.stats.memory_bytes);
  }
}

TEST(StoredDirections, AutoIsHashedWhereItCanBeForALargeDomain) {
  using St = shaft::DirectionSpec::Store;
  // A large box (4 x 3 x 2.6 at voxel 0.005: 2.5e8 voxels) hashes; the small test box keeps
  // the grid (faster lookups, the same bits), as does anything not hashable.
  const auto large = [](const std::string& direction) {
    return recipe_from(R"({"domain": {"min": [-2, -1.5, 0], "max": [2, 1.5, 2.6], "voxel_size": 0.005},
                           "direction": )" + direction + "}");
  };
  EXPECT_GT(shaft::domain_bound_voxels(large(R"({"model": "uniform"})").domain), shaft::kAutoHashedVoxels);
  EXPECT_EQ(shaft::effective_direction_store(large(R"({"model": "uniform"})")), St::kHashed);
  EXPECT_EQ(shaft::effective_direction_store(large(R"({"model": "fibonacci"})")), St::kHashed);
  EXPECT_EQ(shaft::effective_direction_store(large(R"({"model": "gabor"})")), St::kGrid);
  EXPECT_EQ(shaft::effective_direction_store(recipe_from(box_recipe(0.02, R"({"model": "uniform"})"))), St::kGrid);
  EXPECT_EQ(shaft::effective_direction_store(recipe_from(box_recipe(0.02, R"({"model": "uniform", "store": "hashed"})"))),
            St::kHashed);
  // The bounding box of a sphere: (2r / voxel)^3.
  const shaft::Recipe sphere = recipe_from(R"({"domain": {"shape": "sphere", "center": [0, 0, 0], "radius": 1,
                                                          "voxel_size": 0.01}})");
  EXPECT_NEAR(shaft::domain_bound_voxels(sphere.domain), 8e6, 1.0);
  shaft::Recipe moving = recipe_from(R"({"domain": {"min": [0,0,0], "max": [0.2,0.2,0.2], "voxel_size": 0.02},
                                         "motion": {"wind": [0.1, 0, 0]}})");
  EXPECT_EQ(shaft::effective_direction_store(moving), St::kGrid);
  // Asking for hashed where it cannot be is bad input naming the key.
  for (const std::string& bad :
       {box_recipe(0.02, R"({"model": "gabor", "store": "hashed"})"),
        std::string(R"({"domain": {"min": [0,0,0], "max": [0.2,0.2,0.2], "voxel_size": 0.02},
                        "direction": {"store": "hashed"}, "motion": {"wind": [0.1, 0, 0]}})")}) {
    try {
      recipe_from(bad);
      ADD_FAILURE() << bad;
    } catch (const shaft::InputError& e) {
      EXPECT_NE(std::string(e.what()).find("direction.store"), std::string::npos) << e.what();
    }
  }
}

TEST(StoredDirections, HashedMetadataRoundTripsThroughAFile) {
  const std::string dir = std::string(SHAFT_BUILD_DIR) + "/test_output/StoredDirections.metadata";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const shaft::Recipe r = recipe_from(box_recipe(0.05, R"({"model": "fibonacci", "count": 9, "store": "hashed"})"));
  const auto grids = shaft::bake(r);
  ASSERT_TRUE(grids.hashed);
  shaft::write_baked(r, grids, dir + "/h.vdb");
  openvdb::io::File f(dir + "/h.vdb");
  f.open();
  EXPECT_FALSE(f.hasGrid("direction"));  // nothing stored
  const auto d = f.readGrid("density");
  f.close();
  const auto h = shaft::read_hashed_directions(*d, "h.vdb");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->model, shaft::HashedDirections::Model::kFibonacci);
  EXPECT_EQ(h->count, 9u);
  EXPECT_EQ(h->seed, 7u);
  EXPECT_EQ(h->unit_voxels, r.domain.unit_voxels());
  // Incomplete or out-of-range entries are bad input naming the entry.
  openvdb::MetaMap m;
  shaft::write_hashed_directions(m, *h);
  m.removeMeta("shaft:direction_count");
  m.insertMeta("shaft:direction_count", openvdb::Int64Metadata(0));
  try {
    shaft::read_hashed_directions(m, "x.vdb");
    ADD_FAILURE();
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("x.vdb: hashed directions: metadata shaft:direction_count"), std::string::npos)
        << e.what();
  }
  openvdb::MetaMap none;
  EXPECT_FALSE(shaft::read_hashed_directions(none, "x.vdb"));  // older files: no entry
}

TEST(StoredDirections, OctahedralErrorIsWithinItsAnalyticBound) {
  const double bound = oct::max_error_radians();
  EXPECT_LT(bound, 6.6e-5);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g;
  std::vector<std::array<double, 3>> dirs;
  for (int i = 0; i < 400000; ++i) dirs.push_back({g(rng), g(rng), g(rng)});
  // The axes, the octahedron's edges and the fold (z = 0), where the map has kinks.
  for (double s : {1.0, -1.0})
    for (double t : {0.0, 1e-7, 0.3, 1.0}) {
      dirs.push_back({s, t, 0});
      dirs.push_back({t, s, 0});
      dirs.push_back({0, t, s});
      dirs.push_back({s, s * t, -1e-8});
      dirs.push_back({-t, s, t});
    }
  double worst = 0;
  for (auto d : dirs) {
    const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (double& x : d) x /= n;
    const float fx = float(d[0]), fy = float(d[1]), fz = float(d[2]);
    const int32_t code = oct::encode(fx, fy, fz);
    ASSERT_NE(code, oct::kNone);
    const std::array<float, 3> e = oct::decode(code);
    const double len = std::sqrt(double(e[0]) * e[0] + double(e[1]) * e[1] + double(e[2]) * e[2]);
    ASSERT_NEAR(len, 1.0, 1e-6);
    worst = std::max(worst, angle({fx, fy, fz}, {e[0], e[1], e[2]}));
  }
  EXPECT_LE(worst, bound);
  // The bound is not slack by more than 4x: the quantiser's error is what it predicts.
  EXPECT_GT(worst, bound / 4);
  // No direction and the corner codes.
  EXPECT_EQ(oct::encode(0, 0, 0), oct::kNone);
  EXPECT_EQ(oct::encode(NAN, 0, 1), oct::kNone);
  EXPECT_EQ(oct::decode(oct::kNone), (std::array<float, 3>{0, 0, 0}));
  EXPECT_EQ(oct::decode(oct::encode(0, 0, -1)), (std::array<float, 3>{0, 0, -1}));
  EXPECT_EQ(oct::decode(oct::encode(0, 0, 1)), (std::array<float, 3>{0, 0, 1}));
}

TEST(StoredDirections, OctahedralBakeDecodesToTheGridWithinTheBound) {
  const std::string dir = std::string(SHAFT_BUILD_DIR) + "/test_output/StoredDirections.octahedral";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const shaft::Recipe r = recipe_from(box_recipe(0.02, R"({"model": "gabor", "store": "grid"})"));
  const auto grid = shaft::bake(r);
  shaft::Recipe ro = r;
  ro.direction.store = shaft::DirectionSpec::Store::kOctahedral;
  shaft::write_baked(ro, shaft::bake(ro), dir + "/o.vdb");
  openvdb::io::File f(dir + "/o.vdb");
  f.open();
  const auto codes = openvdb::gridPtrCast<openvdb::Int32Grid>(f.readGrid("direction"));
  f.close();
  ASSERT_TRUE(codes);
  EXPECT_EQ(codes->metaValue<std::string>("shaft:direction_store"), oct::store_name());
  EXPECT_EQ(codes->activeVoxelCount(), grid.direction->activeVoxelCount());
  EXPECT_EQ(codes->background(), oct::kNone);
  auto ca = codes->getConstAccessor();
  double worst = 0;
  for (auto it = grid.direction->cbeginValueOn(); it; ++it) {
    ASSERT_TRUE(ca.isValueOn(it.getCoord()));
    const std::array<float, 3> e = oct::decode(ca.getValue(it.getCoord()));
    worst = std::max(worst, angle({(*it)[0], (*it)[1], (*it)[2]}, {e[0], e[1], e[2]}));
  }
  EXPECT_LE(worst, oct::max_error_radians());
  EXPECT_GT(worst, 0.0);
}

}  // namespace
