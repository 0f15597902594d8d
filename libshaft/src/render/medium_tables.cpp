// The medium's tables: its density and direction leaves in dense tables over their leaf
// cells, the span flags of its dilated active topology, and the DDA that walks them.
#include <algorithm>
#include <cmath>
#include <limits>

#include "medium_impl.h"

namespace shaft::medium_detail {
namespace {

// The box of the density's leaf cells (leaf coordinates, origin / 8) with one cell of
// margin (the stencils and dilation at the leaves' edges reach the cells next to them):
// its first cell, its size per axis and its cell count; false without leaves or when it
// would hold more than max_cells.
bool leaf_box(const openvdb::FloatTree& tree, size_t max_cells, openvdb::Coord& lo, int dim[3], size_t& cells) {
  if (tree.leafCount() == 0) return false;
  lo = openvdb::Coord::max();
  openvdb::Coord hi = openvdb::Coord::min();
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = it->origin() >> 3;
    lo.minComponent(c);
    hi.maxComponent(c);
  }
  lo = lo.offsetBy(-1);
  hi = hi.offsetBy(1);
  cells = 1;
  for (int i = 0; i < 3; ++i) {
    const int64_t n = int64_t(hi[i]) - lo[i] + 1;
    if (n <= 0 || n > int64_t(max_cells)) return false;
    cells *= size_t(n);
    if (cells > max_cells) return false;
    dim[i] = int(n);
  }
  return true;
}

// Cell (x, y, z) of a table over a box of leaf cells, x slowest.
size_t cell_index(const int dim[3], size_t x, size_t y, size_t z) { return (x * dim[1] + y) * dim[2] + z; }

// Calls f(index, origin) on every cell of the table at `lo` (leaf coordinates) not marked in
// `has_leaf`, whose voxel origin lies in the index range: the cells a tile or the background
// covers. Margin cells past the range keep the table's default.
template <class HasLeaf, class F>
void for_each_leafless_cell(const openvdb::Coord& lo, const int dim[3], HasLeaf&& has_leaf, F&& f) {
  for (int x = 0; x < dim[0]; ++x)
    for (int y = 0; y < dim[1]; ++y)
      for (int z = 0; z < dim[2]; ++z) {
        const size_t i = cell_index(dim, size_t(x), size_t(y), size_t(z));
        if (has_leaf(i)) continue;
        const int64_t o[3] = {8 * (int64_t(lo.x()) + x), 8 * (int64_t(lo.y()) + y), 8 * (int64_t(lo.z()) + z)};
        bool inside = true;
        for (int64_t v : o) inside = inside && v >= std::numeric_limits<int32_t>::min() && v <= std::numeric_limits<int32_t>::max();
        if (inside) f(i, openvdb::Coord(int32_t(o[0]), int32_t(o[1]), int32_t(o[2])));
      }
}

}  // namespace

void build_leaf_table(Medium::Impl& impl) {
  const auto& tree = impl.density->tree();
  openvdb::Coord lo;
  int dim[3];
  size_t cells = 0;
  if (!leaf_box(tree, Medium::Impl::kMaxLeafTable, lo, dim, cells)) return;
  std::vector<Medium::Impl::LeafEntry> table(cells, {nullptr, nullptr});
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    table[cell_index(dim, size_t(c.x()), size_t(c.y()), size_t(c.z()))] = {&*it, leaf_values(*it)};
  }
  // A cell without a leaf lies in one tile (or the background): one value, one state
  // (margin cells past the index range: 0, off).
  auto acc = impl.density->getConstAccessor();
  for_each_leafless_cell(lo, dim, [&](size_t i) { return table[i].leaf != nullptr; },
                         [&](size_t i, const openvdb::Coord& o) { table[i].tile_on = acc.probeValue(o, table[i].tile); });
  impl.leaf_table = std::move(table);
  impl.leaf_lo = lo;
  for (int i = 0; i < 3; ++i) impl.leaf_dim[i] = dim[i];
}

void build_direction_table(Medium::Impl& impl) {
  if (!impl.direction || impl.leaf_table.empty()) return;
  const int* dim = impl.leaf_dim;
  const openvdb::Coord lo = impl.leaf_lo;
  const auto& tree = impl.direction->tree();
  // Every cell starts as the background; its leaf (a loaded buffer, never null) or its tile
  // replaces that.
  std::vector<Medium::Impl::DirectionEntry> table(impl.leaf_table.size(), {nullptr, tree.background()});
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    if (unsigned(c.x()) >= unsigned(dim[0]) || unsigned(c.y()) >= unsigned(dim[1]) || unsigned(c.z()) >= unsigned(dim[2]))
      continue;
    table[cell_index(dim, size_t(c.x()), size_t(c.y()), size_t(c.z()))].values = leaf_values(*it);
  }
  auto acc = impl.direction->getConstAccessor();
  for_each_leafless_cell(lo, dim, [&](size_t i) { return table[i].values != nullptr; },
                         [&](size_t i, const openvdb::Coord& o) { table[i].tile = acc.getValue(o); });
  impl.direction_table = std::move(table);
}

bool build_span_table(Medium::Impl& impl) {
  // Every leaf node of the density's tree marks its cell (as the topology union of the
  // intersector's mask does), and the cells of the 26-neighbour dilation of its active
  // voxels: the neighbour cell at offset δ is reached iff an active voxel lies on the leaf's
  // face, edge or corner toward δ. A voxel's bit in the value mask is x·64 + y·8 + z, so word
  // x holds the (y, z) plane x of the leaf.
  const auto& tree = impl.density->tree();
  openvdb::Coord lo;
  int dim[3];
  size_t cells = 0;
  if (!leaf_box(tree, 8 * Medium::Impl::kMaxLeafTable, lo, dim, cells)) return false;  // 16 MiB of flags
  impl.span_table.assign(cells, 0);
  for (int i = 0; i < 3; ++i) impl.span_dim[i] = dim[i];
  impl.span_lo = lo;
  constexpr uint64_t kAll = ~uint64_t(0), kY0 = 0xFFull, kY7 = 0xFFull << 56, kZ0 = 0x0101010101010101ull,
                     kZ7 = 0x8080808080808080ull;
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    const auto& mask = it->getValueMask();
    uint64_t any = 0;
    for (openvdb::Index n = 0; n < 8; ++n) any |= mask.template getWord<uint64_t>(n);
    const uint64_t wx[3] = {mask.template getWord<uint64_t>(0), any, mask.template getWord<uint64_t>(7)};
    const uint64_t my[3] = {kY0, kAll, kY7}, mz[3] = {kZ0, kAll, kZ7};
    for (int dx = 0; dx < 3; ++dx)
      for (int dy = 0; dy < 3; ++dy)
        for (int dz = 0; dz < 3; ++dz) {
          const bool self = dx == 1 && dy == 1 && dz == 1;
          if (!self && !(wx[dx] & my[dy] & mz[dz])) continue;
          impl.span_table[cell_index(dim, size_t(c.x() + dx - 1), size_t(c.y() + dy - 1), size_t(c.z() + dz - 1))] = 1;
        }
  }
  return true;
}

// Sampler::spans() over the span table: a 3D DDA (Amanatides & Woo 1987) through the cells of
// 8³ voxels, [8·c, 8·c + 8) per axis in continuous index space like the intersector's
// leaf boxes, in world t directly (x(t) = inv(o) + t·inv₃ₓ₃(d) is the world ray in index
// space). Consecutive marked cells make one span. The ends agree with the intersector's
// up to rounding, which moves no sample: an active sample lies inside a marked cell.
void table_spans(const SpanTable& table, const openvdb::Mat4d& inv_, double voxel_size_, const dvec3& o,
               const dvec3& d, double tmin, double tmax, std::vector<Span>& out) {
const uint8_t* span_table_ = table.flags;
const int* span_dim_ = table.dim;
const int* span_lo_ = table.lo;
  const openvdb::Vec3d e = inv_.transform(openvdb::Vec3d(o.x, o.y, o.z));
  const openvdb::Vec3d v = inv_.transform3x3(openvdb::Vec3d(d.x, d.y, d.z));
  // Clip [tmin, tmax] to the table's box (slabs).
  double t0 = tmin, t1 = tmax;
  for (int i = 0; i < 3; ++i) {
    const double lo = 8.0 * span_lo_[i], hi = 8.0 * (double(span_lo_[i]) + span_dim_[i]);
    if (v[i] == 0.0) {
      if (!(e[i] >= lo && e[i] < hi)) return;
      continue;
    }
    double a = (lo - e[i]) / v[i], b = (hi - e[i]) / v[i];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  if (!(t1 > t0)) return;
  // The cell just after the clipped start (a start on a face belongs to the cell ahead),
  // then one face crossing at a time.
  int c[3], step[3];
  double t_next[3], t_delta[3];
  const double tm = t0 + 1e-9 * std::min(t1 - t0, 8.0 * voxel_size_);
  for (int i = 0; i < 3; ++i) {
    const double x = e[i] + tm * v[i];
    c[i] = std::clamp(int(std::floor(x / 8.0)) - span_lo_[i], 0, span_dim_[i] - 1);
    if (v[i] > 0) {
      step[i] = 1;
      t_delta[i] = 8.0 / v[i];
      t_next[i] = (8.0 * (double(span_lo_[i]) + c[i] + 1) - e[i]) / v[i];
    } else if (v[i] < 0) {
      step[i] = -1;
      t_delta[i] = -8.0 / v[i];
      t_next[i] = (8.0 * (double(span_lo_[i]) + c[i]) - e[i]) / v[i];
    } else {
      step[i] = 0;
      t_delta[i] = t_next[i] = std::numeric_limits<double>::infinity();
    }
  }
  const double merge = 1e-9 * voxel_size_;
  double t = t0;
  while (t < t1) {
    const int k = t_next[0] < t_next[1] ? (t_next[0] < t_next[2] ? 0 : 2) : (t_next[1] < t_next[2] ? 1 : 2);
    const double t_exit = std::min(t1, t_next[k]);
    if (t_exit > t && span_table_[(size_t(c[0]) * span_dim_[1] + size_t(c[1])) * span_dim_[2] + size_t(c[2])]) {
      if (!out.empty() && t <= out.back().t1 + merge) out.back().t1 = std::max(out.back().t1, t_exit);
      else out.push_back({t, t_exit});
    }
    t = std::max(t, t_exit);
    c[k] += step[k];
    if (c[k] < 0 || c[k] >= span_dim_[k]) break;
    t_next[k] += t_delta[k];
  }
}

}  // namespace shaft::medium_detail
