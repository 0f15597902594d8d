// Checkpointed flow maps (docs/bake.md, "Motion: a flat cost per frame"): a turbulent frame
// traces back only to the last checkpoint T_k = k·Δ and looks up there where that air was
// at t = 0. Checkpoint k is built from checkpoint k−1 by tracing each node back over one
// interval and interpolating k−1's map (composition), so a sequence pays one interval of
// tracing per checkpoint, not t per frame. Every value is a pure function of (flow, Δ,
// lattice, node, k): a frame baked alone, which builds checkpoints 1..k itself, equals the
// same frame of a sequence bit for bit.
#pragma once

#include <cstdint>
#include <vector>

#include <openvdb/openvdb.h>

#include "shaft/bake/motion.h"

namespace shaft {

class FlowCheckpoints {
 public:
  /// The maps live on nodes every `spacing` voxels (index space, voxel size `vs`): the
  /// nodes of the leaves at `leaves`, dilated by how far a frame's point travels back to its
  /// checkpoint. `flow` must not be uniform.
  FlowCheckpoints(const Flow& flow, const std::vector<openvdb::Coord>& leaves, double vs, int spacing);

  /// The checkpoint a frame at time t traces back to: the k ≥ 0 with k·Δ ≤ |t| < (k+1)·Δ
  /// (0: none, the frame traces to t = 0 directly), signed as t.
  int64_t level_of(double t) const;
  /// Makes checkpoint k current: from the current one when it lies on the way (same sign,
  /// not past k), else from t = 0. Throws Cancelled on request.
  void advance_to(int64_t k);
  /// Where the air at world point p at time t was at t = 0, through the current checkpoint
  /// (which must be level_of(t)). Checkpoint 0 is Flow::trace_back itself.
  Vec3d origin(const Vec3d& p, double t) const;

  int64_t level() const { return level_; }
  double interval() const { return delta_; }
  size_t nodes() const { return cur_.size(); }
  /// Memory of the two maps held while advancing.
  double bytes() const { return 2.0 * double(cur_.size()) * sizeof(Vec3d); }
  /// Nodes whose back-step left the lattice and were traced to t = 0 directly (last advance).
  uint64_t direct_nodes() const { return direct_; }

 private:
  double time_of(int64_t k) const { return double(k) * delta_; }
  const Vec3d* find(int64_t x, int64_t y, int64_t z) const;
  bool interpolate(const Vec3d& q, Vec3d& origin) const;  // through the current map
  void step_level(int64_t k);

  Flow flow_;
  double delta_;
  double h_;                          // node spacing, world units
  openvdb::Coord lo_, dims_;          // the nodes' bounding box (node coordinates) and its size
  std::vector<int32_t> block_of_;     // dense index over the box; −1: not a node of the lattice
  std::vector<openvdb::Coord> blocks_;  // the nodes' coordinates, in the box's (x, y, z) order
  std::vector<Vec3d> cur_, next_;     // displacement origin − node of checkpoint level_
  int64_t level_ = 0;
  uint64_t direct_ = 0;
};

}  // namespace shaft
