// The dust field: grid checks, lookups (nearest, trilinear, clamping), bounds and the ray
// spans over active leaf nodes.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <functional>
#include <set>
#include <limits>
#include <memory>
#include <random>
#include <sstream>

#include <glm/geometric.hpp>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include "render_fixtures.h"
#include "shaft/core/error.h"

namespace {

using namespace shaft_test;

using shaft_test::input_error_of;

TEST(Medium, InfoLookupsAndClamping) {
  const std::string dir = test_dir();
  GridSpec g;
  g.voxel_size = 0.5;
  g.lo = openvdb::Coord(0);
  g.hi = openvdb::Coord(3);
  // x-ramp with out-of-range values at both ends (a foreign grid might hold them).
  g.field = [](const openvdb::Coord& c) { return float(c.x()) * 0.6f - 0.4f; };
  write_grid(dir + "/g.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/g.vdb";
  vd.translate = {10, 0, 0};
  vd.scale = 2.0;  // voxel 1.0, world = 2·index·0.5 + (10, 0, 0)
  const shaft::Medium m(vd, true);
  const auto& info = m.info();
  EXPECT_EQ(info.active_voxels, 64u);
  EXPECT_DOUBLE_EQ(info.voxel_size, 1.0);
  EXPECT_NEAR(info.world_min.x, 9.5, 1e-9);
  EXPECT_NEAR(info.world_max.x, 13.5, 1e-9);
  EXPECT_NEAR(info.value_min, -0.4, 1e-6);
  EXPECT_NEAR(info.value_max, 1.4, 1e-6);
  auto s = m.make_sampler();
  bool active = false;
  EXPECT_EQ(s->density({10, 1, 1}, false, active), 0.f);  // −0.4 clamped to 0
  EXPECT_TRUE(active);
  EXPECT_NEAR(s->density({11, 1, 1}, false, active), 0.2f, 1e-6);
  EXPECT_EQ(s->density({13, 1, 1}, false, active), 1.f);  // 1.4 clamped to 1
  EXPECT_NEAR(s->density({11.5, 1, 1}, true, active), 0.5f, 1e-6);  // trilinear midway
  EXPECT_EQ(s->density({20, 1, 1}, false, active), 0.f);
  EXPECT_FALSE(active);
  const glm::dvec3 dir0 = s->direction({11, 1, 1}, {0, 0, 0});
  EXPECT_NEAR(glm::length(dir0), 1.0, 1e-6);
  EXPECT_EQ(s->direction({30, 1, 1}, {0, 0, 0}), glm::dvec3(0));  // background: no direction
}

TEST(Medium, SpansCoverActiveLeavesOnly) {
  const std::string dir = test_dir();
  GridSpec g;
  g.voxel_size = 1.0;
  g.lo = openvdb::Coord(0, 0, 0);
  g.hi = openvdb::Coord(7, 7, 7);  // one leaf node
  write_grid(dir + "/a.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/a.vdb";
  const shaft::Medium m(vd, true);
  auto s = m.make_sampler();
  std::vector<shaft::Span> spans;
  // Along x through the middle: the active voxels span world x ∈ [−0.5, 7.5].
  s->spans({-50, 3, 3}, {1, 0, 0}, 0, 1000, spans);
  ASSERT_EQ(spans.size(), 1u);
  EXPECT_LE(spans[0].t0, 49.5);  // covers the voxels (one voxel of dilation)
  EXPECT_GE(spans[0].t1, 57.5);
  EXPECT_GE(spans[0].t0, 49.5 - 9);  // but not much more than a leaf beyond them
  EXPECT_LE(spans[0].t1, 57.5 + 9);
  s->spans({-50, 40, 3}, {1, 0, 0}, 0, 1000, spans);
  EXPECT_TRUE(spans.empty());
  s->spans({-50, 3, 3}, {1, 0, 0}, 0, 20, spans);  // stops before the volume
  EXPECT_TRUE(spans.empty());
}

// Sampler::spans walks a table of leaf cells (a 3D DDA) when the grid's leaf box is small
// enough, else OpenVDB's intersector: both must give the leaf cells of the 26-neighbour
// dilation of the active voxels, here computed by brute force from the voxel list and
// checked at dense points along rays in every direction. The second grid adds a voxel so
// far away that the table would be too large (the intersector answers).
TEST(Medium, SpansAreTheDilatedLeafCells) {
  const std::string dir = test_dir();
  for (int variant = 0; variant < 2; ++variant) {
    SCOPED_TRACE(variant == 0 ? "table" : "intersector");
    GridSpec g;
    g.voxel_size = 0.5;
    g.lo = openvdb::Coord(-3, 2, 0);
    g.hi = openvdb::Coord(20, 13, 30);  // full leaves inside (the dilation makes them tiles)
    g.extra = {openvdb::Coord(40, 40, 40), openvdb::Coord(-17, 31, 7), openvdb::Coord(47, -9, 24)};
    if (variant == 1) g.extra.push_back(openvdb::Coord(0, 0, 8 * 3000000));
    write_grid(dir + "/spans.vdb", g);
    shaft::VolumeDesc vd;
    vd.path = dir + "/spans.vdb";
    const shaft::Medium m(vd, false);
    auto s = m.make_sampler();
    std::set<std::array<int, 3>> cells;  // leaf cells holding an active voxel or a neighbour of one
    auto mark = [&](const openvdb::Coord& a) {
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz)
            cells.insert({(a.x() + dx) >> 3, (a.y() + dy) >> 3, (a.z() + dz) >> 3});
    };
    for (int x = g.lo.x(); x <= g.hi.x(); ++x)
      for (int y = g.lo.y(); y <= g.hi.y(); ++y)
        for (int z = g.lo.z(); z <= g.hi.z(); ++z) mark(openvdb::Coord(x, y, z));
    for (const auto& a : g.extra) mark(a);
    std::vector<shaft::Span> spans;
    int inside = 0, checked = 0;
    for (int r = 0; r < 60; ++r) {
      // Directions spread over the sphere (a golden-angle spiral), through points near the box.
      const double z = 1.0 - (r + 0.5) / 30.0, phi = 2.399963229728653 * r;
      const glm::dvec3 d(std::sqrt(1 - z * z) * std::cos(phi), std::sqrt(1 - z * z) * std::sin(phi), z);
      const glm::dvec3 c(4.0 + 0.37 * (r % 7), 4.0 + 0.29 * (r % 5), 8.0 + 0.23 * (r % 11));
      const glm::dvec3 o = c - 40.0 * d;
      const double t_end = 80;
      s->spans(o, d, 0, t_end, spans);
      for (size_t k = 1; k < spans.size(); ++k) EXPECT_GT(spans[k].t0, spans[k - 1].t1);  // sorted, merged
      for (double t = 0.0005; t < t_end; t += 0.001) {
        const glm::dvec3 x = (o + t * d) / g.voxel_size;  // index space of the grid's linear transform
        bool on_face = false;
        for (int i = 0; i < 3; ++i) on_face = on_face || std::fabs(x[i] / 8 - std::round(x[i] / 8)) < 1e-6;
        if (on_face) continue;
        const bool marked = cells.count({int(std::floor(x.x / 8)), int(std::floor(x.y / 8)), int(std::floor(x.z / 8))}) > 0;
        bool in_span = false;
        for (const auto& sp : spans) in_span = in_span || (t >= sp.t0 && t <= sp.t1);
        ++checked;
        inside += marked;
        if (marked != in_span) {
          ADD_FAILURE() << "ray " << r << " t " << t << ": cell marked " << marked << ", in a span " << in_span;
          break;
        }
      }
    }
    EXPECT_GT(inside, checked / 20);  // the rays do cross the grid
  }
}

TEST(Medium, GridErrorsNameFileAndGrid) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(3);
  g.with_direction = false;
  write_grid(dir + "/nodir.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/nodir.vdb";
  EXPECT_NE(input_error_of([&] { shaft::Medium m(vd, true); }).find("nodir.vdb: no grid named \"direction\""),
            std::string::npos);
  EXPECT_EQ(input_error_of([&] { shaft::Medium m(vd, false); }), "");  // fine when I_s is off
  vd.density_grid = "smoke";
  EXPECT_NE(input_error_of([&] { shaft::Medium m(vd, false); }).find("no grid named \"smoke\"; the file holds \"density\""),
            std::string::npos);
  // An empty density grid is refused, not rendered black.
  openvdb::initialize();
  auto empty = openvdb::FloatGrid::create(0.f);
  empty->setName("density");
  openvdb::io::File(dir + "/empty.vdb").write({empty});
  vd.path = dir + "/empty.vdb";
  vd.density_grid = "density";
  EXPECT_NE(input_error_of([&] { shaft::Medium m(vd, false); }).find("has no active voxels"), std::string::npos);
  write_text(dir + "/junk.vdb", "not a vdb");
  vd.path = dir + "/junk.vdb";
  EXPECT_NE(input_error_of([&] { shaft::Medium m(vd, false); }).find("not an OpenVDB file"), std::string::npos);
}

// Foreign grids written with OpenVDB directly: a density and a direction grid over the
// index box [lo, hi]³ with transforms of the test's choosing.
struct ForeignGrids {
  openvdb::math::Transform::Ptr density_xf = openvdb::math::Transform::createLinearTransform(0.1);
  openvdb::math::Transform::Ptr direction_xf = density_xf;
  int lo = 0, hi = 7;
  int x_lo = 0, x_hi = -1;  ///< the x range when x_lo <= x_hi (else [lo, hi])
  std::function<float(const openvdb::Coord&)> density = [](const openvdb::Coord&) { return 0.5f; };
  std::function<openvdb::Vec3s(const openvdb::Coord&)> direction = [](const openvdb::Coord&) {
    return openvdb::Vec3s(0, 0, 1);
  };
  float background = 0.f;
  void write(const std::string& path) const {
    openvdb::initialize();
    auto d = openvdb::FloatGrid::create(background);
    d->setName("density");
    d->setTransform(density_xf);
    auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
    v->setName("direction");
    v->setTransform(direction_xf);
    auto da = d->getAccessor();
    auto va = v->getAccessor();
    for (int x = x_lo <= x_hi ? x_lo : lo; x <= (x_lo <= x_hi ? x_hi : hi); ++x)
      for (int y = lo; y <= hi; ++y)
        for (int z = lo; z <= hi; ++z) {
          da.setValue({x, y, z}, density({x, y, z}));
          va.setValue({x, y, z}, direction({x, y, z}));
        }
    openvdb::io::File(path).write({d, v});
  }
};

openvdb::math::Transform::Ptr scaled(double sx, double sy, double sz) {
  openvdb::Mat4d m = openvdb::Mat4d::identity();
  m.setToScale(openvdb::Vec3d(sx, sy, sz));
  return openvdb::math::Transform::createLinearTransform(m);
}

std::string medium_error(const std::string& path, bool need_direction = true) {
  shaft::VolumeDesc vd;
  vd.path = path;
  return input_error_of([&] { shaft::Medium m(vd, need_direction); });
}

TEST(Medium, BadTransformsAreRefusedByName) {
  const std::string dir = test_dir();
  ForeignGrids f;
  // Direction voxels of another size than the density's: they cannot pair voxel for voxel.
  f.direction_xf = openvdb::math::Transform::createLinearTransform(0.2);
  f.write(dir + "/size.vdb");
  EXPECT_NE(medium_error(dir + "/size.vdb")
                .find("size.vdb: grid \"direction\" has a different transform from grid \"density\" (voxel size "
                      "(0.2, 0.2, 0.2) vs (0.1, 0.1, 0.1)"),
            std::string::npos)
      << medium_error(dir + "/size.vdb");
  // Same voxel size, shifted by half a voxel.
  f.direction_xf = openvdb::math::Transform::createLinearTransform(0.1);
  f.direction_xf->postTranslate(openvdb::Vec3d(0.05, 0, 0));
  f.write(dir + "/shift.vdb");
  EXPECT_NE(medium_error(dir + "/shift.vdb").find("index origin at world (0.05, 0, 0) vs (0, 0, 0)"), std::string::npos)
      << medium_error(dir + "/shift.vdb");
  // Non-uniform voxels (both grids alike): refused, naming the voxel size.
  f.density_xf = f.direction_xf = scaled(0.1, 0.1, 0.3);
  f.write(dir + "/aniso.vdb");
  EXPECT_NE(medium_error(dir + "/aniso.vdb")
                .find("aniso.vdb: grid \"density\": expected uniform (cubic) voxels, found voxel size (0.1, 0.1, 0.3)"),
            std::string::npos)
      << medium_error(dir + "/aniso.vdb");
  // A frustum (non-linear) transform.
  f.density_xf = f.direction_xf = openvdb::math::Transform::createFrustumTransform(
      openvdb::BBoxd(openvdb::Vec3d(0), openvdb::Vec3d(7)), 0.5, 1.0, 0.1);
  f.write(dir + "/frustum.vdb");
  EXPECT_NE(medium_error(dir + "/frustum.vdb").find("expected a linear (affine) transform, found"), std::string::npos)
      << medium_error(dir + "/frustum.vdb");
}

// A mirrored (negative-scale) transform is a valid grid: voxel (−i, j, k) under x ↦ −0.1 x
// sits where voxel (i, j, k) sits under 0.1 x, so lookups, bounds, spans and the rendered
// image match the unmirrored grid's.
TEST(Medium, MirroredTransformSamplesTheSameWorld) {
  const std::string dir = test_dir();
  ForeignGrids plain;
  plain.lo = 0;
  plain.hi = 15;
  plain.density = [](const openvdb::Coord& c) { return 0.05f + 0.05f * float(c.x()); };
  plain.direction = [](const openvdb::Coord& c) { return hashed_direction(c.x(), c.y(), c.z()); };
  plain.write(dir + "/plain.vdb");
  // The mirrored file stores voxel (−i, j, k): x indices [−15, 0].
  ForeignGrids mirror = plain;
  mirror.density_xf = mirror.direction_xf = scaled(-0.1, 0.1, 0.1);
  mirror.x_lo = -15;
  mirror.x_hi = 0;
  mirror.density = [](const openvdb::Coord& c) { return 0.05f + 0.05f * float(-c.x()); };
  mirror.direction = [](const openvdb::Coord& c) { return hashed_direction(-c.x(), c.y(), c.z()); };
  mirror.write(dir + "/mirror.vdb");
  shaft::VolumeDesc a, b;
  a.path = dir + "/plain.vdb";
  b.path = dir + "/mirror.vdb";
  const shaft::Medium ma(a, true), mb(b, true);
  EXPECT_EQ(ma.info().active_voxels, mb.info().active_voxels);
  EXPECT_DOUBLE_EQ(mb.info().voxel_size, 0.1);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(ma.info().world_min[i], mb.info().world_min[i], 1e-9) << i;
    EXPECT_NEAR(ma.info().world_max[i], mb.info().world_max[i], 1e-9) << i;
  }
  auto sa = ma.make_sampler(), sb = mb.make_sampler();
  for (const glm::dvec3 p : {glm::dvec3(0.33, 0.71, 0.52), glm::dvec3(1.2, 0.1, 1.4), glm::dvec3(0.04, 1.5, 0.9)}) {
    bool act_a = false, act_b = false;
    EXPECT_FLOAT_EQ(sa->density(p, false, act_a), sb->density(p, false, act_b));
    EXPECT_EQ(act_a, act_b);
    EXPECT_NEAR(sa->density(p, true, act_a), sb->density(p, true, act_b), 1e-6);
    const glm::dvec3 da = sa->direction(p, {0, 0, 0}), db = sb->direction(p, {0, 0, 0});
    EXPECT_NEAR(glm::length(da - db), 0.0, 1e-6);
  }
  std::vector<shaft::Span> spa, spb;
  sa->spans({-5, 0.8, 0.8}, {1, 0, 0}, 0, 100, spa);
  sb->spans({-5, 0.8, 0.8}, {1, 0, 0}, 0, 100, spb);
  ASSERT_FALSE(spa.empty());
  ASSERT_FALSE(spb.empty());
  EXPECT_LE(spb.front().t0, 5.0 - 0.05 + 1e-9);  // both cover world x ∈ [−0.05, 1.55]
  EXPECT_GE(spb.back().t1, 6.55 - 1e-9);
}

// The sampler's direction lookups (its table over the density's leaf cells, the accessor
// past them) against OpenVDB's accessor on the file read back: leaves inside and outside
// the density's box, an 8³ tile, the background, non-unit and zero vectors, every
// neighbour offset, and cell directions at a particle cell of 3 voxels.
TEST(Medium, DirectionLookupsAreTheGridsValues) {
  const std::string dir = test_dir();
  openvdb::initialize();
  const double voxel = 0.1;
  auto d = openvdb::FloatGrid::create(0.f);
  d->setName("density");
  d->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
  auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f, 0.3f, 0.4f));  // background: a direction too
  v->setName("direction");
  v->setTransform(d->transformPtr());
  auto da = d->getAccessor();
  auto va = v->getAccessor();
  for (int x = 0; x < 24; ++x)
    for (int y = 0; y < 16; ++y)
      for (int z = 0; z < 16; ++z) da.setValue({x, y, z}, 0.5f);
  // Direction leaves over a wider box than the density's (its table spans the density's
  // leaf cells and one more), minus the cell at voxel (8, 0, 0), and some zero vectors.
  for (int x = -16; x < 40; ++x)
    for (int y = -8; y < 24; ++y)
      for (int z = -8; z < 24; ++z) {
        if (x >= 8 && x < 16 && y >= 0 && y < 8 && z >= 0 && z < 8) continue;
        const openvdb::Vec3s h = hashed_direction(x, y, z);
        va.setValue({x, y, z}, (x + y + z) % 7 == 0 ? openvdb::Vec3s(0.f) : h * float(1 + (x & 3)));
      }
  v->tree().addTile(1, openvdb::Coord(16, 8, 8), openvdb::Vec3s(2.f, 0.f, 0.f), true);  // replaces a leaf
  openvdb::io::File(dir + "/dirs.vdb").write({d, v});

  openvdb::io::File in(dir + "/dirs.vdb");
  in.open();
  const auto ref = openvdb::gridPtrCast<openvdb::Vec3SGrid>(in.readGrid("direction"));
  in.close();
  auto racc = ref->getConstAccessor();
  const auto expected = [&](const openvdb::Coord& c) {
    const openvdb::Vec3s w = racc.getValue(c);
    const double len = std::sqrt(double(w[0]) * w[0] + double(w[1]) * w[1] + double(w[2]) * w[2]);
    return len > 1e-6 ? glm::dvec3(w[0], w[1], w[2]) / len : glm::dvec3(0);
  };
  ASSERT_EQ(racc.getValue({20, 12, 12}), openvdb::Vec3s(2.f, 0.f, 0.f));  // the tile is in the file

  shaft::VolumeDesc vd;
  vd.path = dir + "/dirs.vdb";
  const shaft::Medium m(vd, true);
  auto s = m.make_sampler();
  size_t checked = 0, outside = 0;
  for (int x = -14; x < 38; x += 1)
    for (int y = -6; y < 22; y += 3)
      for (int z = -6; z < 22; z += 2) {
        // Off the voxel centre by less than half a voxel: the nearest voxel is (x, y, z).
        const glm::dvec3 p = glm::dvec3(x + 0.3, y - 0.2, z + 0.45) * voxel;
        for (const glm::ivec3 off : {glm::ivec3(0), glm::ivec3(1, 0, 0), glm::ivec3(-1, 1, 0), glm::ivec3(0, -1, 1),
                                     glm::ivec3(1, 1, -1)}) {
          const openvdb::Coord c(x + off.x, y + off.y, z + off.z);
          ASSERT_EQ(s->direction(p, off), expected(c)) << c;
          ++checked;
          outside += c.x() < -8 || c.x() >= 32 || c.y() < -8 || c.y() >= 24 || c.z() < -8 || c.z() >= 24;
        }
        // Also right after a density lookup at p (its voxel is reused).
        bool active = false;
        s->density(p, true, active);
        ASSERT_EQ(s->direction(p, glm::ivec3(0)), expected(openvdb::Coord(x, y, z)));
      }
  EXPECT_GT(outside, 100u);  // the accessor's side was exercised too
  EXPECT_GT(checked, 10000u);
  for (int x = -5; x < 13; ++x)
    for (int y = -3; y < 8; ++y)
      for (int z = -3; z < 8; ++z)
        ASSERT_EQ(s->cell_direction({x, y, z}, 3.0), expected(openvdb::Coord(3 * x, 3 * y, 3 * z))) << x << " " << y << " " << z;
}

TEST(Medium, NonFiniteValuesAreRefusedAndOutOfRangeCounted) {
  const std::string dir = test_dir();
  ForeignGrids f;
  f.density = [](const openvdb::Coord& c) {
    return c == openvdb::Coord(3, 4, 5) ? std::numeric_limits<float>::quiet_NaN() : 0.5f;
  };
  f.write(dir + "/nan.vdb");
  EXPECT_NE(medium_error(dir + "/nan.vdb").find("nan.vdb: grid \"density\": non-finite value (nan) at voxel (3, 4, 5)"),
            std::string::npos)
      << medium_error(dir + "/nan.vdb");
  f.density = [](const openvdb::Coord& c) {
    return c == openvdb::Coord(7, 0, 1) ? -std::numeric_limits<float>::infinity() : 0.5f;
  };
  f.write(dir + "/inf.vdb");
  EXPECT_NE(medium_error(dir + "/inf.vdb").find("non-finite value (-inf) at voxel (7, 0, 1)"), std::string::npos)
      << medium_error(dir + "/inf.vdb");
  f.density = [](const openvdb::Coord&) { return 0.5f; };
  f.background = std::numeric_limits<float>::quiet_NaN();  // trilinear lookups read the background
  f.write(dir + "/bg.vdb");
  EXPECT_NE(medium_error(dir + "/bg.vdb").find("non-finite background value"), std::string::npos);
  f.background = 0.f;
  f.direction = [](const openvdb::Coord& c) {
    return c.x() == 2 ? openvdb::Vec3s(0, std::numeric_limits<float>::infinity(), 0) : openvdb::Vec3s(1, 0, 0);
  };
  f.write(dir + "/dirinf.vdb");
  EXPECT_NE(medium_error(dir + "/dirinf.vdb").find("dirinf.vdb: grid \"direction\": non-finite vector at voxel (2, "),
            std::string::npos)
      << medium_error(dir + "/dirinf.vdb");
  // d̄ outside [0, 1]: loaded, counted, clamped on lookup.
  f.direction = [](const openvdb::Coord&) { return openvdb::Vec3s(1, 0, 0); };
  f.density = [](const openvdb::Coord& c) { return c.x() == 0 ? -3.f : c.x() == 7 ? 2.f : 0.25f; };
  f.write(dir + "/wide.vdb");
  shaft::VolumeDesc vd;
  vd.path = dir + "/wide.vdb";
  const shaft::Medium m(vd, true);
  EXPECT_EQ(m.info().out_of_range, 2u * 64u);
  EXPECT_FLOAT_EQ(float(m.info().value_min), -3.f);
  EXPECT_FLOAT_EQ(float(m.info().value_max), 2.f);
  bool active = false;
  auto s = m.make_sampler();
  EXPECT_EQ(s->density({0.0, 0.3, 0.3}, false, active), 0.f);
  EXPECT_EQ(s->density({0.7, 0.3, 0.3}, false, active), 1.f);
  EXPECT_EQ(s->density({0.7, 0.3, 0.3}, true, active), 1.f);  // trilinear of 2 and 0.25 still clamped
}

// The scan's range and out-of-range count against a brute force over OpenVDB's own value
// iterator, on a grid of full leaves, partly active leaves, inactive voxels holding
// out-of-range values (not counted) and active tiles (counted per voxel); and non-finite
// values in a tile or a partly active leaf named at the voxel the tree meets first.
TEST(Medium, ScanCountsActiveVoxelsLeavesAndTiles) {
  const std::string dir = test_dir();
  openvdb::initialize();
  auto make = [](float tile_value, float sparse_value) {
    auto d = openvdb::FloatGrid::create(0.f);
    d->setName("density");
    d->setTransform(openvdb::math::Transform::createLinearTransform(0.1));
    auto a = d->getAccessor();
    for (int x = 0; x < 16; ++x)
      for (int y = 0; y < 8; ++y)
        for (int z = 0; z < 8; ++z) a.setValue({x, y, z}, 0.01f * float((x * 7 + y * 3 + z) % 97));  // full leaves
    for (int i = 0; i < 8; ++i) a.setValue({40 + i, 3, 5}, i == 5 ? sparse_value : 0.3f + 0.05f * float(i));
    a.setValueOff({41, 0, 0}, 7.f);   // inactive, out of range: not counted
    a.setValueOff({2, 2, 2}, -5.f);   // an inactive voxel inside a full leaf
    d->tree().addTile(1, openvdb::Coord(64, 0, 0), tile_value, true);  // 512 active voxels
    d->tree().addTile(1, openvdb::Coord(64, 8, 0), 9.f, false);        // an inactive tile
    return d;
  };
  auto write = [&](const std::string& name, openvdb::FloatGrid::Ptr d) {
    auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
    v->setName("direction");
    v->setTransform(d->transformPtr());
    v->tree().topologyUnion(d->tree());
    openvdb::io::File(dir + "/" + name).write({d, v});
    return dir + "/" + name;
  };
  const auto d = make(1.5f, -0.25f);
  double lo = 1e300, hi = -1e300;
  uint64_t outside = 0, active = 0;
  for (auto it = d->cbeginValueOn(); it; ++it) {
    lo = std::min(lo, double(*it));
    hi = std::max(hi, double(*it));
    if (*it < 0.f || *it > 1.f) outside += it.getVoxelCount();
    active += it.getVoxelCount();
  }
  ASSERT_EQ(outside, 512u + 1u);
  shaft::VolumeDesc vd;
  vd.path = write("scan.vdb", d);
  const shaft::Medium m(vd, false);
  EXPECT_EQ(m.info().active_voxels, active);
  EXPECT_EQ(m.info().out_of_range, outside);
  EXPECT_EQ(m.info().value_min, lo);
  EXPECT_EQ(m.info().value_max, hi);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(medium_error(write("tilenan.vdb", make(nan, 0.5f)), false).find("non-finite value (nan) at voxel (64, 0, 0)"),
            std::string::npos);
  EXPECT_NE(medium_error(write("leafnan.vdb", make(0.5f, nan)), false).find("non-finite value (nan) at voxel (45, 3, 5)"),
            std::string::npos);
}

// The load's range and out-of-range count (read straight from the leaves when the grid has
// no active tiles, through the value iterator otherwise) against a direct count over the
// values written: inactive voxels never count, an active tile counts once per voxel, and a
// NaN several leaves in is still named by its voxel.
TEST(Medium, ValueRangeOverLeavesAndTiles) {
  const std::string dir = test_dir();
  openvdb::initialize();
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-0.5f, 1.5f);
  auto grid = openvdb::FloatGrid::create(0.f);
  grid->setName("density");
  grid->setTransform(openvdb::math::Transform::createLinearTransform(0.1));
  auto acc = grid->getAccessor();
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  uint64_t out = 0, active = 0;
  for (int x = -3; x < 19; ++x)
    for (int y = 0; y < 13; ++y)
      for (int z = 5; z < 14; ++z) {
        if ((x + 2 * y + 3 * z) % 7 == 0) {
          acc.setValueOff({x, y, z}, 7.f);  // inactive: outside [0, 1] but not counted
          continue;
        }
        const float v = u(rng);
        acc.setValue({x, y, z}, v);
        lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
        out += v < 0.f || v > 1.f;
        ++active;
      }
  ASSERT_GT(grid->tree().leafCount(), 8u);
  ASSERT_EQ(grid->tree().activeTileCount(), 0u);
  shaft::VolumeDesc vd;
  vd.path = dir + "/leaves.vdb";
  openvdb::io::File(vd.path).write({grid});
  {
    const shaft::Medium m(vd, false);
    EXPECT_EQ(m.info().active_voxels, active);
    EXPECT_EQ(m.info().value_min, lo);
    EXPECT_EQ(m.info().value_max, hi);
    EXPECT_EQ(m.info().out_of_range, out);
  }
  // An active 8³ tile of 1.75 away from the leaves.
  grid->tree().addTile(1, openvdb::Coord(64, 0, 0), 1.75f, true);
  ASSERT_EQ(grid->tree().activeTileCount(), 1u);
  vd.path = dir + "/tile.vdb";
  openvdb::io::File(vd.path).write({grid});
  {
    const shaft::Medium m(vd, false);
    EXPECT_EQ(m.info().value_min, lo);
    EXPECT_EQ(m.info().value_max, 1.75);
    EXPECT_EQ(m.info().out_of_range, out + 512u);
  }
  grid->tree().addTile(1, openvdb::Coord(64, 0, 0), 0.f, false);
  acc.setValue({17, 12, 13}, std::numeric_limits<float>::quiet_NaN());
  ASSERT_EQ(grid->tree().activeTileCount(), 0u);
  vd.path = dir + "/late_nan.vdb";
  openvdb::io::File(vd.path).write({grid});
  EXPECT_NE(medium_error(vd.path, false).find("non-finite value (nan) at voxel (17, 12, 13)"), std::string::npos)
      << medium_error(vd.path, false);
}

// The memory estimate reads the grid descriptors only and tracks what the grids take.
TEST(Medium, GridMemoryEstimateFromDescriptors) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(63);  // 512 leaf nodes
  write_grid(dir + "/g.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/g.vdb";
  const double d_only = shaft::estimate_grid_memory(vd, false), both = shaft::estimate_grid_memory(vd, true);
  EXPECT_GT(d_only, 512.0 * 512 * 4);          // at least the leaf values
  EXPECT_LT(d_only, 2 * 512.0 * 512 * 4);
  EXPECT_GT(both, d_only + 512.0 * 512 * 12);  // plus the Vec3s leaves
  // A velocity grid (motion blur) counts only when an open shutter loads it: 64 leaves of
  // Vec3s values.
  EXPECT_EQ(shaft::estimate_grid_memory(vd, false, true), d_only);  // none in the file
  g.velocity = [](const openvdb::Coord&) { return openvdb::Vec3s(1.f, 0.f, 0.f); };
  g.velocity_lo = openvdb::Coord(0);
  g.velocity_hi = openvdb::Coord(31);
  write_grid(dir + "/gv.vdb", g);
  vd.path = dir + "/gv.vdb";
  const double closed = shaft::estimate_grid_memory(vd, false), open = shaft::estimate_grid_memory(vd, false, true);
  EXPECT_EQ(closed, d_only);
  EXPECT_GT(open, closed + 64.0 * 512 * 12);
  EXPECT_LT(open, closed + 3 * 64.0 * 512 * 12);  // with its tree's internal nodes
  vd.velocity_grid.clear();  // no velocity grid named: still dust
  EXPECT_EQ(shaft::estimate_grid_memory(vd, false, true), closed);
  vd.path = dir + "/none.vdb";
  EXPECT_NE(input_error_of([&] { shaft::estimate_grid_memory(vd, true); }).find("none.vdb"), std::string::npos);
}

}  // namespace

namespace {

// A hard-edged box of d̄ = 1 whose low faces lie on leaf boundaries (index 0), voxel 1.
shaft::Medium hard_box(const std::string& dir) {
  GridSpec g;
  g.voxel_size = 1.0;
  g.lo = openvdb::Coord(0, 0, 0);
  g.hi = openvdb::Coord(15, 15, 15);
  g.density = 1.0f;
  write_grid(dir + "/hard.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/hard.vdb";
  return shaft::Medium(vd, true);
}

}  // namespace

// Issue 12 §6: the trilinear field has a one-voxel ramp into the inactive zero voxels
// beyond a hard edge (OpenVDB's BoxSampler, vdb_render, Cycles); it is sampled, while the
// nearest filter keeps each voxel's own cube.
TEST(Medium, TrilinearSamplesTheRampBeyondAHardEdge) {
  const shaft::Medium m = hard_box(test_dir());
  auto s = m.make_sampler();
  bool active = false;
  // Inside: 1. Half a voxel beyond a face: halfway down the ramp; beyond an edge and a
  // corner: the products of the per-axis ramps.
  EXPECT_EQ(s->density({5, 5, 5}, true, active), 1.f);
  EXPECT_EQ(s->density({-0.5, 5.2, 5.7}, true, active), 0.5f);
  EXPECT_TRUE(active);
  EXPECT_EQ(s->density({-0.5, -0.5, 5.3}, true, active), 0.25f);
  EXPECT_TRUE(active);
  EXPECT_EQ(s->density({-0.5, -0.5, -0.5}, true, active), 0.125f);
  EXPECT_EQ(s->density({15.75, 5, 5}, true, active), 0.25f);  // a high face
  EXPECT_TRUE(active);
  EXPECT_EQ(s->density({-0.25, 15.5, 15.5}, true, active), 0.1875f);  // an edge, the stencil across leaves
  EXPECT_TRUE(active);
  EXPECT_EQ(s->density({-1.5, 5, 5}, true, active), 0.f);  // beyond the ramp
  EXPECT_FALSE(active);
  EXPECT_EQ(s->density({5, 5, 17.01}, true, active), 0.f);
  EXPECT_FALSE(active);
  // nearest: a voxel's cube [i − ½, i + ½)
  EXPECT_EQ(s->density({-0.49, 5, 5}, false, active), 1.f);
  EXPECT_TRUE(active);
  EXPECT_EQ(s->density({-0.51, 5, 5}, false, active), 0.f);
  EXPECT_FALSE(active);
  // A box inside one leaf: the leaf-local path sees the same ramp.
  const std::string dir = test_dir();
  GridSpec g;
  g.voxel_size = 1.0;
  g.lo = openvdb::Coord(2, 2, 2);
  g.hi = openvdb::Coord(5, 5, 5);
  g.density = 1.0f;
  write_grid(dir + "/small.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/small.vdb";
  const shaft::Medium small(vd, true);
  auto t = small.make_sampler();
  EXPECT_EQ(t->density({1.5, 3.3, 4.1}, true, active), 0.5f);
  EXPECT_TRUE(active);
  EXPECT_EQ(t->density({5.75, 5.5, 3}, true, active), 0.125f);
  EXPECT_TRUE(active);
  EXPECT_EQ(t->density({0.9, 3, 3}, true, active), 0.f);
  EXPECT_FALSE(active);
}

// Empty-space skipping is exact: every lattice point of a ray where the field is active
// lies inside a span, including rays along the strips of the box's edges where two low
// faces lie on leaf boundaries (face-only dilation gave them no span), and rays across the
// corners. Brute force: every lattice point of the whole ray, no spans.
TEST(Medium, SpansCoverTheWholeSupportAlongEdgesAndCorners) {
  const shaft::Medium m = hard_box(test_dir());
  auto s = m.make_sampler();
  std::vector<shaft::Span> spans;
  struct Ray {
    glm::dvec3 o, d;
  };
  std::vector<Ray> rays = {
      {{-0.5, -0.5, -30}, {0, 0, 1}},    // along the edge x = y = −½ (the low faces' shared edge)
      {{-0.9, -0.2, -30}, {0, 0, 1}},    // the same strip, off centre
      {{-30, -0.6, -0.4}, {1, 0, 0}},    // along the edge y = z = −½
      {{-0.3, -30, 15.8}, {0, 1, 0}},    // along a low/high edge
      {{15.6, 15.6, -30}, {0, 0, 1}},    // along the high-high edge
  };
  // Nearly axis-parallel and diagonal rays grazing the corners.
  for (int k = 0; k < 40; ++k) {
    const double a = 0.05 * k;
    rays.push_back({{-0.5 - 0.02 * k, -0.5, -30}, glm::normalize(glm::dvec3(0.001 * k, 0.0005 * k, 1))});
    rays.push_back({{-20 - a, -20, -20 + a}, glm::normalize(glm::dvec3(1, 1, 1))});
  }
  for (int mode = 0; mode < 2; ++mode) {
    const bool trilinear = mode == 0;
    for (size_t r = 0; r < rays.size(); ++r) {
      SCOPED_TRACE("ray " + std::to_string(r) + (trilinear ? " trilinear" : " nearest"));
      const Ray& ray = rays[r];
      const double step = 0.05, t_end = 80;
      double all = 0, in_spans = 0;
      int active_points = 0;
      s->spans(ray.o, ray.d, 0, t_end, spans);
      for (double t = 0.5 * step; t < t_end; t += step) {
        bool active = false;
        const float v = s->density(ray.o + t * ray.d, trilinear, active);
        if (!active) continue;
        ++active_points;
        all += v;
        for (const auto& sp : spans)
          if (t >= sp.t0 && t <= sp.t1) {
            in_spans += v;
            break;
          }
      }
      if (trilinear) {
        EXPECT_GT(active_points, 0);  // (nearest: some strips lie outside every voxel)
      }
      EXPECT_EQ(in_spans, all);
    }
  }
}

namespace {

// One load's observable result: its info and lookups at points inside and around the grid.
std::string medium_probe(const shaft::Medium& m) {
  const auto& i = m.info();
  std::ostringstream os;
  os.precision(17);
  os << i.active_voxels << " " << i.voxel_size << " " << i.value_min << " " << i.value_max << " " << i.out_of_range
     << " " << i.has_direction << " " << i.unit_voxels << " " << i.world_min.x << " " << i.world_max.z << "\n";
  auto s = m.make_sampler();
  std::vector<shaft::Span> spans;
  for (int k = 0; k < 400; ++k) {
    const glm::dvec3 p(-0.3 + 0.011 * k, 0.05 + 0.007 * (k % 37), 0.02 + 0.013 * (k % 23));
    bool a1 = false, a2 = false;
    const float tri = s->density(p, true, a1);
    const float near = s->density(p, false, a2);
    const glm::dvec3 d = s->direction(p, {0, 0, 0});
    os << tri << " " << a1 << " " << near << " " << a2 << " " << d.x << " " << d.y << " " << d.z << "\n";
    s->spans(p, glm::normalize(glm::dvec3(1, 0.3, 0.2)), 0, 10, spans);
    for (const auto& sp : spans) os << sp.t0 << "," << sp.t1 << " ";
  }
  return os.str();
}

}  // namespace

// The density and direction grids are read (and scanned) concurrently: the Medium at any
// thread count is the one a serial load gives, and of several faults the one a serial load
// meets first is reported, every time.
TEST(Medium, ConcurrentLoadIsTheSerialLoad) {
  const std::string dir = test_dir();
  ForeignGrids f;
  f.lo = 0;
  f.hi = 21;  // several leaf nodes per axis
  f.density = [](const openvdb::Coord& c) { return float((c.x() * 7 + c.y() * 3 + c.z()) % 11) / 10.f; };
  f.direction = [](const openvdb::Coord& c) { return openvdb::Vec3s(float(c.x() + 1), float(c.y() % 3), -1.f); };
  f.write(dir + "/mix.vdb");
  shaft::VolumeDesc vd;
  vd.path = dir + "/mix.vdb";
  std::string serial;
  {
    const tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    serial = medium_probe(shaft::Medium(vd, true));
  }
  for (int run = 0; run < 4; ++run) EXPECT_EQ(medium_probe(shaft::Medium(vd, true)), serial) << "run " << run;

  // A NaN density and an infinite direction: the density's scan comes first.
  f.density = [](const openvdb::Coord& c) {
    return c == openvdb::Coord(9, 4, 5) ? std::numeric_limits<float>::quiet_NaN() : 0.5f;
  };
  f.direction = [](const openvdb::Coord& c) {
    return c.x() == 2 ? openvdb::Vec3s(0, std::numeric_limits<float>::infinity(), 0) : openvdb::Vec3s(1, 0, 0);
  };
  f.write(dir + "/both.vdb");
  for (int threads : {1, 2, 0}) {
    std::unique_ptr<tbb::global_control> limit;
    if (threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);
    for (int run = 0; run < 3; ++run) {
      const std::string e = medium_error(dir + "/both.vdb");
      EXPECT_NE(e.find("grid \"density\": non-finite value (nan) at voxel (9, 4, 5)"), std::string::npos)
          << threads << " threads: " << e;
    }
  }
  // A direction grid of the wrong type and a NaN density: the direction's type is checked on
  // reading, before any scan (the serial order), so that is the error.
  openvdb::initialize();
  auto d = openvdb::FloatGrid::create(0.f);
  d->setName("density");
  auto v = openvdb::FloatGrid::create(0.f);
  v->setName("direction");
  d->tree().setValue(openvdb::Coord(1, 2, 3), std::numeric_limits<float>::quiet_NaN());
  d->tree().setValue(openvdb::Coord(1, 2, 4), 0.5f);
  v->tree().setValue(openvdb::Coord(1, 2, 3), 1.f);
  openvdb::io::File(dir + "/wrongtype.vdb").write({d, v});
  for (int run = 0; run < 3; ++run) {
    const std::string e = medium_error(dir + "/wrongtype.vdb");
    EXPECT_NE(e.find("grid \"direction\": expected a Vec3SGrid, found float grid"), std::string::npos) << e;
  }
}

// A model that does not read directions (the physical model, model.is_gain=0) does not load
// the direction grid: three times the density's bytes (issue 29). The file still says it has
// one, and a broken direction grid it never reads does not stop it.
TEST(Medium, DirectionGridIsLoadedOnlyWhenTheModelReadsIt) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(63);  // 512 leaves: their values outweigh the internal nodes
  write_grid(dir + "/withdir.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/withdir.vdb";
  const shaft::Medium with(vd, true), without(vd, false);
  EXPECT_TRUE(with.info().has_direction);
  EXPECT_TRUE(with.info().direction_in_file);
  EXPECT_FALSE(without.info().has_direction);
  EXPECT_TRUE(without.info().direction_in_file);
  EXPECT_EQ(without.info().direction_bytes, 0.0);
  // Vec3f against float values over the same leaves.
  EXPECT_GT(with.info().direction_bytes, 2.5 * with.info().density_bytes);
  EXPECT_EQ(with.info().density_bytes, without.info().density_bytes);
  bool active = false;
  const auto s = without.make_sampler();
  const shaft::dvec3 p = s->voxel_centre({3, 4, 5});
  EXPECT_EQ(s->density(p, true, active), with.make_sampler()->density(p, true, active));
  EXPECT_EQ(s->direction(p, {0, 0, 0}), shaft::dvec3(0.0));
  EXPECT_NE(with.make_sampler()->direction(p, {0, 0, 0}), shaft::dvec3(0.0));
  ForeignGrids f;
  f.direction = [](const openvdb::Coord& c) {
    return c.x() == 2 ? openvdb::Vec3s(0, std::numeric_limits<float>::infinity(), 0) : openvdb::Vec3s(1, 0, 0);
  };
  f.write(dir + "/dirinf_unread.vdb");
  EXPECT_EQ(medium_error(dir + "/dirinf_unread.vdb", false), "");
  EXPECT_NE(medium_error(dir + "/dirinf_unread.vdb", true).find("non-finite vector"), std::string::npos);
}
