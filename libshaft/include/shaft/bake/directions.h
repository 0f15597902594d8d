// Direction fields for the neighbour particle (paper Eq. 4, §6 and Future Work; docs/model.md).
// Each generator is a pure function of (voxel, seed): unit vectors, deterministic for any
// thread count.
#pragma once

#include <array>
#include <cstdint>

#include "shaft/bake/gabor.h"
#include "shaft/core/stored_directions.h"

namespace shaft {

// direction_uniform, fibonacci_point and direction_fibonacci live in core (the renderer
// recomputes hashed directions with them): shaft/core/stored_directions.h.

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
