// The medium's own shadow toward one light, precomputed: a light-space volume of optical
// depth τ (Dobashi et al. 2000's light map, in 3D). Its nodes lie on rays from the light
// (orthographic for a directional light, perspective or octahedral for point and spot
// lights), so τ accumulates along each column exactly as light travels: one pass over the
// nodes, no blur from resampling between slices. A lookup is one trilinear interpolation of
// τ, O(1) instead of a march toward the light. docs/physical.md measures it against marching.
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/render/lights.h"
#include "shaft/render/medium.h"

namespace shaft {

struct LightVolumeOptions {
  double cell = 1.0;             ///< world units: node spacing along the light (and across it, at the far side)
  double sigma_t = 1.0;          ///< extinction per unit d̄, 1/world unit
  bool trilinear = true;         ///< density lookup while integrating the columns
  double sample = 0;             ///< world units: spacing of a column's midpoint samples (0: half a voxel)
  double max_bytes = 512.0 * 1024 * 1024;  ///< the cell grows until the volume fits
};

/// The options a render's light volumes are built with: the cell from
/// `render.light_volume_cell` (voxels) and the density filter; sigma_t is the model's to set.
/// The integrator builds with them and render()'s memory check sizes with them.
LightVolumeOptions light_volume_options(const RenderParams& render, const MediumInfo& info);

/// The bytes the light volumes of `scene` over `medium` will hold: 0 unless the physical
/// model with render.transmittance=volume; one planned_bytes per non-ambient light.
double estimate_light_volume_memory(const Scene& scene, const Medium& medium);

class LightVolume {
 public:
  /// Integrates τ over the medium for `light` (in parallel, deterministic). Throws
  /// Cancelled through `progress`.
  LightVolume(const LightModel& light, const Medium& medium, const LightVolumeOptions& options, Progress& progress);

  /// The bytes the volume for `light` over `info`'s bounds will hold: the constructor's own
  /// sizing (map, extent, cell grown to fit max_bytes), without integrating anything. What
  /// render()'s memory check adds up before any light volume is built.
  static double planned_bytes(const LightModel& light, const Medium& medium, const LightVolumeOptions& options);
  /// The cell (world units) that volume will use: options.cell, or the cell grown to fit.
  static double planned_cell(const LightModel& light, const Medium& medium, const LightVolumeOptions& options);

  /// Optical depth from p to the light through the medium (0 outside the medium's shadow).
  double optical_depth(const dvec3& p) const;

  /// "light volume 212×198×140 perspective, cell 0.02 (1.0 voxel), 23 MiB, 0.12 s".
  std::string describe() const;
  /// Nodes stored: the whole lattice (dense), or the bricks' nodes (sparse).
  uint64_t nodes() const { return sparse_ ? uint64_t(tau_.size()) : uint64_t(na_) * nb_ * ns_; }
  /// The lattice is stored as bricks where active leaves project (the dense lattice over
  /// the bounds would not fit at the requested cell).
  bool sparse() const { return sparse_; }

 private:
  enum class Map { kOrtho, kPersp, kOct };
  LightVolume() = default;
  // The light frame, the map and the node lattice for `light` over the medium's bounds;
  // when the dense lattice does not fit at the requested cell, the bricks (sparse) where
  // the medium's leaves project, else a grown cell.
  void plan(const LightModel& light, const Medium& medium, const LightVolumeOptions& options);
  // The frame and map (the lattice's orientation) for `light` over info's bounds, and the
  // ranges of a, b and s they cover.
  void plan_frame(const LightModel& light, const MediumInfo& info, double& amin, double& amax, double& bmin,
                  double& bmax, double& smin, double& smax);
  // The lattice's origin, spacing and node counts at `cell`; returns the dense bytes.
  double plan_lattice(double cell, double amin, double amax, double bmin, double bmax, double smin, double smax);
  // The bricks holding every node whose column or cell can meet an active leaf, sorted
  // (bi, bj, bk); false when more than `max_bricks`.
  bool mark_bricks(const Medium& medium, size_t max_bricks, std::vector<uint64_t>& keys) const;
  // The sparse build: every brick's node columns, integrated as the dense build would.
  void build_sparse(const Medium& medium, const LightVolumeOptions& options, Progress& progress);
  // τ at lattice cell (ia, ib, is) with fractions (ta, tb, ts), from the bricks.
  double sparse_depth(int ia, int ib, int is, double ta, double tb, double ts) const;
  // Light-space box (a, b, s) of a world box; false when some corner has no coordinates.
  bool light_box(const dvec3& lo, const dvec3& hi, double r[6]) const;
  // Light-space coordinates (a, b, s) of p; false when p is outside every column.
  bool coords(const dvec3& p, double& a, double& b, double& s) const;
  // World point of column (a, b) at parameter s.
  dvec3 point(double a, double b, double s) const;

  Map map_ = Map::kOrtho;
  dvec3 origin_{0}, eu_{1, 0, 0}, ev_{0, 1, 0}, ew_{0, 0, 1};
  double a0_ = 0, b0_ = 0, s0_ = 0, da_ = 1, db_ = 1, ds_ = 1;
  int na_ = 0, nb_ = 0, ns_ = 0;
  double full_[3] = {0, 0, 0};  ///< the lattice's node counts, unclamped
  std::vector<float> tau_;  ///< dense: [(ia · nb + ib) · ns + is]; sparse: the bricks' nodes
  // Sparse: bricks of (kB + 1)³ nodes (kB cells and the next brick's first node on each
  // axis, so that a lookup reads one brick), per brick column (bi, bj) the sorted brick
  // indices bk along s with their offsets in tau_. τ holds constant between a column's
  // bricks (no active voxel there): a lookup past a brick reads that brick's last slice.
  static constexpr int kB = 8;
  struct BrickColumn {
    int bi = 0, bj = 0;
    std::vector<int> ks;
    std::vector<size_t> offset;
  };
  bool sparse_ = false;
  std::vector<BrickColumn> columns_;
  std::unordered_map<uint64_t, uint32_t> column_of_;  ///< (bi, bj) key → columns_ index
  std::vector<uint64_t> brick_keys_;                  ///< from plan() to the build
  double cell_ = 1, voxel_ = 1, seconds_ = 0;
};

}  // namespace shaft
