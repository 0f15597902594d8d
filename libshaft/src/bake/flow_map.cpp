// Checkpointed flow maps (docs/bake.md, "Motion: a flat cost per frame").
#include "shaft/bake/flow_map.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"

namespace shaft {
namespace {

constexpr int kBlock = 1;  // nodes per block edge (1: the lattice is exactly the nodes marked)
constexpr int kBlockNodes = kBlock * kBlock * kBlock;

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

}  // namespace

FlowCheckpoints::FlowCheckpoints(const Flow& flow, const std::vector<openvdb::Coord>& leaves, double vs, int spacing)
    : flow_(flow), delta_(flow.checkpoint_seconds()), h_(vs * spacing) {
  // A frame's lattice point p is at p − drift·τ + (turbulent displacement) at its
  // checkpoint, τ < Δ: the lattice reaches that far upstream of the leaves, and 4 RMS
  // turbulent speeds each way, at most 64 nodes (a stencil's far node has weight 0 when the
  // point is on the last node plane). A point beyond it is traced to t = 0 directly: exact,
  // only slower.
  int64_t lo_margin[3], hi_margin[3];
  auto nodes = [&](double distance) { return int64_t(std::min(64.0, std::ceil(distance / h_))); };
  for (int i = 0; i < 3; ++i) {
    const double turb = 4.0 * flow.spec().turbulence * delta_;
    lo_margin[i] = nodes(std::max(0.0, flow.drift()[i]) * delta_ + turb);
    hi_margin[i] = nodes(std::max(0.0, -flow.drift()[i]) * delta_ + turb);
  }
  const int64_t per_leaf = 8 / spacing;  // a leaf spans nodes o/s .. o/s + 8/s
  int64_t lo[3] = {INT64_MAX, INT64_MAX, INT64_MAX}, hi[3] = {INT64_MIN, INT64_MIN, INT64_MIN};
  for (const auto& o : leaves)
    for (int i = 0; i < 3; ++i) {
      lo[i] = std::min<int64_t>(lo[i], floor_div(o[i] / spacing - lo_margin[i], kBlock));
      hi[i] = std::max<int64_t>(hi[i], floor_div(o[i] / spacing + per_leaf + hi_margin[i], kBlock));
    }
  const double cells = double(hi[0] - lo[0] + 1) * double(hi[1] - lo[1] + 1) * double(hi[2] - lo[2] + 1);
  if (leaves.empty() || !(cells < 2e8))
    throw InputError("motion.checkpoint: the flow-map lattice's box would hold " + std::to_string(cells) +
                     " nodes (at most 2e8); raise motion.trace_spacing or domain.voxel_size");
  lo_ = openvdb::Coord(int(lo[0]), int(lo[1]), int(lo[2]));
  dims_ = openvdb::Coord(int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1), int(hi[2] - lo[2] + 1));
  block_of_.assign(size_t(cells), -1);
  auto cell = [&](int64_t x, int64_t y, int64_t z) {
    return size_t(((x - lo[0]) * dims_[1] + (y - lo[1])) * dims_[2] + (z - lo[2]));
  };
  for (const auto& o : leaves) {
    int64_t a[3], b[3];
    for (int i = 0; i < 3; ++i) {
      a[i] = floor_div(o[i] / spacing - lo_margin[i], kBlock);
      b[i] = floor_div(o[i] / spacing + per_leaf + hi_margin[i], kBlock);
    }
    for (int64_t x = a[0]; x <= b[0]; ++x)
      for (int64_t y = a[1]; y <= b[1]; ++y)
        for (int64_t z = a[2]; z <= b[2]; ++z) block_of_[cell(x, y, z)] = 0;
  }
  // Number the blocks in the box's (x, y, z) order: the layout is a function of the leaves.
  for (int64_t x = lo[0]; x <= hi[0]; ++x)
    for (int64_t y = lo[1]; y <= hi[1]; ++y)
      for (int64_t z = lo[2]; z <= hi[2]; ++z) {
        int32_t& b = block_of_[cell(x, y, z)];
        if (b < 0) continue;
        b = int32_t(blocks_.size());
        blocks_.emplace_back(int(x), int(y), int(z));
      }
  cur_.assign(blocks_.size() * kBlockNodes, Vec3d{0, 0, 0});
}

int64_t FlowCheckpoints::level_of(double t) const {
  const double k = std::floor(std::fabs(t) / delta_);
  return t < 0 ? -int64_t(k) : int64_t(k);
}

const Vec3d* FlowCheckpoints::find(int64_t x, int64_t y, int64_t z) const {
  const int64_t bx = floor_div(x, kBlock) - lo_.x(), by = floor_div(y, kBlock) - lo_.y(),
                bz = floor_div(z, kBlock) - lo_.z();
  if (bx < 0 || by < 0 || bz < 0 || bx >= dims_.x() || by >= dims_.y() || bz >= dims_.z()) return nullptr;
  const int32_t b = block_of_[size_t((bx * dims_.y() + by) * dims_.z() + bz)];
  if (b < 0) return nullptr;
  const int64_t lx = x - floor_div(x, kBlock) * kBlock, ly = y - floor_div(y, kBlock) * kBlock,
                lz = z - floor_div(z, kBlock) * kBlock;
  return &cur_[size_t(b) * kBlockNodes + size_t((lx * kBlock + ly) * kBlock + lz)];
}

// origin = q + the trilinear interpolation of the current map's displacement at q; false when a
// node of the stencil (with a non-zero weight) is off the lattice.
bool FlowCheckpoints::interpolate(const Vec3d& q, Vec3d& origin) const {
  double u[3], f[3];
  int64_t i[3];
  for (int j = 0; j < 3; ++j) {
    u[j] = q[j] / h_;
    if (!(std::fabs(u[j]) < 1e15)) return false;
    const double fl = std::floor(u[j]);
    i[j] = int64_t(fl);
    f[j] = u[j] - fl;
  }
  Vec3d d{0, 0, 0};
  for (int c = 0; c < 8; ++c) {
    const int da = (c >> 2) & 1, db = (c >> 1) & 1, dc = c & 1;
    const double w = (da ? f[0] : 1 - f[0]) * (db ? f[1] : 1 - f[1]) * (dc ? f[2] : 1 - f[2]);
    if (w == 0.0) continue;
    const Vec3d* v = find(i[0] + da, i[1] + db, i[2] + dc);
    if (!v) return false;
    for (int j = 0; j < 3; ++j) d[j] += w * (*v)[j];
  }
  origin = {q[0] + d[0], q[1] + d[1], q[2] + d[2]};
  return true;
}

// Checkpoint k from checkpoint k ∓ 1 (the current one): each node traced back over one
// interval, then k ∓ 1's map interpolated there (or, off the lattice, traced to t = 0).
void FlowCheckpoints::step_level(int64_t k) {
  const int64_t prev = k > 0 ? k - 1 : k + 1;
  const double tk = time_of(k), tp = time_of(prev);
  next_.resize(cur_.size());
  std::atomic<uint64_t> direct{0};
  tbb::parallel_for(tbb::blocked_range<size_t>(0, blocks_.size(), 256), [&](const tbb::blocked_range<size_t>& r) {
    uint64_t here = 0;
    for (size_t b = r.begin(); b != r.end(); ++b) {
      const openvdb::Coord& bc = blocks_[b];
      for (int n = 0; n < kBlockNodes; ++n) {
        const int64_t x = int64_t(bc.x()) * kBlock + n / (kBlock * kBlock), y = int64_t(bc.y()) * kBlock + (n / kBlock) % kBlock,
                      z = int64_t(bc.z()) * kBlock + n % kBlock;
        const Vec3d p{double(x) * h_, double(y) * h_, double(z) * h_};
        const Vec3d q = flow_.trace(p, tk, tp);
        Vec3d o = q;
        if (prev != 0 && !interpolate(q, o)) {
          o = flow_.trace_back(q, tp);
          ++here;
        }
        next_[b * kBlockNodes + size_t(n)] = {o[0] - p[0], o[1] - p[1], o[2] - p[2]};
      }
    }
    direct += here;
  });
  cur_.swap(next_);
  level_ = k;
  direct_ = direct;
}

void FlowCheckpoints::advance_to(int64_t k) {
  if (k == level_) return;
  if (k == 0) {
    level_ = 0;
    return;
  }
  if (level_ != 0 && ((k > 0) != (level_ > 0) || std::llabs(k) < std::llabs(level_))) level_ = 0;
  const int64_t dir = k > 0 ? 1 : -1;
  while (level_ != k) {
    if (cancel_requested()) throw Cancelled();
    step_level(level_ + dir);
  }
}

Vec3d FlowCheckpoints::origin(const Vec3d& p, double t) const {
  if (level_ == 0) return flow_.trace_back(p, t);
  const double tk = time_of(level_);
  const Vec3d q = t == tk ? p : flow_.trace(p, t, tk);
  Vec3d o;
  if (interpolate(q, o)) return o;
  return flow_.trace_back(q, tk);
}

}  // namespace shaft
