// How a bake stores the neighbour directions (docs/bake.md "Stored directions"): a Vec3f
// grid, nothing at all (hashed: the renderer recomputes each voxel's direction from the
// seed and the particle cell), or an octahedral 2×16-bit code in an Int32 grid.
#pragma once

#include <array>
#include <cstdint>

namespace shaft {

using Vec3d = std::array<double, 3>;

/// A unit vector uniform on the sphere, from the hash of (voxel, seed).
Vec3d direction_uniform(int32_t x, int32_t y, int32_t z, uint64_t seed);

/// Direction i of n spherical-Fibonacci points (equal-area, low discrepancy), i < n.
Vec3d fibonacci_point(uint32_t i, uint32_t n);

/// One of the n Fibonacci directions, picked by the hash of (voxel, seed).
Vec3d direction_fibonacci(int32_t x, int32_t y, int32_t z, uint32_t n, uint64_t seed);

/// The particle cell of voxel index i (docs/model.md "Units and spaces"): cells of
/// `unit_voxels` voxels centred on multiples of the unit; unit = voxel size gives cell i.
/// Wraps past ±2^31 cells (deterministically).
int32_t particle_cell_of(int i, double unit_voxels);

/// Voxel index i between the particle cells i0 and i0 + 1 with weight f on the second
/// (f = 0 when the voxel centre is on a cell centre, to rounding).
void particle_cell_axis(int i, double unit_voxels, int32_t& i0, double& f);

/// The directions of a still uniform or Fibonacci bake, recomputed per voxel: exactly the
/// float vector shaft-bake would store in the direction grid at that voxel (the same
/// arithmetic), for an active voxel. Recorded on the density grid as metadata
/// (io/direction_store.h).
struct HashedDirections {
  enum class Model { kUniform, kFibonacci };
  Model model = Model::kUniform;
  uint32_t count = 64;      ///< Fibonacci directions
  uint64_t seed = 0;
  double unit_voxels = 1;   ///< particle cell / voxel size of the file's grid

  std::array<float, 3> at(int32_t x, int32_t y, int32_t z) const;
};

/// Octahedral 2×16-bit direction codes (Cigolle et al. 2014, "A Survey of Efficient
/// Representations for Independent Unit Vectors"): u, v ∈ [−1, 1] of the octahedral map,
/// each rounded to one of 65535 levels (0 exact), packed as (qu << 16) | qv into an int32.
namespace octahedral {
/// The code of "no direction" (a zero vector): the grid's background and inactive voxels.
constexpr int32_t kNone = -1;
/// The metadata entry shaft:direction_store of an octahedral direction grid.
inline const char* store_name() { return "octahedral16"; }
/// The code of v (any length > 0; a zero or non-finite v gives kNone).
int32_t encode(float x, float y, float z);
/// The unit vector of a code (kNone: zero). The angular error of decode(encode(v)) against
/// v is below max_error_radians().
std::array<float, 3> decode(int32_t code);
/// The analytic bound: half a level (1/65534) on each of u and v is at most √2/65534 in
/// (u, v); the octahedral map moves p = (x, y, z) by at most √3 times that, and p/|p| turns
/// by at most |Δp|/|p| with |p| ≥ 1/√3: 3·√2/65534 rad (6.47e-5), plus 1e-6 of float rounding.
double max_error_radians();
}  // namespace octahedral

}  // namespace shaft
