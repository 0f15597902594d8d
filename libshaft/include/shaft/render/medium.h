// The dust field: the density (d̄) and direction grids of a .vdb, their world bounds,
// lookups and the ray spans over active leaf nodes (a table of leaf cells walked by a DDA,
// or OpenVDB's VolumeRayIntersector). Loading: medium.cpp; tables: medium_tables.cpp;
// lookups: medium_sampler.cpp.
// This module samples the field only; what the medium does with light is integrator.h.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "shaft/render/scene.h"

namespace shaft {

/// What was loaded, for the tool's report and for checks.
struct MediumInfo {
  std::string path, density_grid, direction_grid;
  bool has_direction = false;      ///< directions were loaded (only when the model reads them)
  bool direction_in_file = false;  ///< the file holds a grid named direction_grid (loaded or not)
  /// How the loaded directions are held (docs/bake.md "Stored directions"): "grid" (Vec3f),
  /// "hashed" (recomputed per lookup from the density grid's metadata), "octahedral"
  /// (2×16-bit codes); empty when none was loaded.
  std::string direction_store;
  bool has_velocity = false;       ///< the velocity grid was loaded (an open shutter and one in the file)
  uint64_t active_voxels = 0;
  dvec3 world_min{0}, world_max{0};  ///< bounds of the active voxels (cell edges), world units
  double value_min = 0, value_max = 0;  ///< of the active density values (before clamping)
  uint64_t out_of_range = 0;         ///< active density voxels outside [0, 1] (clamped when sampled)
  double voxel_size = 1;             ///< world units (after the scene's volume.scale)
  /// The particle cell recorded by shaft-bake (grid or file metadata "shaft:unit" /
  /// "shaft:domain.unit"), in voxels: 0 when the file records none (then it is the voxel).
  double unit_voxels = 0;
  /// The grid records shaft:particle_field = "trilinear" (docs/bake.md "The particle field"):
  /// its values are a field trilinear between the centres of its particle cells.
  bool trilinear_field = false;
  /// The soft boundary shaft-bake recorded (grid metadata "shaft:boundary", docs/model.md
  /// "Edges only where the dust ends"): its width in world units (after volume.scale), 0
  /// when the grid records none.
  double boundary_falloff = 0;
  /// Bytes held once loaded (OpenVDB's memUsage of each tree, the tables' vectors).
  double density_bytes = 0, direction_bytes = 0, table_bytes = 0;
  /// A clipped load (render.load_clip, a LoadRegion): the density's leaf nodes whose buffers
  /// were read, of all, and what the region follows ("the view and the lights"); empty
  /// `clipped_to`: every leaf was read.
  uint64_t leaves_read = 0, leaves_total = 0;
  std::string clipped_to;
};

class LoadRegion;

/// A ray interval [t0, t1] in world units along a unit-direction ray.
struct Span {
  double t0, t1;
};

class Medium {
 public:
  /// Loads and checks the grids. `need_direction`: a missing direction grid is an error.
  /// Throws InputError naming the file and grid: missing, wrong type, non-linear transform,
  /// non-uniform voxels, density and direction transforms that differ, NaN/Inf values
  /// (active or background), no active voxels. Mirrored and rotated transforms are fine;
  /// d̄ outside [0, 1] is counted in info().out_of_range and clamped when sampled.
  /// `need_velocity` (an open shutter): the grid named velocity_grid is loaded when the file
  /// has one (then the samplers can move the dust, Sampler::set_time).
  /// `region` (render.load_clip): only the density's and the direction's leaf nodes it keeps
  /// get their buffers read; the others keep their topology (bounds, active voxels, spans
  /// and every structure fitted to them are those of the whole grid) and read as zero.
  /// The value range and the finiteness checks cover the leaves read.
  Medium(const VolumeDesc& desc, bool need_direction, bool need_velocity = false, const LoadRegion* region = nullptr);
  ~Medium();
  Medium(const Medium&) = delete;
  Medium& operator=(const Medium&) = delete;

  const MediumInfo& info() const { return info_; }
  /// This Medium's number in the process (1, 2, …; never reused): what a cache built from
  /// its voxels (RenderCache's light cache and light volumes) keys on.
  uint64_t serial() const { return serial_; }

  /// Calls f(lo, hi) with the world-space bounds of each of the density's leaf nodes (the
  /// cell edges of its 8³ voxels, active or not, through the grid's transform), in the
  /// tree's order. Every active voxel lies in one of them.
  void for_each_leaf_box(const std::function<void(const dvec3& lo, const dvec3& hi)>& f) const;

  /// Per-thread lookups (ValueAccessors are not thread-safe: one Sampler per thread).
  class Sampler {
   public:
    virtual ~Sampler() = default;
    /// Motion blur: from now on density(p) (and the direction and voxel of p) is looked up at
    /// p − v(p)·seconds, v the velocity grid's value at p's voxel (0 outside its active
    /// voxels: that dust stays), the Eulerian lookup of dust moved for `seconds`. 0 (the
    /// start): the frame's dust, bit for bit. No effect without a velocity grid.
    virtual void set_time(double seconds) = 0;
    /// d̄ at p, clamped to [0, max_value] (NaN → 0; max_value 1 unless the sampler was made
    /// with another). `active`: the voxel containing p is active.
    virtual float density(const dvec3& p, bool trilinear, bool& active) = 0;
    /// The stored unit direction of the voxel containing p, offset by `cell_offset`
    /// voxels (0 for the voxel itself); (0,0,0) where there is none.
    virtual dvec3 direction(const dvec3& p, const glm::ivec3& cell_offset) = 0;
    /// Index coordinate of the voxel containing p.
    virtual glm::ivec3 voxel(const dvec3& p) const = 0;
    /// The voxel containing p lies in a leaf node a clipped load did not read (its values
    /// read as zero; render.load_clip). False on a full load.
    virtual bool unread(const dvec3& p) = 0;
    /// Spans of the ray o + t·d (|d| = 1), t ∈ [tmin, tmax], over active leaf nodes
    /// (dilated by one voxel), merged and sorted. Cleared first.
    virtual void spans(const dvec3& o, const dvec3& d, double tmin, double tmax, std::vector<Span>& out) = 0;
    /// The particle cell containing p (docs/model.md "Units and spaces"): cells of `unit_voxels`
    /// voxels centred on multiples of the unit in the grid's index space, as shaft-bake
    /// places them (unit_voxels = 1: the voxel).
    virtual glm::ivec3 cell(const dvec3& p, double unit_voxels) const = 0;
    /// The stored direction of particle cell `c` (read at the voxel nearest the cell's
    /// centre); (0,0,0) where there is none.
    virtual dvec3 cell_direction(const glm::ivec3& c, double unit_voxels) = 0;
    /// The world position of the centre of voxel c.
    virtual dvec3 voxel_centre(const glm::ivec3& c) const = 0;
    /// The recorded soft boundary's weight at p, in [0, 1] (docs/model.md "Edges only where
    /// the dust ends"): the paper model's constant I_o is multiplied by it. 1 when the grid
    /// records no boundary.
    virtual double presence(const dvec3& p) const = 0;
  };
  /// `max_value`: the clamp of density(): 1 for d̄ (a fraction; the paper's model), FLT_MAX
  /// for the physical model, which reads any fog grid's density as it is.
  std::unique_ptr<Sampler> make_sampler(float max_value = 1.f) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  MediumInfo info_;
  uint64_t serial_ = 0;
};

/// Memory the grids of `desc` will take once loaded, from the file's grid descriptors
/// alone (no voxel is read): OpenVDB's "file_mem_bytes", else 2 × active voxels × value
/// size, else 4 × the file size. `need_velocity` (an open shutter, as Medium's): the
/// velocity grid counts too when the file has one. Throws InputError when the file cannot
/// be read.
double estimate_grid_memory(const VolumeDesc& desc, bool need_direction, bool need_velocity = false);

}  // namespace shaft
