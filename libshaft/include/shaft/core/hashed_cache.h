// A per-thread cache of the particle cells' hashed directions for the renderer's lookups
// (docs/bake.md "Stored directions"): the samples along a ray and their neighbour lookups
// revisit the same cells (8 per lookup between cell centres), so each cell's hash and
// trigonometry run about once. The values are the uncached ones bit for bit (a pure
// function of the cell).
#pragma once

#include <array>
#include <climits>
#include <cstdint>

#include "shaft/core/stored_directions.h"
#include "shaft/core/hash.h"

namespace shaft {

struct CellDirectionCache {
  static constexpr unsigned kSize = 4096;  // direct-mapped; 128 KiB
  // One cache line's half per entry. pack_coord leaves the top bit 0: kEmpty is no cell's key.
  static constexpr uint64_t kEmpty = ~uint64_t(0);
  struct alignas(32) Entry {
    uint64_t key = kEmpty;
    std::array<double, 3> value;
  };
  Entry entry[kSize];
  // Between cell centres, the voxels' own (interpolated) directions too: a lookup there
  // reads 8 cells, and neighbouring rays revisit the voxel. Empty: x = INT32_MIN, outside
  // any bake's index range (2^30).
  static constexpr unsigned kVoxels = 4096;  // direct-mapped; 96 KiB
  struct VoxelEntry {
    int32_t x = INT32_MIN, y = 0, z = 0;
    std::array<float, 3> value;
  };
  VoxelEntry voxel[kVoxels];
};

/// The direction of particle cell (i, j, k) (uniform or Fibonacci), uncached.
std::array<double, 3> hashed_cell_direction(const HashedDirections& h, int32_t i, int32_t j, int32_t k);

/// The cell's direction through `cache`: the hashes key on pack_coord(cell), so equal keys
/// are equal directions.
inline const std::array<double, 3>& cached_cell_direction(const HashedDirections& h, int32_t i, int32_t j, int32_t k,
                                                          CellDirectionCache& cache) {
  const uint64_t key = pack_coord(i, j, k);
  CellDirectionCache::Entry& e = cache.entry[mix64(key) & (CellDirectionCache::kSize - 1)];
  if (e.key != key) {
    e.value = hashed_cell_direction(h, i, j, k);
    e.key = key;
  }
  return e.value;
}

/// Between cell centres (uniform directions, unit ≠ voxel): HashedDirections::at through `cache`.
std::array<float, 3> hashed_between_cells(const HashedDirections& h, int32_t x, int32_t y, int32_t z,
                                          CellDirectionCache& cache);

/// HashedDirections::at(x, y, z) through `cache`: the same floats.
inline std::array<float, 3> hashed_direction_at(const HashedDirections& h, int32_t x, int32_t y, int32_t z,
                                                CellDirectionCache& cache) {
  if (h.model == HashedDirections::Model::kUniform && h.unit_voxels != 1.0) {
    const uint64_t k = mix64((uint64_t(uint32_t(x)) | (uint64_t(uint32_t(y)) << 32)) ^ mix64(uint64_t(uint32_t(z))));
    CellDirectionCache::VoxelEntry& e = cache.voxel[k & (CellDirectionCache::kVoxels - 1)];
    if (e.x != x || e.y != y || e.z != z) {
      e.value = hashed_between_cells(h, x, y, z, cache);
      e.x = x;
      e.y = y;
      e.z = z;
    }
    return e.value;
  }
  // particle_cell_of(i, 1.0) is i (floor(i + 0.5) of an integer).
  const bool voxel = h.unit_voxels == 1.0;
  const std::array<double, 3>& d =
      cached_cell_direction(h, voxel ? x : particle_cell_of(x, h.unit_voxels), voxel ? y : particle_cell_of(y, h.unit_voxels),
                            voxel ? z : particle_cell_of(z, h.unit_voxels), cache);
  return {float(d[0]), float(d[1]), float(d[2])};
}

}  // namespace shaft
