// Direction fields (paper Eq. 4, §6, Future Work; docs/model.md "Direction field").
#include "shaft/bake/directions.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
// 1/Φ² = 2 − Φ: the golden angle is 2π/Φ² (mod 2π).
constexpr double kInvPhi2 = 0.38196601125010515179541316563436;
// Salts of the three Gabor components: any distinct words decorrelate them (hash.h).
constexpr uint64_t kSaltX = 0x6761626f722d7831ull, kSaltY = 0x6761626f722d7932ull,
                   kSaltZ = 0x6761626f722d7a33ull;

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

GaborDirections::GaborDirections(const GaborParams& params)
    : nx_(params, kSaltX), ny_(params, kSaltY), nz_(params, kSaltZ), seed_(params.seed) {}

Vec3d GaborDirections::at(double px, double py, double pz, int32_t x, int32_t y, int32_t z) const {
  const double vx = nx_.evaluate(px, py, pz);
  const double vy = ny_.evaluate(px, py, pz);
  const double vz = nz_.evaluate(px, py, pz);
  const double n = std::sqrt(vx * vx + vy * vy + vz * vz);
  // Below 1e-12 σ the direction is rounding noise (and 0/0 at an exact zero, e.g. no impulse
  // within reach): take the voxel's uniform direction instead. Non-finite p lands here too.
  if (!(n > 1e-12 * nx_.sigma()) || !std::isfinite(n)) return direction_uniform(x, y, z, seed_);
  return {vx / n, vy / n, vz / n};
}

}  // namespace shaft
