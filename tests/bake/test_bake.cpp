// The bake: statistics of the baked fields against the model's predictions, domain
// coverage, determinism across thread counts, memory refusal, metadata round trip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <vector>

#include <openvdb/io/File.h>
#include <tbb/global_control.h>

#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"
#include "tool_runner.h"

namespace {

using shaft::Json;

shaft::Recipe recipe_from(const std::string& text) { return shaft::parse_recipe(Json::parse(text), "test.json"); }

// Independent Φ and Φ⁻¹ for the predictions: Φ from erfc, Φ⁻¹ by bisection on it.
double phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }
double phi_inv(double p) {
  double lo = -40, hi = 40;
  for (int i = 0; i < 64; ++i) {  // 80/2^64: far below float resolution
    const double mid = 0.5 * (lo + hi);
    (phi(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

std::vector<float> active_values(const openvdb::FloatGrid& g) {
  std::vector<float> v;
  for (auto it = g.cbeginValueOn(); it; ++it) v.push_back(*it);
  return v;
}

// With the white driver u ~ U[0,1) and x = x_max·u, d̄ = Φ((ln x − μ)/σ) has the CDF
// P(d̄ ≤ t) = min(1, exp(μ + σ Φ⁻¹(t)) / x_max). Kolmogorov–Smirnov against it.
void expect_white_lognormal_distribution(double mu, double sigma) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"min": [0,0,0], "max": [1.27,1.27,1.27], "voxel_size": 0.02},
      "density": {"mu": )" + std::to_string(mu) + R"(, "sigma": )" + std::to_string(sigma) + R"(},
      "direction": {"model": "none"}})");
  const auto grids = shaft::bake(r);
  std::vector<float> v = active_values(*grids.density);
  ASSERT_EQ(v.size(), 64u * 64u * 64u);
  std::sort(v.begin(), v.end());
  const double n = double(v.size());
  // Predicted P(d̄ ≤ t) for the true (double) value.
  auto F = [&](double t) {
    if (t <= 0) return 0.0;
    if (t >= 1) return 1.0;
    return std::min(1.0, std::exp(mu + sigma * phi_inv(t)) / 10.0);
  };
  // d̄ is stored as float: a stored value t stands for the true values that round to it,
  // (t − ½ulp, t + ½ulp]. Many voxels share t = 0 or 1 at small σ, so compare the
  // empirical CDF at both ends of each run of equal values.
  double d_max = 0;
  for (size_t i = 0; i < v.size();) {
    size_t j = i;
    while (j < v.size() && v[j] == v[i]) ++j;
    const float t = v[i];
    const double lo = t - 0.5 * (double(t) - std::nextafter(t, -1.0f));
    const double hi = t + 0.5 * (double(std::nextafter(t, 2.0f)) - t);
    d_max = std::max({d_max, std::fabs(F(lo) - i / n), std::fabs(F(hi) - j / n)});
    i = j;
  }
  // KS critical value at α = 0.001: 1.95/√n = 0.0038 for n = 262144. Float storage of d̄
  // is accounted for by comparing at the ends of each float's rounding interval.
  EXPECT_LT(d_max, 1.95 / std::sqrt(n)) << "mu=" << mu << " sigma=" << sigma;
}

TEST(Bake, WhiteDriverFollowsTheLogNormalModelDefault) { expect_white_lognormal_distribution(0.5, 0.5); }
TEST(Bake, WhiteDriverFollowsTheLogNormalModelFig5) { expect_white_lognormal_distribution(2.0, 0.1); }

TEST(Bake, RadialDriverMatchesItsFormulaVoxelByVoxel) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"shape": "sphere", "radius": 0.5, "voxel_size": 0.05},
      "density": {"mu": 1.0, "sigma": 0.7, "drivers": [{"type": "radial", "radius": 0.5}]},
      "direction": {"model": "none"}})");
  const auto grids = shaft::bake(r);
  int checked = 0;
  for (auto it = grids.density->cbeginValueOn(); it; ++it) {
    const auto c = it.getCoord();
    const double d = std::sqrt(double(c.x() * c.x() + c.y() * c.y() + c.z() * c.z())) * 0.05;
    const double x = 10.0 * (1.0 - std::min(1.0, d / 0.5));
    const double expected = x <= 0 ? 0.0 : phi((std::log(x) - 1.0) / 0.7);
    ASSERT_NEAR(*it, expected, 1e-6) << c;  // float storage
    ++checked;
  }
  EXPECT_GT(checked, 500);
}

TEST(Bake, SphereDomainActivatesExactlyTheCoveredVoxelCentres) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"shape": "sphere", "center": [0.11, -0.2, 0.05],
      "radius": 0.37, "voxel_size": 0.03}, "direction": {"store": "grid"}})");
  const auto grids = shaft::bake(r);
  uint64_t expected = 0;
  for (int i = -30; i <= 30; ++i)
    for (int j = -30; j <= 30; ++j)
      for (int k = -30; k <= 30; ++k) {
        const double x = i * 0.03 - 0.11, y = j * 0.03 + 0.2, z = k * 0.03 - 0.05;
        expected += std::sqrt(x * x + y * y + z * z) <= 0.37;
      }
  EXPECT_EQ(grids.density->activeVoxelCount(), expected);
  EXPECT_EQ(grids.direction->activeVoxelCount(), expected);
  EXPECT_EQ(grids.stats.active_voxels, expected);
}

TEST(Bake, ConeDomainCoversTheShaftAndNotTheSides) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"shape": "cone", "apex": [0,0,1], "axis": [0,0,-1],
      "half_angle": 10, "length": 2, "dilate": 2, "voxel_size": 0.02}, "direction": {"model": "none"}})");
  const auto grids = shaft::bake(r);
  const auto acc = grids.density->getConstAccessor();
  const double vs = 0.02, t = std::tan(10 * M_PI / 180);
  for (double depth : {0.2, 1.0, 1.9}) {
    const int kz = int(std::lround((1.0 - depth) / vs));
    const double radius = depth * t;
    EXPECT_TRUE(acc.isValueOn(openvdb::Coord(0, 0, kz)));
    EXPECT_TRUE(acc.isValueOn(openvdb::Coord(int(radius * 0.9 / vs), 0, kz)));
    // Beyond radius + dilation (2 voxels) + a voxel of slack: inactive.
    EXPECT_FALSE(acc.isValueOn(openvdb::Coord(int(std::ceil(radius / vs)) + 4, 0, kz)));
  }
}

TEST(Bake, DirectionsAreUnitWithUniformSphereMoments) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"min": [0,0,0], "max": [1.27,1.27,1.27], "voxel_size": 0.02},
      "direction": {"store": "grid"}})");
  const auto grids = shaft::bake(r);
  double m[3] = {}, s[3][3] = {};
  uint64_t n = 0;
  for (auto it = grids.direction->cbeginValueOn(); it; ++it) {
    const openvdb::Vec3s v = *it;
    ASSERT_NEAR(v.length(), 1.0, 1e-6);
    for (int a = 0; a < 3; ++a) {
      m[a] += v[a];
      for (int b = 0; b < 3; ++b) s[a][b] += double(v[a]) * v[b];
    }
    ++n;
  }
  // 5σ bounds: Var(v_a) = 1/3, Var(v_a²) = 4/45, Var(v_a v_b) = 1/15 on the uniform sphere.
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(m[a] / n, 0.0, 5 * std::sqrt(1.0 / (3.0 * n)));
    for (int b = 0; b < 3; ++b) {
      const double tol = 5 * std::sqrt((a == b ? 4.0 / 45.0 : 1.0 / 15.0) / n);
      EXPECT_NEAR(s[a][b] / n, a == b ? 1.0 / 3.0 : 0.0, tol) << a << b;
    }
  }
}

void expect_same_grids(const shaft::BakedGrids& a, const shaft::BakedGrids& b) {
  ASSERT_EQ(a.density->activeVoxelCount(), b.density->activeVoxelCount());
  ASSERT_EQ(a.density->tree().leafCount(), b.density->tree().leafCount());
  const auto acc = b.density->getConstAccessor();
  for (auto it = a.density->cbeginValueOn(); it; ++it) {
    ASSERT_TRUE(acc.isValueOn(it.getCoord()));
    ASSERT_EQ(*it, acc.getValue(it.getCoord()));  // bitwise: same float
  }
  if (a.direction) {
    const auto vacc = b.direction->getConstAccessor();
    for (auto it = a.direction->cbeginValueOn(); it; ++it) ASSERT_EQ(*it, vacc.getValue(it.getCoord()));
  }
  EXPECT_EQ(a.stats.density_mean, b.stats.density_mean);
}

TEST(Bake, IdenticalForOneThreadAndAllThreads) {
  for (const char* text : {R"({"domain": {"shape": "sphere", "radius": 0.6, "voxel_size": 0.02}, "direction": {"store": "grid"}})",
                           R"({"domain": {"voxel_size": 0.05}, "density": {"drivers": [{"type": "white"},
                               {"type": "gabor", "frequency": 3, "bandwidth": 2, "impulses_per_cell": 4}]},
                               "direction": {"model": "fibonacci", "count": 32, "store": "grid"}})"}) {
    const shaft::Recipe r = recipe_from(text);
    shaft::BakedGrids one, all;
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      one = shaft::bake(r);
    }
    all = shaft::bake(r);
    expect_same_grids(one, all);
  }
}

TEST(Bake, SeedChangesTheField) {
  auto a = shaft::bake(recipe_from(R"({"seed": 1, "domain": {"voxel_size": 0.1}})"));
  auto b = shaft::bake(recipe_from(R"({"seed": 2, "domain": {"voxel_size": 0.1}})"));
  const auto acc = b.density->getConstAccessor();
  int differ = 0, total = 0;
  for (auto it = a.density->cbeginValueOn(); it; ++it, ++total) differ += *it != acc.getValue(it.getCoord());
  EXPECT_GT(differ, total * 9 / 10);
}

TEST(Bake, RefusesBeforeAllocatingWhenMemoryWouldRunOut) {
  const shaft::Recipe r = recipe_from(R"({"domain": {"min": [-100,-100,-100], "max": [100,100,100], "voxel_size": 0.001}})");
  try {
    shaft::bake(r);
    FAIL() << "expected a refusal";
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("would need about"), std::string::npos) << e.what();
  }
  // An explicit limit below a small bake's need is refused as well.
  EXPECT_THROW(shaft::bake(recipe_from(R"({"domain": {"voxel_size": 0.05}})"), shaft::null_progress(), 1e5),
               shaft::InputError);
}

TEST(Bake, MetadataAndConventionsSurviveTheFile) {
  const std::string dir = shaft_test::scratch_dir("bake-meta");
  const shaft::Recipe r = recipe_from(R"({"seed": 7, "domain": {"voxel_size": 0.05}, "density": {"mu": 2, "sigma": 0.1},
      "direction": {"store": "grid"}})");
  const auto grids = shaft::bake(r);
  const std::string path = dir + "/m.vdb";
  shaft::write_baked(r, grids, path);
  openvdb::io::File file(path);
  file.open();
  const auto meta = file.getMetadata();
  EXPECT_EQ(meta->metaValue<std::string>("creator").rfind("shaft-bake ", 0), 0u);
  EXPECT_EQ(meta->metaValue<double>("shaft:density.mu"), 2.0);
  EXPECT_EQ(meta->metaValue<double>("shaft:density.sigma"), 0.1);
  EXPECT_EQ(meta->metaValue<int64_t>("shaft:seed"), 7);
  EXPECT_EQ(Json::parse(meta->metaValue<std::string>("shaft:recipe")), r.resolved);
  auto d = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("density"));
  auto v = openvdb::gridPtrCast<openvdb::Vec3SGrid>(file.readGrid("direction"));
  ASSERT_TRUE(d && v);
  EXPECT_EQ(d->getGridClass(), openvdb::GRID_FOG_VOLUME);
  EXPECT_EQ(v->getGridClass(), openvdb::GRID_UNKNOWN);
  EXPECT_EQ(v->getVectorType(), openvdb::VEC_CONTRAVARIANT_RELATIVE);
  EXPECT_EQ(d->background(), 0.0f);
  EXPECT_EQ(v->background(), openvdb::Vec3s(0.0f));
  EXPECT_DOUBLE_EQ(d->voxelSize()[0], 0.05);
  EXPECT_TRUE(d->transform() == v->transform());
  EXPECT_EQ(d->evalActiveVoxelBoundingBox(), openvdb::CoordBBox(openvdb::Coord(-20), openvdb::Coord(20)));
  EXPECT_EQ(d->activeVoxelCount(), grids.density->activeVoxelCount());
  file.close();
  // No temporary file is left beside the output.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(Bake, GridDriverRemapsAnInputGrid) {
  const std::string dir = shaft_test::scratch_dir("bake-grid-driver");
  shaft::init_openvdb();
  auto src = openvdb::FloatGrid::create(0.0f);
  src->setTransform(openvdb::math::Transform::createLinearTransform(0.1));
  src->setName("smoke");
  src->fill(openvdb::CoordBBox(openvdb::Coord(-10), openvdb::Coord(10)), 4.0f, true);
  openvdb::io::File(dir + "/smoke.vdb").write({src});
  const shaft::Recipe r = shaft::parse_recipe(Json::parse(R"({"domain": {"min": [-0.5,-0.5,-0.5], "max": [0.5,0.5,0.5],
      "voxel_size": 0.05}, "density": {"mu": 0, "sigma": 0.5, "drivers": [{"type": "grid", "file": "smoke.vdb",
      "grid": "smoke", "min": 0, "max": 8}]}, "direction": {"model": "none"}})"), dir + "/r.json");
  const auto grids = shaft::bake(r);
  // u = 4/8 everywhere inside the source grid: x = 5, d̄ = Φ(ln 5 / 0.5).
  EXPECT_NEAR(grids.stats.density_min, phi(std::log(5.0) / 0.5), 1e-6);
  EXPECT_NEAR(grids.stats.density_max, phi(std::log(5.0) / 0.5), 1e-6);
}

TEST(Bake, UnreadableOrWrongGridDriverInputIsAnInputError) {
  const std::string dir = shaft_test::scratch_dir("bake-grid-bad");
  shaft_test::write_text(dir + "/junk.vdb", "this is not a vdb file");
  for (const std::string file : {"missing.vdb", "junk.vdb"}) {
    const shaft::Recipe r = shaft::parse_recipe(
        Json::parse(R"({"density": {"drivers": [{"type": "grid", "file": ")" + file + R"("}]}})"), dir + "/r.json");
    try {
      shaft::bake(r);
      FAIL() << file;
    } catch (const shaft::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("r.json: density.drivers[0].file: "), std::string::npos) << e.what();
    }
  }
}

}  // namespace

namespace {

TEST(Bake, HalfFloatAndBloscRoundTrip) {
  const std::string dir = shaft_test::scratch_dir("bake-half");
  const shaft::Recipe r =
      recipe_from(R"({"domain": {"voxel_size": 0.1}, "output": {"half_float": true, "compression": "blosc"}})");
  const auto grids = shaft::bake(r);
  shaft::write_baked(r, grids, dir + "/h.vdb");
  openvdb::io::File file(dir + "/h.vdb");
  file.open();
  auto d = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("density"));
  ASSERT_TRUE(d);
  EXPECT_TRUE(d->metaValue<bool>("is_saved_as_half_float"));
  const auto acc = d->getConstAccessor();
  for (auto it = grids.density->cbeginValueOn(); it; ++it)
    ASSERT_NEAR(acc.getValue(it.getCoord()), *it, 1e-3);  // half: 11-bit mantissa, values ≤ 1
}

}  // namespace

namespace {

// docs/model.md "Stability at the extremes", bake side: every extreme bakes, every value is
// finite and in [0, 1], directions stay unit, and the limits come out as the model says.
struct Extreme {
  const char* name;
  const char* recipe;
  double lo, hi;       // expected density range (min ≥ lo, max ≤ hi)
  uint64_t voxels;     // expected active voxels (0: don't check)
};

TEST(Bake, ExtremesStayFiniteAndBounded) {
  const Extreme cases[] = {
      {"sigma 1e-6 (step)", R"({"domain": {"voxel_size": 0.1}, "density": {"sigma": 1e-6}})", 0, 1, 9261},
      {"sigma 1e3 (flat)", R"({"domain": {"voxel_size": 0.1}, "density": {"sigma": 1e3}})", 0.49, 0.51, 0},
      {"mu far above the driver range", R"({"domain": {"voxel_size": 0.1}, "density": {"mu": 1e3}})", 0, 0, 0},
      {"mu far below the driver range", R"({"domain": {"voxel_size": 0.1}, "density": {"mu": -1e3}})", 1, 1, 0},
      {"all x <= 0 gives d = 0", R"({"domain": {"voxel_size": 0.1}, "density": {"x_min": -2, "x_max": -1}})", 0, 0, 0},
      {"voxel 1e-4", R"({"domain": {"min": [0,0,0], "max": [2e-3,2e-3,2e-3], "voxel_size": 1e-4}})", 0, 1, 9261},
      {"voxel 1e4", R"({"domain": {"min": [-1e5,-1e5,-1e5], "max": [1e5,1e5,1e5], "voxel_size": 1e4}})", 0, 1, 9261},
      {"single voxel", R"({"domain": {"min": [-1e-3,-1e-3,-1e-3], "max": [1e-3,1e-3,1e-3], "voxel_size": 0.01}})", 0, 1, 1},
      {"gabor zero frequency", R"({"domain": {"voxel_size": 0.1}, "density": {"model": "gabor", "gabor": {"frequency": 0}}})", 0, 1, 0},
      {"gabor huge contrast", R"({"domain": {"voxel_size": 0.1}, "density": {"model": "gabor", "contrast": 1e6}})", 0, 1, 0},
      {"gabor directions, tiny bandwidth", R"({"domain": {"voxel_size": 0.2}, "direction": {"model": "gabor", "gabor": {"bandwidth": 0.05}}})", 0, 1, 0},
      {"fibonacci n = 1", R"({"domain": {"voxel_size": 0.2}, "direction": {"model": "fibonacci", "count": 1, "store": "grid"}})", 0, 1, 0},
  };
  for (const auto& c : cases) {
    const auto g = shaft::bake(recipe_from(c.recipe));
    if (c.voxels) {
      EXPECT_EQ(g.stats.active_voxels, c.voxels) << c.name;
    }
    for (auto it = g.density->cbeginValueOn(); it; ++it) {
      ASSERT_TRUE(std::isfinite(*it)) << c.name;
      ASSERT_GE(*it, c.lo) << c.name;
      ASSERT_LE(*it, c.hi) << c.name;
    }
    if (g.direction) {
      for (auto it = g.direction->cbeginValueOn(); it; ++it) ASSERT_NEAR((*it).length(), 1.0, 1e-5) << c.name;
    }
  }
}

}  // namespace
