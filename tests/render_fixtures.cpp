// The OpenVDB half of render_fixtures.h, compiled once for the suite.
#include "render_fixtures.h"

#include <algorithm>
#include <cmath>

#include <openvdb/openvdb.h>

namespace shaft_test {

openvdb::Vec3s hashed_direction(int x, int y, int z) {
  const uint64_t h = shaft::cell_hash(shaft::pack_coord(x, y, z), shaft::Channel::kDirection, 0);
  const double zc = 2 * shaft::unit_double(h) - 1, phi = 2 * M_PI * shaft::unit_double(shaft::mix64(h));
  const double r = std::sqrt(std::max(0.0, 1 - zc * zc));
  return openvdb::Vec3s(float(r * std::cos(phi)), float(r * std::sin(phi)), float(zc));
}

void write_grid(const std::string& path, const GridSpec& s) {
  openvdb::initialize();
  auto xf = openvdb::math::Transform::createLinearTransform(s.voxel_size);
  auto density = openvdb::FloatGrid::create(0.f);
  density->setName(s.density_name);
  density->setGridClass(openvdb::GRID_FOG_VOLUME);
  density->setTransform(xf);
  auto dir = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
  dir->setName(s.direction_name);
  dir->setTransform(xf);
  auto da = density->getAccessor();
  auto va = dir->getAccessor();
  for (int x = s.lo.x(); x <= s.hi.x(); ++x)
    for (int y = s.lo.y(); y <= s.hi.y(); ++y)
      for (int z = s.lo.z(); z <= s.hi.z(); ++z) {
        const openvdb::Coord c(x, y, z);
        da.setValue(c, s.field ? s.field(c) : s.density);
        if (s.with_direction) {
          va.setValue(c, s.direction_field ? s.direction_field(c) : hashed_direction(x, y, z));
        }
      }
  for (const openvdb::Coord& c : s.extra) {
    da.setValue(c, s.density);
    if (s.with_direction) va.setValue(c, openvdb::Vec3s(0.f, 0.f, 1.f));
  }
  openvdb::GridPtrVec grids{density};
  if (s.with_direction) grids.push_back(dir);
  if (s.velocity) {
    auto vel = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
    vel->setName("velocity");
    vel->setTransform(xf);
    auto ua = vel->getAccessor();
    for (int x = s.velocity_lo.x(); x <= s.velocity_hi.x(); ++x)
      for (int y = s.velocity_lo.y(); y <= s.velocity_hi.y(); ++y)
        for (int z = s.velocity_lo.z(); z <= s.velocity_hi.z(); ++z) {
          const openvdb::Coord c(x, y, z);
          ua.setValue(c, s.velocity(c));
        }
    grids.push_back(vel);
  }
  openvdb::io::File(path).write(grids);
}

}  // namespace shaft_test
