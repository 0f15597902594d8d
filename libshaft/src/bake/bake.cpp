#include "shaft/bake/bake.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shaft/bake/directions.h"
#include "shaft/bake/flow_map.h"
#include "shaft/bake/lognormal.h"
#include "shaft/bake/motion.h"
#include "shaft/io/direction_store.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"
#include "shaft/core/output_file.h"
#include "shaft/core/version.h"
#include "shaft/io/vdb_io.h"
#include "fields.h"

// The fields, the drivers and the particle lattice are fields.h, particle_lattice.h and
// drivers.cpp; this file plans a bake, runs it leaf by leaf and writes it.
namespace shaft {
namespace {

using bake_detail::CodeLeaf;
using bake_detail::Coord;
using bake_detail::DensityField;
using bake_detail::DirectionField;
using bake_detail::FloatLeaf;
using bake_detail::VecLeaf;
using bake_detail::kLeafDim;
using bake_detail::kLeafVoxels;
using bake_detail::local_coord;
using bake_detail::trace_leaf;
constexpr int64_t kMaxIndex = int64_t(1) << 30;  // keep clear of int32 overflow

// ---- the domain -------------------------------------------------------------------
}  // namespace

DomainShape domain_shape(const DomainSpec& d) {
  DomainShape s;
  switch (d.shape) {
    case DomainSpec::Shape::kBox:
      s.kind = DomainShape::Kind::kBox;
      break;
    case DomainSpec::Shape::kSphere:
      s.kind = DomainShape::Kind::kSphere;
      break;
    case DomainSpec::Shape::kCone:
      s.kind = DomainShape::Kind::kCone;
      break;
  }
  s.min = d.min;
  s.max = d.max;
  s.center = d.center;
  s.radius = d.radius;
  s.apex = d.apex;
  s.axis = d.axis;
  s.set_half_angle(d.half_angle_deg);
  s.length = d.length;
  s.margin = d.dilate_voxels * d.voxel_size;
  return s;
}

namespace {

// A voxel is covered when its centre (index · voxel_size, OpenVDB's cell-centred
// convention) lies in the domain.
class Coverage {
 public:
  explicit Coverage(const DomainSpec& d) : d_(d), shape_(domain_shape(d)) {
    tan_ = std::tan(d.half_angle_deg * M_PI / 180.0);
    margin_ = d.dilate_voxels * d.voxel_size;
  }

  // Signed distance-like measure: ≤ 0 inside (exact for box and sphere; for the cone, the
  // distance to the lateral surface, capped by the two end planes).
  double outside(double x, double y, double z) const { return shape_.outside(x, y, z); }

  /// The soft boundary's weight on d̄ at a point (docs/model.md "Edges only where the dust ends").
  double ramp(double x, double y, double z) const { return shape_.ramp(x, y, z, d_.falloff); }

  bool contains(double x, double y, double z) const { return outside(x, y, z) <= 0.0; }

  // World-space bounding box of the domain.
  void world_bounds(Vec3& lo, Vec3& hi) const { domain_world_bounds(d_, lo, hi); }

  // Volume of the domain (for the memory estimate), world units³.
  double volume() const {
    switch (d_.shape) {
      case DomainSpec::Shape::kBox:
        return (d_.max[0] - d_.min[0]) * (d_.max[1] - d_.min[1]) * (d_.max[2] - d_.min[2]);
      case DomainSpec::Shape::kSphere:
        return 4.0 / 3.0 * M_PI * d_.radius * d_.radius * d_.radius;
      case DomainSpec::Shape::kCone: {
        const double r = d_.length * tan_ + margin_;
        return M_PI * r * r * (d_.length + 2 * margin_) / 3.0;
      }
    }
    return 0.0;
  }

 private:
  DomainSpec d_;
  DomainShape shape_;
  double tan_, margin_;
};

struct IndexBounds {
  Coord lo, hi;  // inclusive
  uint64_t voxels() const {
    return uint64_t(hi.x() - lo.x() + 1) * uint64_t(hi.y() - lo.y() + 1) * uint64_t(hi.z() - lo.z() + 1);
  }
};

IndexBounds index_bounds(const Recipe& r, const Coverage& cov) {
  Vec3 lo, hi;
  cov.world_bounds(lo, hi);
  const double vs = r.domain.voxel_size;
  IndexBounds b;
  int64_t l[3], h[3];
  for (int i = 0; i < 3; ++i) {
    const double a = std::ceil(lo[i] / vs), c = std::floor(hi[i] / vs);
    if (!(std::fabs(a) < double(kMaxIndex)) || !(std::fabs(c) < double(kMaxIndex)))
      throw InputError(r.source + ": domain: at voxel_size " + std::to_string(vs) +
                       " the domain spans beyond OpenVDB's index range (|index| < 2^30); raise domain.voxel_size");
    l[i] = int64_t(a);
    h[i] = int64_t(c);
  }
  if (h[0] < l[0] || h[1] < l[1] || h[2] < l[2])
    throw InputError(r.source + ": domain: covers no voxel centre at voxel_size " + std::to_string(vs) +
                     "; lower domain.voxel_size or enlarge the domain");
  b.lo = Coord(int(l[0]), int(l[1]), int(l[2]));
  b.hi = Coord(int(h[0]), int(h[1]), int(h[2]));
  return b;
}

double bytes_per_leaf(const Recipe& r) {
  // Buffer plus masks, origin and node-table overhead (measured with memUsage: ~2.1 KiB
  // for a float leaf, ~6.2 KiB for a Vec3s leaf).
  double b = sizeof(float) * kLeafVoxels + 160;
  if (r.direction.model != DirectionSpec::Model::kNone) {
    const DirectionSpec::Store store = effective_direction_store(r);
    if (store == DirectionSpec::Store::kGrid) b += 3 * sizeof(float) * kLeafVoxels + 160;
    if (store == DirectionSpec::Store::kOctahedral) b += sizeof(int32_t) * kLeafVoxels + 160;
  }
  if (r.motion.enabled && r.motion.velocity) b += 3 * sizeof(float) * kLeafVoxels + 160;
  return b;
}

int floor_div(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// Leaf origins whose voxels may be covered, in a fixed (x, y, z) order.
std::vector<Coord> touched_leaves(const IndexBounds& b, const Coverage& cov, double vs) {
  std::vector<Coord> out;
  const int l0 = floor_div(b.lo.x(), kLeafDim), l1 = floor_div(b.lo.y(), kLeafDim), l2 = floor_div(b.lo.z(), kLeafDim);
  const int h0 = floor_div(b.hi.x(), kLeafDim), h1 = floor_div(b.hi.y(), kLeafDim), h2 = floor_div(b.hi.z(), kLeafDim);
  // Half the diagonal of a leaf, world units: a leaf whose centre is farther than this
  // outside the domain cannot hold a covered voxel centre.
  const double half_diag = 0.5 * std::sqrt(3.0) * (kLeafDim - 1) * vs;
  for (int i = l0; i <= h0; ++i)
    for (int j = l1; j <= h1; ++j)
      for (int k = l2; k <= h2; ++k) {
        const double cx = (i * kLeafDim + 3.5) * vs, cy = (j * kLeafDim + 3.5) * vs, cz = (k * kLeafDim + 3.5) * vs;
        if (cov.outside(cx, cy, cz) <= half_diag * 1.0001)
          out.emplace_back(i * kLeafDim, j * kLeafDim, k * kLeafDim);
      }
  return out;
}

struct LeafStats {
  uint64_t active = 0;
  double sum = 0;
  float lo = 1, hi = 0;
};

// Marks the covered voxels of one leaf; returns their count. The domains are convex, so a
// leaf whose eight corner voxels are covered is covered whole (the common case, no
// per-voxel test).
int cover_leaf(const Coverage& cov, const Coord& o, double vs, bool* covered) {
  bool corners = true;
  for (int c = 0; c < 8 && corners; ++c) {
    const int x = (c & 4) ? 7 : 0, y = (c & 2) ? 7 : 0, z = (c & 1) ? 7 : 0;
    corners = cov.contains((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs);
  }
  if (corners) {
    std::fill(covered, covered + kLeafVoxels, true);
    return kLeafVoxels;
  }
  int count = 0;
  for (int n = 0; n < kLeafVoxels; ++n) {
    int x, y, z;
    local_coord(n, x, y, z);
    covered[n] = cov.contains((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs);
    count += covered[n];
  }
  return count;
}

LeafStats leaf_stats(const float* v, const bool* covered, int count) {
  LeafStats s;
  s.active = uint64_t(count);
  for (int n = 0; n < kLeafVoxels; ++n) {
    if (!covered[n]) continue;
    s.sum += v[n];
    s.lo = std::min(s.lo, v[n]);
    s.hi = std::max(s.hi, v[n]);
  }
  return s;
}

template <typename LeafT>
void activate(LeafT& leaf, const bool* covered, int count) {
  if (count == kLeafVoxels) {
    leaf.setValuesOn();
    return;
  }
  for (int n = 0; n < kLeafVoxels; ++n)
    if (covered[n]) leaf.setActiveState(n, true);
}

// The octahedral codes of a leaf's directions (direction.store octahedral): the Vec3f
// values the grid store would hold, encoded; uncovered voxels hold "no direction".
std::unique_ptr<CodeLeaf> direction_codes(const DirectionField& direction, bool moving, const Coord& o, double vs,
                                          const Vec3d* at, const bool* covered, int count) {
  std::vector<openvdb::Vec3s> v(kLeafVoxels, openvdb::Vec3s(0.0f));
  if (moving) direction.fill_at(at, covered, v.data());
  else direction.fill(o, vs, covered, v.data());
  auto leaf = std::make_unique<CodeLeaf>(o, octahedral::kNone, false);
  int32_t* codes = leaf->buffer().data();
  for (int n = 0; n < kLeafVoxels; ++n)
    if (covered[n]) codes[n] = octahedral::encode(v[n][0], v[n][1], v[n][2]);
  activate(*leaf, covered, count);
  return leaf;
}

HashedDirections hashed_directions(const Recipe& r) {
  HashedDirections h;
  h.model = r.direction.model == DirectionSpec::Model::kUniform ? HashedDirections::Model::kUniform
                                                                : HashedDirections::Model::kFibonacci;
  h.count = r.direction.count;
  h.seed = r.seed;
  h.unit_voxels = r.domain.unit_voxels();
  return h;
}



}  // namespace

namespace {

// The estimate, and (unless the domain is refused as too large before enumerating) the
// leaf origins it was counted from, so that bake() enumerates them only once.
BakeEstimate plan_bake(const Recipe& recipe, std::vector<Coord>* origins) {
  const Coverage cov(recipe.domain);
  const IndexBounds b = index_bounds(recipe, cov);
  const double vs = recipe.domain.voxel_size;
  BakeEstimate e;
  // Before enumerating leaves, bound the work by the domain's volume: a domain whose
  // voxels alone would not fit in 2^40 bytes is refused without looking further.
  const double voxels_by_volume = cov.volume() / (vs * vs * vs);
  e.voxel_bound = uint64_t(std::min(double(b.voxels()), 1.8e19));
  e.bytes = std::min(voxels_by_volume, double(b.voxels())) * bytes_per_leaf(recipe) / kLeafVoxels;
  if (e.bytes > double(uint64_t(1) << 40)) {
    e.leaves = uint64_t(std::min(voxels_by_volume, double(b.voxels())) / kLeafVoxels);
    return e;
  }
  *origins = touched_leaves(b, cov, vs);
  e.leaves = origins->size();
  e.bytes = double(e.leaves) * bytes_per_leaf(recipe);
  e.voxel_bound = std::min<uint64_t>(e.voxel_bound, e.leaves * kLeafVoxels);
  return e;
}

}  // namespace

BakeEstimate estimate_bake(const Recipe& recipe) {
  std::vector<Coord> origins;
  return plan_bake(recipe, &origins);
}

BakedGrids bake(const Recipe& recipe, Progress& progress, double max_memory_bytes) {
  return bake_frame(recipe, recipe.motion.start_frame, progress, max_memory_bytes);
}

BakedGrids bake_frame(const Recipe& recipe, int64_t frame, Progress& progress, double max_memory_bytes) {
  BakeCarry carry;
  return bake_frame(recipe, frame, carry, progress, max_memory_bytes);
}

namespace {

// The automatic trace lattice: the largest power of two ≤ length_scale / 10 voxels (the
// curl's features are ~length_scale/4: at 20 voxels per length_scale, 2 voxels cost
// 0.2% of the motion in density error, 8 voxels several per cent; test_motion.cpp).
int trace_spacing(const MotionSpec& motion, double vs) {
  int spacing = int(motion.trace_spacing);
  if (spacing == 0) {
    spacing = 1;
    while (spacing < 8 && 2 * spacing * 10.0 * vs <= motion.length_scale) spacing *= 2;
  }
  return spacing;
}

// A turbulent frame's checkpoint, carried or built; nullptr for a still or uniform flow and
// before the first checkpoint (|t| < Δ: the frame traces to t = 0 directly, as before).
const FlowCheckpoints* checkpoint_for(const Recipe& recipe, const Flow& flow, double time, int64_t frame,
                                      const std::vector<Coord>& origins, int spacing, double grid_bytes,
                                      double max_memory_bytes, BakeCarry& carry) {
  if (!recipe.motion.enabled || flow.uniform() || std::fabs(time) < flow.checkpoint_seconds()) return nullptr;
  if (std::fabs(time) / flow.checkpoint_seconds() > 1e6)
    throw InputError(recipe.source + ": motion.checkpoint: frame " + std::to_string(frame) + " (t = " +
                     std::to_string(time) + " s) would need more than 10^6 checkpoints of " +
                     std::to_string(flow.checkpoint_seconds()) + " s; raise motion.checkpoint or leave it 0");
  if (!carry.checkpoints) {
    // Two maps of 3 doubles per node, a node every `spacing` voxels, ~30% for the margin.
    const double nodes = 1.3 * double(origins.size()) * std::pow(double(kLeafDim / spacing), 3);
    check_memory(grid_bytes + 2.0 * sizeof(Vec3d) * nodes, max_memory_bytes,
                 recipe.source + ": this bake (" + std::to_string(origins.size()) +
                     " leaf nodes and the flow's checkpoints)");
    try {
      carry.checkpoints = std::make_shared<FlowCheckpoints>(flow, origins, recipe.domain.voxel_size, spacing);
    } catch (const InputError& e) {
      throw InputError(recipe.source + ": " + e.what());
    }
  }
  carry.checkpoints->advance_to(carry.checkpoints->level_of(time));
  return carry.checkpoints.get();
}

}  // namespace

BakedGrids bake_frame(const Recipe& recipe, int64_t frame, BakeCarry& carry, Progress& progress,
                      double max_memory_bytes) {
  init_openvdb();
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<Coord> origins;
  const BakeEstimate est = plan_bake(recipe, &origins);
  check_memory(est.bytes * 1.1, max_memory_bytes, recipe.source + ": this bake (" + std::to_string(est.leaves) + " leaf nodes)");

  const Coverage cov(recipe.domain);
  const double vs = recipe.domain.voxel_size;
  // Past 2^40 bytes the plan skipped enumeration; an explicit --max-memory above that lets it run.
  if (origins.empty()) origins = touched_leaves(index_bounds(recipe, cov), cov, vs);
  const DensityField density(recipe);
  const DirectionSpec::Store store = effective_direction_store(recipe);
  const bool any_direction = recipe.direction.model != DirectionSpec::Model::kNone;
  const bool with_direction = any_direction && store == DirectionSpec::Store::kGrid;
  const bool with_codes = any_direction && store == DirectionSpec::Store::kOctahedral;
  const DirectionField direction(recipe);
  const MotionSpec& motion = recipe.motion;
  const Flow flow(motion, recipe.seed);
  const double time = motion.enabled ? motion.time_of(frame) : 0.0;
  const bool with_velocity = motion.enabled && motion.velocity;
  if (motion.enabled && !flow.uniform() && std::fabs(time) / flow.step_seconds() > 1e6)
    throw InputError(recipe.source + ": motion.step: frame " + std::to_string(frame) + " (t = " +
                     std::to_string(time) + " s) would take more than 10^6 back-trace steps of " +
                     std::to_string(flow.step_seconds()) + " s; raise motion.step or leave it 0 (automatic)");
  const int spacing = trace_spacing(motion, vs);
  const FlowCheckpoints* cp =
      checkpoint_for(recipe, flow, time, frame, origins, spacing, est.bytes * 1.1, max_memory_bytes, carry);

  std::vector<std::unique_ptr<FloatLeaf>> dleaves(origins.size());
  std::vector<std::unique_ptr<VecLeaf>> vleaves(with_direction ? origins.size() : 0);
  std::vector<std::unique_ptr<CodeLeaf>> cleaves(with_codes ? origins.size() : 0);
  std::vector<std::unique_ptr<VecLeaf>> uleaves(with_velocity ? origins.size() : 0);
  std::atomic<bool> bad_input{false};
  std::string bad_message;
  std::mutex bad_mutex;
  std::vector<LeafStats> stats(origins.size());
  std::atomic<bool> stop{false};

  progress.begin("baking", origins.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, origins.size(), 8), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t li = range.begin(); li != range.end(); ++li) {
      if (stop.load(std::memory_order_relaxed) || cancel_requested()) {
        stop = true;
        return;
      }
      const Coord& o = origins[li];
      bool covered[kLeafVoxels];
      const int count = cover_leaf(cov, o, vs, covered);
      if (count > 0) try {
        auto leaf = std::make_unique<FloatLeaf>(o, 0.0f, false);
        float* values = leaf->buffer().data();  // a fresh leaf: its buffer is in memory
        std::unique_ptr<Vec3d[]> at;
        if (motion.enabled) {
          at.reset(new Vec3d[kLeafVoxels]);
          trace_leaf(flow, cp, time, o, vs, spacing, covered, at.get());
          density.fill_at(at.get(), covered, values);
        } else {
          density.fill(o, vs, covered, values);
        }
        if (recipe.domain.falloff > 0)  // the soft boundary, at the voxel centre (the domain does not move)
          for (int n = 0; n < kLeafVoxels; ++n) {
            if (!covered[n]) continue;
            int x, y, z;
            local_coord(n, x, y, z);
            values[n] = float(double(values[n]) * cov.ramp((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs));
          }
        stats[li] = leaf_stats(values, covered, count);
        activate(*leaf, covered, count);
        dleaves[li] = std::move(leaf);
        if (with_direction) {
          auto vleaf = std::make_unique<VecLeaf>(o, openvdb::Vec3s(0.0f), false);
          if (motion.enabled) direction.fill_at(at.get(), covered, vleaf->buffer().data());
          else direction.fill(o, vs, covered, vleaf->buffer().data());
          activate(*vleaf, covered, count);
          vleaves[li] = std::move(vleaf);
        }
        if (with_codes) cleaves[li] = direction_codes(direction, motion.enabled, o, vs, at.get(), covered, count);
        if (with_velocity) {
          auto uleaf = std::make_unique<VecLeaf>(o, openvdb::Vec3s(0.0f), false);
          openvdb::Vec3s* v = uleaf->buffer().data();
          for (int n = 0; n < kLeafVoxels; ++n) {
            if (!covered[n]) continue;
            int x, y, z;
            local_coord(n, x, y, z);
            const Vec3d u = flow.velocity({(o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs}, time);
            v[n] = openvdb::Vec3s(float(u[0]), float(u[1]), float(u[2]));
          }
          activate(*uleaf, covered, count);
          uleaves[li] = std::move(uleaf);
        }
      } catch (const InputError& e) {
        std::lock_guard<std::mutex> lock(bad_mutex);
        if (!bad_input.exchange(true)) bad_message = e.what();
        stop = true;
        return;
      }
      progress.advance(1);
    }
  });
  progress.end();
  if (bad_input) throw InputError(recipe.source + ": frame " + std::to_string(frame) + ": " + bad_message);
  if (stop || cancel_requested()) throw Cancelled();

  // Serial insertion in a fixed order: the tree is the same for any thread count.
  BakedGrids out;
  out.density = openvdb::FloatGrid::create(0.0f);
  out.density->setTransform(openvdb::math::Transform::createLinearTransform(vs));
  out.density->setName(recipe.output.density_name);
  out.density->setGridClass(openvdb::GRID_FOG_VOLUME);
  if (with_direction) {
    out.direction = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    out.direction->setTransform(out.density->transform().copy());
    out.direction->setName(recipe.output.direction_name);
    out.direction->setGridClass(openvdb::GRID_UNKNOWN);
    out.direction->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
  }
  if (with_codes) {
    out.direction_octahedral = openvdb::Int32Grid::create(octahedral::kNone);
    out.direction_octahedral->setTransform(out.density->transform().copy());
    out.direction_octahedral->setName(recipe.output.direction_name);
    out.direction_octahedral->setGridClass(openvdb::GRID_UNKNOWN);
  }
  if (any_direction && store == DirectionSpec::Store::kHashed) out.hashed = hashed_directions(recipe);
  if (with_velocity) {
    out.velocity = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    out.velocity->setTransform(out.density->transform().copy());
    out.velocity->setName("velocity");
    out.velocity->setGridClass(openvdb::GRID_UNKNOWN);  // cell-centred, not staggered
    out.velocity->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
  }
  out.frame = frame;
  out.time = time;
  BakeStats& st = out.stats;
  double sum = 0;
  for (size_t li = 0; li < origins.size(); ++li) {
    if (!dleaves[li]) continue;
    out.density->tree().addLeaf(dleaves[li].release());
    if (with_direction) out.direction->tree().addLeaf(vleaves[li].release());
    if (with_codes) out.direction_octahedral->tree().addLeaf(cleaves[li].release());
    if (with_velocity) out.velocity->tree().addLeaf(uleaves[li].release());
    const LeafStats& s = stats[li];
    if (st.active_voxels == 0) {
      st.density_min = s.lo;
      st.density_max = s.hi;
    }
    st.active_voxels += s.active;
    st.leaves++;
    sum += s.sum;
    st.density_min = std::min<double>(st.density_min, s.lo);
    st.density_max = std::max<double>(st.density_max, s.hi);
  }
  if (st.active_voxels == 0)
    throw InputError(recipe.source + ": domain: covers no voxel centre at voxel_size " + std::to_string(vs));
  st.density_mean = sum / double(st.active_voxels);
  st.index_bounds = out.density->evalActiveVoxelBoundingBox();
  st.memory_bytes = double(out.density->memUsage()) + (out.direction ? double(out.direction->memUsage()) : 0.0) +
                    (out.direction_octahedral ? double(out.direction_octahedral->memUsage()) : 0.0);
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

namespace {

// Flattens the resolved recipe into "shaft:a.b.c" metadata entries.
void add_flat_metadata(openvdb::MetaMap& meta, const Json& j, const std::string& prefix) {
  if (j.is_object()) {
    for (const auto& item : j.items()) add_flat_metadata(meta, item.value(), prefix + "." + item.key());
    return;
  }
  const std::string key = "shaft:" + prefix.substr(1);
  if (j.is_boolean()) meta.insertMeta(key, openvdb::BoolMetadata(j.get<bool>()));
  else if (j.is_number_integer()) meta.insertMeta(key, openvdb::Int64Metadata(j.get<int64_t>()));
  else if (j.is_number()) meta.insertMeta(key, openvdb::DoubleMetadata(j.get<double>()));
  else if (j.is_string()) meta.insertMeta(key, openvdb::StringMetadata(j.get<std::string>()));
  else meta.insertMeta(key, openvdb::StringMetadata(j.dump()));
}

}  // namespace

void write_baked(const Recipe& recipe, const BakedGrids& grids, const std::string& path) {
  openvdb::MetaMap meta;
  const std::string creator = "shaft-bake " + version();
  meta.insertMeta("creator", openvdb::StringMetadata(creator));
  meta.insertMeta("shaft:tool_version", openvdb::StringMetadata(version()));
  meta.insertMeta("shaft:libraries", openvdb::StringMetadata(library_versions()));
  meta.insertMeta("shaft:recipe", openvdb::StringMetadata(recipe.resolved.dump()));
  meta.insertMeta("shaft:source", openvdb::StringMetadata(recipe.source));
  add_flat_metadata(meta, recipe.resolved, "");
  if (recipe.motion.enabled) {
    meta.insertMeta("shaft:frame", openvdb::Int64Metadata(grids.frame));
    meta.insertMeta("shaft:time", openvdb::DoubleMetadata(grids.time));
  }

  openvdb::GridPtrVec list;
  auto tag = [&](openvdb::GridBase& g) {
    g.insertMeta("creator", openvdb::StringMetadata(creator));
    g.insertMeta("shaft:seed", openvdb::Int64Metadata(int64_t(recipe.seed)));
    // The particle cell, world units (docs/model.md "Units and spaces"): shaft-render's default
    // model.unit. On the grids too, so that it survives copying a grid into another file.
    g.insertMeta("shaft:unit", openvdb::DoubleMetadata(recipe.domain.unit));
    // How the voxels sample the particle cells (docs/bake.md "The particle field"): the cells'
    // values interpolated trilinearly between their centres. Grids without the entry were
    // baked with the values constant per cell (the same grids wherever unit = voxel size).
    g.insertMeta("shaft:particle_field", openvdb::StringMetadata("trilinear"));
    // The soft boundary, for the renderer's constant I_o weight (docs/model.md "Edges only
    // where the dust ends"): the shape in the file's world units and the falloff.
    if (recipe.domain.falloff > 0)
      g.insertMeta("shaft:boundary", openvdb::StringMetadata(domain_shape(recipe.domain).to_json(recipe.domain.falloff).dump()));
    g.setSaveFloatAsHalf(recipe.output.half_float);
  };
  tag(*grids.density);
  list.push_back(grids.density);
  if (grids.direction) {
    tag(*grids.direction);
    list.push_back(grids.direction);
  }
  if (grids.hashed) write_hashed_directions(*grids.density, *grids.hashed);
  if (grids.direction_octahedral) {
    tag(*grids.direction_octahedral);
    grids.direction_octahedral->insertMeta("shaft:direction_store", openvdb::StringMetadata(octahedral::store_name()));
    list.push_back(grids.direction_octahedral);
  }
  if (grids.velocity) {
    tag(*grids.velocity);
    list.push_back(grids.velocity);
  }
  const VdbCompression c = recipe.output.compression == OutputSpec::Compression::kNone   ? VdbCompression::kNone
                           : recipe.output.compression == OutputSpec::Compression::kBlosc ? VdbCompression::kBlosc
                                                                                          : VdbCompression::kZip;
  write_vdb(path, list, meta, c);
}

}  // namespace shaft
