// Direction fields (paper Eq. 4, §6, Future Work; docs/model.md "Direction field").
#include "shaft/bake/directions.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

// Salts of the three Gabor components: any distinct words decorrelate them (hash.h).
constexpr uint64_t kSaltX = 0x6761626f722d7831ull, kSaltY = 0x6761626f722d7932ull,
                   kSaltZ = 0x6761626f722d7a33ull;

}  // namespace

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
