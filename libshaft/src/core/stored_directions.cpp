// How a bake stores the neighbour directions (docs/bake.md "Stored directions").
#include "shaft/core/stored_directions.h"

#include <algorithm>
#include <cmath>

#include <string>

#include "shaft/core/hashed_cache.h"
#include "shaft/core/hash.h"
#include "shaft/core/error.h"

namespace shaft {

// ---- the hashed generators (paper Eq. 4, §6; docs/model.md "Direction field") ----------
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
// 1/Φ² = 2 − Φ: the golden angle is 2π/Φ² (mod 2π).
constexpr double kInvPhi2 = 0.38196601125010515179541316563436;

/// The point with z = 1 − 2u and azimuth 2πv: uniform on the sphere for uniform (u, v)
/// (Archimedes' hat-box theorem: area is uniform in z).
Vec3d from_cylinder(double z, double cycles) {
  const double s = std::sqrt(std::max(0.0, 1.0 - z * z));  // clamp: z may round past ±1
  const double phi = kTwoPi * cycles;
  return {s * std::cos(phi), s * std::sin(phi), z};
}

}  // namespace

Vec3d direction_uniform(int32_t x, int32_t y, int32_t z, uint64_t seed) {
  const uint64_t h = cell_hash(pack_coord(x, y, z), Channel::kDirection, seed);
  const double u = unit_double(hash_words(h, 0));
  const double v = unit_double(hash_words(h, 1));
  return from_cylinder(1.0 - 2.0 * u, v);
}

Vec3d fibonacci_point(uint32_t i, uint32_t n) {
  if (n == 0) throw InputError("fibonacci directions: the count n must be >= 1, got 0");
  if (i >= n)
    throw InputError("fibonacci directions: index " + std::to_string(i) + " out of range [0, " +
                     std::to_string(n) + ")");
  // z at the midpoints of n equal-area bands; azimuth advancing by the golden angle.
  const double z = 1.0 - (2.0 * double(i) + 1.0) / double(n);
  const double turns = double(i) * kInvPhi2;
  return from_cylinder(z, turns - std::floor(turns));
}

Vec3d direction_fibonacci(int32_t x, int32_t y, int32_t z, uint32_t n, uint64_t seed) {
  if (n == 0) throw InputError("fibonacci directions: the count n must be >= 1, got 0");
  const uint64_t h = cell_hash(pack_coord(x, y, z), Channel::kDirectionFibonacci, seed);
  // Multiply-shift: uniform on [0, n) up to a bias below n/2^32.
  const uint32_t i = uint32_t(((h >> 32) * uint64_t(n)) >> 32);
  return fibonacci_point(i, n);
}


int32_t particle_cell_of(int i, double unit_voxels) {
  return int32_t(uint32_t(int64_t(std::floor(double(i) / unit_voxels + 0.5))));
}

void particle_cell_axis(int i, double unit_voxels, int32_t& i0, double& f) {
  const double q = double(i) / unit_voxels;
  double fl = std::floor(q);
  f = q - fl;
  // A voxel centre on a cell centre (to rounding: a voxel a whole multiple of the unit)
  // takes that cell alone, so coarse bakes hold the cells' own values.
  if (f < 1e-9) {
    f = 0;
  } else if (f > 1 - 1e-9) {
    fl += 1;
    f = 0;
  }
  i0 = int32_t(uint32_t(int64_t(fl)));
}

namespace {

inline int32_t next_cell(int32_t i) { return int32_t(uint32_t(i) + 1u); }

// Uniform directions between cell centres: the cells' unit vectors interpolated trilinearly
// and normalised, the nearest cell's where the sum is (near) zero. The arithmetic (weights,
// corner order, skipped zero weights) is the bake's DirectionField::fill_field.
template <class CellDirection>
Vec3d uniform_between_cells(int32_t x, int32_t y, int32_t z, double unit_voxels, const CellDirection& cell_direction) {
  int32_t i0[3];
  double f[3];
  particle_cell_axis(x, unit_voxels, i0[0], f[0]);
  particle_cell_axis(y, unit_voxels, i0[1], f[1]);
  particle_cell_axis(z, unit_voxels, i0[2], f[2]);
  double w[8];
  int nearest = 0;
  for (int c = 0; c < 8; ++c) {
    w[c] = ((c & 4) ? f[0] : 1 - f[0]) * ((c & 2) ? f[1] : 1 - f[1]) * ((c & 1) ? f[2] : 1 - f[2]);
    if (w[c] > w[nearest]) nearest = c;
  }
  double g[3] = {0, 0, 0};
  Vec3d near{0, 0, 0};
  for (int c = 0; c < 8; ++c) {
    if (w[c] == 0.0) continue;
    const int32_t i = (c & 4) ? next_cell(i0[0]) : i0[0];
    const int32_t j = (c & 2) ? next_cell(i0[1]) : i0[1];
    const int32_t k = (c & 1) ? next_cell(i0[2]) : i0[2];
    const Vec3d d = cell_direction(i, j, k);
    for (int a = 0; a < 3; ++a) g[a] += w[c] * d[a];
    if (c == nearest) near = d;
  }
  const double len = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  return len > 1e-6 ? Vec3d{g[0] / len, g[1] / len, g[2] / len} : near;
}

}  // namespace

std::array<float, 3> HashedDirections::at(int32_t x, int32_t y, int32_t z) const {
  Vec3d d;
  if (model == Model::kUniform && unit_voxels != 1.0) {
    d = uniform_between_cells(x, y, z, unit_voxels,
                              [&](int32_t i, int32_t j, int32_t k) { return direction_uniform(i, j, k, seed); });
  } else {
    const int32_t i = particle_cell_of(x, unit_voxels), j = particle_cell_of(y, unit_voxels),
                  k = particle_cell_of(z, unit_voxels);
    d = model == Model::kUniform ? direction_uniform(i, j, k, seed) : direction_fibonacci(i, j, k, count, seed);
  }
  return {float(d[0]), float(d[1]), float(d[2])};
}

std::array<double, 3> hashed_cell_direction(const HashedDirections& h, int32_t i, int32_t j, int32_t k) {
  return h.model == HashedDirections::Model::kUniform ? direction_uniform(i, j, k, h.seed)
                                                      : direction_fibonacci(i, j, k, h.count, h.seed);
}

std::array<float, 3> hashed_between_cells(const HashedDirections& h, int32_t x, int32_t y, int32_t z,
                                          CellDirectionCache& cache) {
  const Vec3d d = uniform_between_cells(x, y, z, h.unit_voxels, [&](int32_t i, int32_t j, int32_t k) {
    return cached_cell_direction(h, i, j, k, cache);
  });
  return {float(d[0]), float(d[1]), float(d[2])};
}

// ---- octahedral codes ---------------------------------------------------------------------
namespace octahedral {
namespace {
// u = (q − kMid)/kMid for q in [0, 2·kMid]: 65535 levels with 0 exact; q = 65535 is never
// written, so the all-ones word kNone is no direction's code.
constexpr double kMid = 32767.0;
inline double sign_of(double v) { return v < 0 ? -1.0 : 1.0; }
inline uint32_t quantise(double u) { return uint32_t(std::lround(std::clamp(u, -1.0, 1.0) * kMid) + 32767); }
}  // namespace

int32_t encode(float x, float y, float z) {
  const double a = std::fabs(double(x)) + std::fabs(double(y)) + std::fabs(double(z));
  if (!(a > 0) || !std::isfinite(a)) return kNone;
  double u = double(x) / a, v = double(y) / a;
  if (z < 0) {  // the lower half folded over the diagonals
    const double fu = (1 - std::fabs(v)) * sign_of(u), fv = (1 - std::fabs(u)) * sign_of(v);
    u = fu;
    v = fv;
  }
  return int32_t((quantise(u) << 16) | quantise(v));
}

std::array<float, 3> decode(int32_t code) {
  if (code == kNone) return {0.f, 0.f, 0.f};
  const uint32_t c = uint32_t(code);
  const double u = (double(c >> 16) - kMid) / kMid, v = (double(c & 0xffffu) - kMid) / kMid;
  const double z = 1 - std::fabs(u) - std::fabs(v);
  double x = u, y = v;
  if (z < 0) {
    x = (1 - std::fabs(v)) * sign_of(u);
    y = (1 - std::fabs(u)) * sign_of(v);
  }
  const double n = std::sqrt(x * x + y * y + z * z);
  return {float(x / n), float(y / n), float(z / n)};
}

double max_error_radians() { return 3.0 * std::sqrt(2.0) / (2 * kMid) + 1e-6; }

}  // namespace octahedral
}  // namespace shaft
