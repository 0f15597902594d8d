// How a bake stores the neighbour directions (docs/bake.md "Stored directions").
#include "shaft/bake/stored_directions.h"

#include <algorithm>
#include <cmath>

#include "shaft/bake/directions.h"
#include "shaft/bake/hashed_cache.h"
#include "shaft/core/hash.h"
#include "shaft/core/error.h"

namespace shaft {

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

constexpr const char* kStore = "shaft:direction_store";
constexpr const char* kModel = "shaft:direction_model";
constexpr const char* kCount = "shaft:direction_count";
constexpr const char* kSeed = "shaft:direction_seed";
constexpr const char* kUnit = "shaft:direction_unit_voxels";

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

void HashedDirections::write(openvdb::MetaMap& grid) const {
  grid.insertMeta(kStore, openvdb::StringMetadata("hashed"));
  grid.insertMeta(kModel, openvdb::StringMetadata(model == Model::kUniform ? "uniform" : "fibonacci"));
  grid.insertMeta(kCount, openvdb::Int64Metadata(int64_t(count)));
  grid.insertMeta(kSeed, openvdb::Int64Metadata(int64_t(seed)));
  grid.insertMeta(kUnit, openvdb::DoubleMetadata(unit_voxels));
}

std::optional<HashedDirections> HashedDirections::read(const openvdb::MetaMap& grid, const std::string& where) {
  const auto store = grid.getMetadata<openvdb::StringMetadata>(kStore);
  if (!store || store->value() != "hashed") return std::nullopt;
  const auto model = grid.getMetadata<openvdb::StringMetadata>(kModel);
  const auto count = grid.getMetadata<openvdb::Int64Metadata>(kCount);
  const auto seed = grid.getMetadata<openvdb::Int64Metadata>(kSeed);
  const auto unit = grid.getMetadata<openvdb::DoubleMetadata>(kUnit);
  const std::string w = where + ": hashed directions: metadata ";
  if (!model || (model->value() != "uniform" && model->value() != "fibonacci"))
    throw InputError(w + kModel + ": expected \"uniform\" or \"fibonacci\"");
  if (!count || count->value() < 1 || count->value() > (int64_t(1) << 24))
    throw InputError(w + kCount + ": expected an integer in [1, 2^24]");
  if (!seed || seed->value() < 0) throw InputError(w + kSeed + ": expected an integer >= 0");
  if (!unit || !(unit->value() >= 1e-6 && unit->value() <= 1e6))
    throw InputError(w + kUnit + ": expected a number in [1e-6, 1e6]");
  HashedDirections h;
  h.model = model->value() == "uniform" ? Model::kUniform : Model::kFibonacci;
  h.count = uint32_t(count->value());
  h.seed = uint64_t(seed->value());
  h.unit_voxels = unit->value();
  return h;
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
