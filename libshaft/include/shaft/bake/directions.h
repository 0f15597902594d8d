// Direction fields for the neighbour particle (paper Eq. 4, §6 and Future Work; docs/model.md).
// Each generator is a pure function of (voxel, seed): unit vectors, deterministic for any
// thread count.
#pragma once

#include <array>
#include <cstdint>

#include "shaft/bake/gabor.h"

namespace shaft {

using Vec3d = std::array<double, 3>;

/// A unit vector uniform on the sphere, from the hash of (voxel, seed).
Vec3d direction_uniform(int32_t x, int32_t y, int32_t z, uint64_t seed);

/// Direction i of n spherical-Fibonacci points (equal-area, low discrepancy), i < n.
Vec3d fibonacci_point(uint32_t i, uint32_t n);

/// One of the n Fibonacci directions, picked by the hash of (voxel, seed).
Vec3d direction_fibonacci(int32_t x, int32_t y, int32_t z, uint32_t n, uint64_t seed);

/// The normalised vector of three decorrelated Gabor noises (the paper's future-work
/// proposal). Where all three vanish (measure zero), falls back to direction_uniform.
class GaborDirections {
 public:
  explicit GaborDirections(const GaborParams& params);
  /// Direction at world position p for voxel (x, y, z) (the voxel only seeds the fallback).
  Vec3d at(double px, double py, double pz, int32_t x, int32_t y, int32_t z) const;

 private:
  GaborNoise nx_, ny_, nz_;
  uint64_t seed_;
};

}  // namespace shaft
