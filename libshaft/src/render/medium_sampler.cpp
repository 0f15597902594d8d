// The medium's per-thread lookups: density (nearest or trilinear, bit-identical to OpenVDB's
// BoxSampler), directions, cells and ray spans, through the tables where they exist.
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "medium_impl.h"
#include "shaft/core/hashed_cache.h"

namespace shaft {
namespace {

using medium_detail::SpanTable;
using medium_detail::table_spans;

class VdbSampler final : public Medium::Sampler {
  using Leaf = openvdb::FloatTree::LeafNodeType;

 public:
  VdbSampler(const Medium::Impl& m, float max_value)
      : VdbSampler(*m.density, m.direction.get(), m.intersector.get(), m.voxel_size, max_value) {
    if (!m.leaf_table.empty()) {
      table_ = m.leaf_table.data();
      if (!m.direction_table.empty()) direction_table_ = m.direction_table.data();
      table_lo_ = m.leaf_lo;
      for (int i = 0; i < 3; ++i) table_dim_[i] = unsigned(m.leaf_dim[i]);
    }
    if (!m.span_table.empty()) {
      span_table_.flags = m.span_table.data();
      for (int i = 0; i < 3; ++i) span_table_.dim[i] = m.span_dim[i], span_table_.lo[i] = m.span_lo[i];
    }
    if (m.hashed) {
      hashed_ = &*m.hashed;
      cell_cache_ = std::make_unique<CellDirectionCache>();
    }
    if (m.direction_codes) codes_ = std::make_unique<medium_detail::InnerAccessor<openvdb::Int32Tree>>(m.direction_codes->tree());
    has_direction_ = has_direction_ || hashed_ || codes_;
    if (m.hashed || m.direction_codes) dinv_ = inv_;  // one transform (checked on load)
    if (m.velocity) {
      velocity_ = std::make_unique<openvdb::Vec3SGrid::ConstAccessor>(m.velocity->getConstAccessor());
      uinv_ = m.velocity->transform().baseMap()->getAffineMap()->getMat4().inverse();
    }
    if (m.boundary) {
      boundary_ = &*m.boundary;
      boundary_falloff_ = m.boundary_falloff;
      file_voxel_ = m.file_voxel;
    }
  }
  VdbSampler(const openvdb::FloatGrid& density, const openvdb::Vec3SGrid* direction, const Intersector* master,
             double voxel_size, float max_value)
      : max_value_(max_value),
        density_(density),
        dacc_(density.tree()),
        direction_(direction),
        voxel_size_(voxel_size) {
    if (master) inter_.emplace(*master);
    if (direction_) vacc_ = std::make_unique<medium_detail::InnerAccessor<openvdb::Vec3STree>>(direction_->tree());
    has_direction_ = direction_ != nullptr;
    fwd_ = density.transform().baseMap()->getAffineMap()->getMat4();
    inv_ = fwd_.inverse();
    if (direction_) dinv_ = direction_->transform().baseMap()->getAffineMap()->getMat4().inverse();
  }

  // inv_.transform(p) written out, OpenVDB's Vec3 × Mat4 term for term (the same bits): the
  // compiler kept that call out of line, and every sample makes one.
  openvdb::Vec3d to_index(const dvec3& p) const {
    const double* m = inv_.asPointer();
    return {p.x * m[0] + p.y * m[4] + p.z * m[8] + m[12], p.x * m[1] + p.y * m[5] + p.z * m[9] + m[13],
            p.x * m[2] + p.y * m[6] + p.z * m[10] + m[14]};
  }

  // BoxSampler's interpolation step: (b − a)·w in double, rounded to float, added to a.
  static float lerp(float a, float b, double w) { return a + float((b - a) * w); }
  // d̄ is a fraction: interpolation and foreign grids can leave [0, 1] (docs/model.md).
  float clamp(float v) const {
    if (!(v > 0.f)) return 0.f;
    return v < max_value_ ? v : max_value_;
  }

  static openvdb::Coord nearest(const openvdb::Vec3d& x) {
    return openvdb::Coord(int(std::floor(x[0] + 0.5)), int(std::floor(x[1] + 0.5)), int(std::floor(x[2] + 0.5)));
  }

  void set_time(double seconds) override { seconds_ = velocity_ ? seconds : 0.0; }

  // Where the dust at p was `seconds_` ago: p − v·seconds_, v at p's voxel of the velocity grid.
  dvec3 moved(const dvec3& p) const {
    const openvdb::Vec3s v = velocity_->getValue(nearest(uinv_.transform(openvdb::Vec3d(p.x, p.y, p.z))));
    return p - dvec3(v[0], v[1], v[2]) * seconds_;
  }

  float density(const dvec3& p_frame, bool trilinear, bool& active) override {
    const dvec3 p = seconds_ != 0.0 ? moved(p_frame) : p_frame;
    const openvdb::Vec3d x = to_index(p);
    last_p_ = p_frame;
    last_voxel_ = nearest(x);
    float v = 0.f;
    if (!trilinear) {
      active = dacc_.probeValue(last_voxel_, v);
      if (!active) return 0.f;
      return clamp(v);
    }
    // Trilinear: OpenVDB's field, over its full support. The point is sampled wherever any
    // of the 8 voxels of its stencil is active, so the ramp into inactive (zero) voxels
    // beyond a hard edge counts, as in vdb_render and Cycles; all-inactive stencils read 0.
    // Leaf-local: the stencil's values and active bits come straight from the leaf nodes'
    // buffers, and consecutive steps of a ray mostly reuse the previous step's leaves
    // without a tree walk. The arithmetic is BoxSampler's, term for term (bit-identical).
    const openvdb::Coord b(int(std::floor(x[0])), int(std::floor(x[1])), int(std::floor(x[2])));
    const openvdb::Coord origin(b.x() & ~7, b.y() & ~7, b.z() & ~7);
    if (origin != block_origin_ || !block_valid_) {
      block_origin_ = origin;
      block_valid_ = true;
      block_fetched_ = 0;
    }
    const double u = x[0] - b.x(), w1 = x[1] - b.y(), w2 = x[2] - b.z();
    const int ex = (b.x() & 7) == 7, ey = (b.y() & 7) == 7, ez = (b.z() & 7) == 7;
    if (!(ex | ey | ez)) {
      const Leaf* leaf = block_leaf(0);
      if (leaf) {
        const openvdb::Index o = Leaf::coordToOffset(b);
        const auto& mask = leaf->getValueMask();
        active = mask.isOn(o) || mask.isOn(o + 1) || mask.isOn(o + 8) || mask.isOn(o + 9) || mask.isOn(o + 64) ||
                 mask.isOn(o + 65) || mask.isOn(o + 72) || mask.isOn(o + 73);
        if (!active) return 0.f;
        const float* val = block_values_[0];
        const float d000 = val[o], d001 = val[o + 1], d010 = val[o + 8], d011 = val[o + 9], d100 = val[o + 64],
                    d101 = val[o + 65], d110 = val[o + 72], d111 = val[o + 73];
        v = lerp(lerp(lerp(d000, d001, w2), lerp(d010, d011, w2), w1),
                 lerp(lerp(d100, d101, w2), lerp(d110, d111, w2), w1), u);
        return clamp(v);
      }
    }
    // The stencil crosses leaf boundaries (or lies in a tile): each corner from the leaf of
    // the 2×2×2 block of leaves at `origin` it falls in, fetched once per block; corners in
    // no leaf (tiles, background) through the accessor.
    float d[2][2][2];
    active = false;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        for (int k = 0; k < 2; ++k) {
          const openvdb::Coord c = b.offsetBy(i, j, k);
          const int which = ((b.x() & 7) + i > 7) | (((b.y() & 7) + j > 7) << 1) | (((b.z() & 7) + k > 7) << 2);
          const Leaf* leaf = block_leaf(which);
          if (leaf) {
            const openvdb::Index o = Leaf::coordToOffset(c);
            d[i][j][k] = block_values_[which][o];
            active = active || leaf->isValueOn(o);
          } else {
            d[i][j][k] = block_tile_[which];
            active = active || block_tile_on_[which];
          }
        }
    if (!active) return 0.f;
    v = lerp(lerp(lerp(d[0][0][0], d[0][0][1], w2), lerp(d[0][1][0], d[0][1][1], w2), w1),
             lerp(lerp(d[1][0][0], d[1][0][1], w2), lerp(d[1][1][0], d[1][1][1], w2), w1), u);
    return clamp(v);
  }

  dvec3 direction(const dvec3& p, const glm::ivec3& off) override {
    if (!has_direction_) return dvec3(0);
    // Density and direction share one transform (checked on load), so the voxel of the
    // last density lookup at p is the one this would compute.
    const dvec3 q = p == last_p_ || seconds_ == 0.0 ? p : moved(p);
    const openvdb::Coord c = (p == last_p_ ? last_voxel_ : nearest(dinv_.transform(openvdb::Vec3d(q.x, q.y, q.z))))
                                 .offsetBy(off.x, off.y, off.z);
    const openvdb::Vec3s v = direction_value(c);
    const double len = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
    if (!(len > 1e-6) || !std::isfinite(len)) return dvec3(0);
    return dvec3(v[0], v[1], v[2]) / len;
  }

  bool unread(const dvec3& p) override {
    const Leaf* leaf = dacc_.probeConstLeaf(nearest(to_index(seconds_ != 0.0 ? moved(p) : p)));
    return leaf && leaf->buffer().empty();
  }

  glm::ivec3 voxel(const dvec3& p) const override {
    const openvdb::Coord c = p == last_p_ ? last_voxel_ : nearest(to_index(seconds_ != 0.0 ? moved(p) : p));
    return {c.x(), c.y(), c.z()};
  }

  glm::ivec3 cell(const dvec3& p, double unit_voxels) const override {
    // The cell of p's voxel, as shaft-bake assigns it (bake.cpp cell_of; wraps past 2^31).
    const openvdb::Coord c = nearest(to_index(p));
    auto of = [&](int i) { return int32_t(uint32_t(int64_t(std::floor(double(i) / unit_voxels + 0.5)))); };
    return {of(c.x()), of(c.y()), of(c.z())};
  }

  dvec3 cell_direction(const glm::ivec3& c, double unit_voxels) override {
    if (!has_direction_) return dvec3(0);
    const openvdb::Vec3s v = direction_value(nearest(openvdb::Vec3d(c.x, c.y, c.z) * unit_voxels));
    const double len = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
    if (!(len > 1e-6) || !std::isfinite(len)) return dvec3(0);
    return dvec3(v[0], v[1], v[2]) / len;
  }

  double presence(const dvec3& p) const override {
    if (!boundary_) return 1.0;
    // The file's world point: the grid's index (through the scene's placement) times its voxel.
    const openvdb::Vec3d x = to_index(p) * file_voxel_;
    return boundary_->ramp(x[0], x[1], x[2], boundary_falloff_);
  }

  dvec3 voxel_centre(const glm::ivec3& c) const override {
    const openvdb::Vec3d w = fwd_.transform(openvdb::Vec3d(c.x, c.y, c.z));
    return {w[0], w[1], w[2]};
  }

  void spans(const dvec3& o, const dvec3& d, double tmin, double tmax, std::vector<Span>& out) override {
    out.clear();
    if (!(tmax > tmin)) return;
    if (span_table_.flags) return table_spans(span_table_, inv_, voxel_size_, o, d, tmin, tmax, out);
    const VdbRay ray(openvdb::Vec3d(o.x, o.y, o.z), openvdb::Vec3d(d.x, d.y, d.z), tmin, tmax);
    if (!inter_ || !inter_->setWorldRay(ray)) return;
    hits_.clear();
    inter_->hits(hits_);
    for (const auto& h : hits_) {
      // Index-ray times → world times: the index ray's unit is one voxel.
      const double a = std::max(tmin, h.t0 * voxel_size_), b = std::min(tmax, h.t1 * voxel_size_);
      if (!(b > a)) continue;
      if (!out.empty() && a <= out.back().t1 + 1e-9 * voxel_size_) {
        out.back().t1 = std::max(out.back().t1, b);
      } else {
        out.push_back({a, b});
      }
    }
  }

 private:
  SpanTable span_table_;  // flags null: no span table (the intersector answers)
  float max_value_;
  const openvdb::FloatGrid& density_;
  medium_detail::InnerAccessor<openvdb::FloatTree> dacc_;
  const openvdb::Vec3SGrid* direction_;
  std::unique_ptr<medium_detail::InnerAccessor<openvdb::Vec3STree>> vacc_;
  std::unique_ptr<openvdb::Vec3SGrid::ConstAccessor> velocity_;  // with a loaded velocity grid
  openvdb::Mat4d uinv_;  // its world → index map
  double seconds_ = 0;   // set_time
  std::optional<Intersector> inter_;  // without a span table only
  double voxel_size_;
  const DomainShape* boundary_ = nullptr;  // the recorded soft boundary, if any
  double boundary_falloff_ = 0, file_voxel_ = 1;
  openvdb::Mat4d fwd_, inv_, dinv_;
  std::vector<VdbRay::TimeSpan> hits_;
  // The 2×2×2 block of leaf nodes at block_origin_ (+8 per axis) of the last trilinear
  // lookup: bit k of block_fetched_ says whether block_[k] (null: no leaf) was looked up.
  const Leaf* block_leaf(int k) {
    if (!(block_fetched_ >> k & 1)) fetch_block(k);
    return block_[k];
  }
  // Out of line: block_leaf's check stays small enough to inline in density().
  __attribute__((noinline)) void fetch_block(int k) {
    const openvdb::Coord origin = block_origin_.offsetBy(k & 1 ? 8 : 0, k & 2 ? 8 : 0, k & 4 ? 8 : 0);
    const Medium::Impl::LeafEntry* e = table_ ? table_entry(origin) : nullptr;
    if (e) {
      block_[k] = e->leaf;
      block_values_[k] = e->values;
      block_tile_[k] = e->tile;
      block_tile_on_[k] = e->tile_on;
    } else {
      block_[k] = dacc_.probeConstLeaf(origin);
      block_values_[k] = block_[k] ? medium_detail::leaf_values(*block_[k]) : nullptr;
      // No leaf: one value and one active state over the whole 8³ block (a tile or the
      // background), read once.
      if (!block_[k]) block_tile_on_[k] = dacc_.probeValue(origin, block_tile_[k]);
    }
    block_fetched_ |= 1u << k;
  }
  // The medium's leaf-table entry of the cell at `origin` (a multiple of 8), null outside the
  // table (unsigned wrap-around rejects both sides of its box).
  const Medium::Impl::LeafEntry* table_entry(const openvdb::Coord& origin) const {
    const size_t i = table_cell(origin);
    return i == kNoCell ? nullptr : &table_[i];
  }
  // The index in the medium's tables of the leaf cell holding voxel c; kNoCell outside the
  // tables' box (unsigned wrap-around rejects both sides of it).
  static constexpr size_t kNoCell = ~size_t(0);
  size_t table_cell(const openvdb::Coord& c) const {
    const unsigned i = unsigned((c.x() >> 3) - table_lo_.x()), j = unsigned((c.y() >> 3) - table_lo_.y()),
                   k = unsigned((c.z() >> 3) - table_lo_.z());
    if (i >= table_dim_[0] || j >= table_dim_[1] || k >= table_dim_[2]) return kNoCell;
    return (size_t(i) * table_dim_[1] + j) * table_dim_[2] + k;
  }
  // The direction grid's value at voxel c: from the direction table inside its box, else
  // through the accessor (the same value either way).
  openvdb::Vec3s direction_value(const openvdb::Coord& c) {
    if (__builtin_expect(!vacc_, 0)) return compact_value(c);
    const size_t i = direction_table_ ? table_cell(c) : kNoCell;
    if (i == kNoCell) return vacc_->getValue(c);
    const Medium::Impl::DirectionEntry& e = direction_table_[i];
    return e.values ? e.values[openvdb::Vec3STree::LeafNodeType::coordToOffset(c)] : e.tile;
  }
  // Hashed directions: the bake's value at an active density voxel (the grid it would have
  // stored holds the same active voxels), zero elsewhere, as the stored grid's background.
  openvdb::Vec3s compact_value(const openvdb::Coord& c) {
    if (hashed_) return hashed_value(c);
    const std::array<float, 3> d = octahedral::decode(codes_->getValue(c));
    return openvdb::Vec3s(d[0], d[1], d[2]);
  }
  openvdb::Vec3s hashed_value(const openvdb::Coord& c) {
    const size_t i = table_ ? table_cell(c) : kNoCell;
    bool on;
    if (i != kNoCell) {
      const Medium::Impl::LeafEntry& e = table_[i];
      on = e.leaf ? e.leaf->isValueOn(c) : e.tile_on;
    } else {
      on = dacc_.isValueOn(c);
    }
    if (!on) return openvdb::Vec3s(0.f);
    const std::array<float, 3> d = hashed_direction_at(*hashed_, c.x(), c.y(), c.z(), *cell_cache_);
    return openvdb::Vec3s(d[0], d[1], d[2]);
  }
  const HashedDirections* hashed_ = nullptr;
  std::unique_ptr<CellDirectionCache> cell_cache_;  // with hashed directions
  std::unique_ptr<medium_detail::InnerAccessor<openvdb::Int32Tree>> codes_;
  bool has_direction_ = false;
  const Medium::Impl::LeafEntry* table_ = nullptr;
  const Medium::Impl::DirectionEntry* direction_table_ = nullptr;
  openvdb::Coord table_lo_;
  unsigned table_dim_[3] = {0, 0, 0};
  const Leaf* block_[8] = {};
  const float* block_values_[8] = {};  // block_[k]'s voxel values (loaded: no delayed loading)
  float block_tile_[8] = {};           // where block_[k] is null: the tile's (or background) value
  bool block_tile_on_[8] = {};         // and whether that tile is active
  unsigned block_fetched_ = 0;
  openvdb::Coord block_origin_;
  bool block_valid_ = false;
  dvec3 last_p_{std::numeric_limits<double>::quiet_NaN()};
  openvdb::Coord last_voxel_;
};

}  // namespace

std::unique_ptr<Medium::Sampler> Medium::make_sampler(float max_value) const {
  return std::make_unique<VdbSampler>(*impl_, max_value);
}

}  // namespace shaft
