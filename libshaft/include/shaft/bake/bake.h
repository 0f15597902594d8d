// Recipe → grids: the particle-density field d̄ and the neighbour direction field, baked
// in parallel over leaf nodes (docs/model.md, "Grids written by shaft-bake").
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include <openvdb/openvdb.h>

#include "shaft/bake/recipe.h"
#include "shaft/io/direction_store.h"
#include "shaft/core/domain_shape.h"
#include "shaft/core/progress.h"

namespace shaft {

struct BakeStats {
  uint64_t active_voxels = 0;
  uint64_t leaves = 0;
  double density_min = 0, density_max = 0, density_mean = 0;
  openvdb::CoordBBox index_bounds;   ///< active voxels, index space
  double memory_bytes = 0;           ///< the grids' memory in use
  double seconds = 0;                ///< wall time of the bake (not the write)
};

struct BakedGrids {
  openvdb::FloatGrid::Ptr density;
  openvdb::Vec3SGrid::Ptr direction;  ///< direction.store grid; null otherwise or for model "none"
  openvdb::Int32Grid::Ptr direction_octahedral;  ///< direction.store octahedral: 2×16-bit codes
  std::optional<HashedDirections> hashed;       ///< direction.store hashed: recorded on the density grid
  openvdb::Vec3SGrid::Ptr velocity;   ///< motion.velocity: the flow at each voxel, world units/s
  int64_t frame = 1;                  ///< the frame baked (motion.start_frame for a still bake)
  double time = 0;                    ///< its time, seconds (0 for a still bake)
  BakeStats stats;
};

/// What a bake will allocate, computed before allocating anything.
struct BakeEstimate {
  uint64_t leaves = 0;        ///< leaf nodes (8³ voxels) that the domain touches
  uint64_t voxel_bound = 0;   ///< upper bound on active voxels
  double bytes = 0;           ///< memory the grids will take
};

/// Counts the leaves the domain touches. Throws InputError when the domain cannot be
/// represented (beyond OpenVDB's index range at this voxel size, or astronomically large).
BakeEstimate estimate_bake(const Recipe& recipe);

/// Bakes the recipe. Refuses (InputError) before allocating when the estimate exceeds
/// `max_memory_bytes` (≤ 0: the machine's available memory). Deterministic: identical
/// grids for any thread count. Reports progress per leaf; throws Cancelled on request.
/// The recipe's domain as a shape (world units; the cone dilated by its margin): what the
/// bake's coverage and soft boundary use, recorded on the grids as `shaft:boundary`.
DomainShape domain_shape(const DomainSpec& d);

BakedGrids bake(const Recipe& recipe, Progress& progress = null_progress(), double max_memory_bytes = 0);

/// Bakes one frame of a recipe with a `motion` section: the t = 0 field carried by the flow
/// to t = (frame − start_frame)/fps (docs/bake.md, "Motion"). A pure function of (recipe,
/// frame): frame N baked alone is bit-identical to frame N of a sequence. Without motion
/// every frame is the still bake. bake() is bake_frame(recipe, motion.start_frame).
BakedGrids bake_frame(const Recipe& recipe, int64_t frame, Progress& progress = null_progress(),
                      double max_memory_bytes = 0);

class FlowCheckpoints;

/// What a sequence carries from frame to frame: a turbulent flow's latest checkpoint
/// (flow_map.h). Empty at the start; bake_frame fills it and moves it forward.
struct BakeCarry {
  std::shared_ptr<FlowCheckpoints> checkpoints;
};

/// bake_frame through `carry`: a turbulent frame starts from the carried checkpoint when it
/// lies on the way (frames in increasing order), else builds its checkpoints from t = 0.
/// The grids are the same bit for bit either way; only the time differs.
BakedGrids bake_frame(const Recipe& recipe, int64_t frame, BakeCarry& carry, Progress& progress = null_progress(),
                      double max_memory_bytes = 0);

/// Writes the grids and the recipe's metadata (creator, shaft:* keys) to `path` through a
/// temporary file and a rename.
void write_baked(const Recipe& recipe, const BakedGrids& grids, const std::string& path);

/// What shaft-bake's options ask of a bake: one frame (motion.start_frame) or a sequence.
struct BakeJob {
  std::string output;          ///< the .vdb; with `frames`, a name with a run of '#'
  std::string frames;          ///< "" (one frame) or a frame list (core/frames.h)
  bool skip_existing = false;  ///< with `frames`: leave frames whose file exists
  std::string max_memory;      ///< "" (the machine's available memory) or a size ("4G")
  bool quiet = false;          ///< no frame lines, no summary
};

/// Bakes and writes every frame of the job, each through a temporary name and a rename (an
/// interrupted sequence leaves the finished frames and no partial one), reporting through
/// `progress` and `messages` (a frame line per frame of a sequence; the summary of a single
/// file). Every frame is checked before the first is baked: a bad list writes nothing.
void bake_job(const Recipe& recipe, const BakeJob& job, Progress& progress, const MessageSink& messages);

}  // namespace shaft
