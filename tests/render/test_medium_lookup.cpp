// The sampler's density lookups against OpenVDB's own, bit for bit, on both sides of the
// origin: the march's index arithmetic (its world → index map, written out for speed) must
// pick the same voxels and weights as OpenVDB's.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include "render_fixtures.h"
#include "shaft/io/vdb_io.h"

namespace {

using namespace shaft_test;

uint32_t bits(float v) {
  uint32_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

// Random d̄ over a box across the origin (leaves on both sides, stencils across leaf
// faces), with a placement that is neither a unit voxel nor centred on the origin.
TEST(MediumLookup, TrilinearAndNearestAreOpenVdbsAcrossTheOrigin) {
  const std::string dir = test_dir();
  GridSpec g;
  g.voxel_size = 0.037;
  g.lo = openvdb::Coord(-19, -13, -21);
  g.hi = openvdb::Coord(18, 22, 11);
  g.with_direction = false;
  g.field = [](const openvdb::Coord& c) {
    const uint32_t h = uint32_t(c.x() * 73856093) ^ uint32_t(c.y() * 19349663) ^ uint32_t(c.z() * 83492791);
    return float((h >> 8) & 0xffff) / 65535.f;  // [0, 1]: the sampler's clamp leaves it alone
  };
  write_grid(dir + "/mixed.vdb", g);
  shaft::VolumeDesc vd;
  vd.path = dir + "/mixed.vdb";
  const shaft::Medium m(vd, false);
  auto grid = shaft::read_float_grid(vd.path, "density");
  auto acc = grid->getConstAccessor();
  openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> box(acc,
                                                                                                 grid->transform());
  auto s = m.make_sampler();
  std::mt19937_64 rng(7);
  // World points over the box and a voxel beyond it; a quarter of them on voxel centres,
  // faces or corners (integer and half-integer index coordinates), where floors tie.
  std::uniform_real_distribution<double> ux(-20.5, 19.5), uy(-14.5, 23.5), uz(-22.5, 12.5);
  std::uniform_int_distribution<int> pick(0, 3);
  size_t active_seen = 0, inactive_seen = 0, negative_seen = 0;
  for (int n = 0; n < 200000; ++n) {
    openvdb::Vec3d x(ux(rng), uy(rng), uz(rng));
    if (pick(rng) == 0)
      for (int i = 0; i < 3; ++i) x[i] = std::round(2 * x[i]) / 2;
    const openvdb::Vec3d w = grid->transform().indexToWorld(x);
    const shaft::dvec3 p(w[0], w[1], w[2]);
    bool active = false;
    const float tri = s->density(p, true, active);
    const float want = box.wsSample(w);
    ASSERT_EQ(bits(tri), bits(std::max(want, 0.f))) << "trilinear at index " << x;
    // The nearest voxel: OpenVDB's world → index map and round-half-up, as the sampler's.
    const openvdb::Vec3d xi = grid->transform().worldToIndex(w);
    const openvdb::Coord c(int(std::floor(xi[0] + 0.5)), int(std::floor(xi[1] + 0.5)), int(std::floor(xi[2] + 0.5)));
    float v = 0;
    const bool on = acc.probeValue(c, v);
    bool nearest_active = false;
    const float near = s->density(p, false, nearest_active);
    ASSERT_EQ(nearest_active, on) << "nearest at index " << x;
    ASSERT_EQ(bits(near), bits(on ? v : 0.f)) << "nearest at index " << x;
    const glm::ivec3 voxel = s->voxel(p);
    ASSERT_EQ(voxel, glm::ivec3(c.x(), c.y(), c.z())) << "voxel at index " << x;
    (on ? active_seen : inactive_seen)++;
    if (xi[0] < 0 && xi[1] < 0 && xi[2] < 0) ++negative_seen;
  }
  // The test covers what it claims: both sides of the origin, in and beyond the box.
  EXPECT_GT(active_seen, 100000u);
  EXPECT_GT(inactive_seen, 5000u);
  EXPECT_GT(negative_seen, 10000u);
}

// A rotated, shifted placement: every term of the world → index map is non-zero, so a
// lookup that used them wrongly (transposed, a row or the shift missed) reads other voxels.
// (Summing the same terms in another order moves the weights by a double's last bit, which
// the float results do not show: that bit-identity is the images', scripts/check_identical.sh.)
TEST(MediumLookup, TrilinearUnderARotatedTransformIsBoxSamplerAtTheMapsIndexPoint) {
  openvdb::initialize();
  const std::string path = test_dir() + "/rotated.vdb";
  auto grid = openvdb::FloatGrid::create(0.f);
  grid->setName("density");
  openvdb::math::Transform::Ptr xf = openvdb::math::Transform::createLinearTransform(0.05);
  xf->postRotate(0.3, openvdb::math::Z_AXIS);
  xf->postRotate(-0.7, openvdb::math::X_AXIS);
  xf->postTranslate(openvdb::Vec3d(0.31, -1.7, 2.9));
  grid->setTransform(xf);
  auto acc = grid->getAccessor();
  for (int x = -12; x < 12; ++x)
    for (int y = -9; y < 14; ++y)
      for (int z = -11; z < 10; ++z) {
        const uint32_t h = uint32_t(x * 73856093) ^ uint32_t(y * 19349663) ^ uint32_t(z * 83492791);
        acc.setValue(openvdb::Coord(x, y, z), float((h >> 8) & 0xffff) / 65535.f);
      }
  openvdb::io::File(path).write({grid});
  shaft::VolumeDesc vd;
  vd.path = path;
  const shaft::Medium m(vd, false);
  auto s = m.make_sampler();
  const openvdb::Mat4d inv = grid->transform().baseMap()->getAffineMap()->getMat4().inverse();
  auto cacc = grid->getConstAccessor();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-12.5, 13.5);
  size_t compared = 0;
  for (int n = 0; n < 100000; ++n) {
    const openvdb::Vec3d w = grid->transform().indexToWorld(openvdb::Vec3d(u(rng) - 1, u(rng), u(rng) - 2));
    const openvdb::Vec3d x = inv.transform(w);
    float want = 0;
    openvdb::tools::BoxSampler::sample(cacc, x, want);
    bool active = false;
    const float got = s->density(shaft::dvec3(w[0], w[1], w[2]), true, active);
    if (!active) continue;  // outside the stencils of active voxels the sampler reads 0
    ASSERT_EQ(bits(got), bits(std::max(want, 0.f))) << "at index " << x;
    ++compared;
  }
  EXPECT_GT(compared, 50000u);
}

}  // namespace
