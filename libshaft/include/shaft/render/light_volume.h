// The medium's own shadow toward one light, precomputed: a light-space volume of optical
// depth τ (Dobashi et al. 2000's light map, in 3D). Its nodes lie on rays from the light
// (orthographic for a directional light, perspective or octahedral for point and spot
// lights), so τ accumulates along each column exactly as light travels: one pass over the
// nodes, no blur from resampling between slices. A lookup is one trilinear interpolation of
// τ, O(1) instead of a march toward the light. docs/physical.md measures it against marching.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/render/lights.h"
#include "shaft/render/medium.h"

namespace shaft {

struct LightVolumeOptions {
  double cell = 1.0;             ///< world units: node spacing along the light (and across it, at the far side)
  double sigma_t = 1.0;          ///< extinction per unit d̄, 1/world unit
  bool trilinear = true;         ///< density lookup while integrating the columns
  double max_bytes = 512.0 * 1024 * 1024;  ///< the cell grows until the volume fits
};

/// The options a render's light volumes are built with: the cell from
/// `render.light_volume_cell` (voxels) and the density filter; sigma_t is the model's to set.
/// The integrator builds with them and render()'s memory check sizes with them.
LightVolumeOptions light_volume_options(const RenderParams& render, const MediumInfo& info);

class LightVolume {
 public:
  /// Integrates τ over the medium for `light` (in parallel, deterministic). Throws
  /// Cancelled through `progress`.
  LightVolume(const LightModel& light, const Medium& medium, const LightVolumeOptions& options, Progress& progress);

  /// The bytes the volume for `light` over `info`'s bounds will hold: the constructor's own
  /// sizing (map, extent, cell grown to fit max_bytes), without integrating anything. What
  /// render()'s memory check adds up before any light volume is built.
  static double planned_bytes(const LightModel& light, const MediumInfo& info, const LightVolumeOptions& options);

  /// Optical depth from p to the light through the medium (0 outside the medium's shadow).
  double optical_depth(const dvec3& p) const;

  /// "light volume 212×198×140 perspective, cell 0.02 (1.0 voxel), 23 MiB, 0.12 s".
  std::string describe() const;
  uint64_t nodes() const { return uint64_t(na_) * nb_ * ns_; }

 private:
  enum class Map { kOrtho, kPersp, kOct };
  LightVolume() = default;
  // The light frame, the map and the node lattice for `light` over `info`'s bounds.
  void plan(const LightModel& light, const MediumInfo& info, const LightVolumeOptions& options);
  // Light-space coordinates (a, b, s) of p; false when p is outside every column.
  bool coords(const dvec3& p, double& a, double& b, double& s) const;
  // World point of column (a, b) at parameter s.
  dvec3 point(double a, double b, double s) const;

  Map map_ = Map::kOrtho;
  dvec3 origin_{0}, eu_{1, 0, 0}, ev_{0, 1, 0}, ew_{0, 0, 1};
  double a0_ = 0, b0_ = 0, s0_ = 0, da_ = 1, db_ = 1, ds_ = 1;
  int na_ = 0, nb_ = 0, ns_ = 0;
  std::vector<float> tau_;  ///< [(ia · nb + ib) · ns + is]
  double cell_ = 1, voxel_ = 1, seconds_ = 0;
};

}  // namespace shaft
