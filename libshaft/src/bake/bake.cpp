#include "shaft/bake/bake.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>

#include <openvdb/tools/Interpolation.h>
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

namespace shaft {
namespace {

using openvdb::Coord;
using FloatLeaf = openvdb::FloatTree::LeafNodeType;
using VecLeaf = openvdb::Vec3STree::LeafNodeType;
using CodeLeaf = openvdb::Int32Tree::LeafNodeType;
constexpr int kLeafDim = int(FloatLeaf::DIM);            // 8
constexpr int kLeafVoxels = int(FloatLeaf::NUM_VALUES);  // 512
constexpr int64_t kMaxIndex = int64_t(1) << 30;          // keep clear of int32 overflow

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

// The spacing of the moving bake's particle lattice, world units: one particle per
// particle cell (domain.unit; the voxel size by default).
double particle_unit(const Recipe& r) { return r.domain.unit; }

// ---- drivers of the log-normal model -------------------------------------------------
// Each fills u ∈ [0, 1] for the covered voxels of one leaf.
class Driver {
 public:
  virtual ~Driver() = default;
  virtual void fill(const Coord& origin, double vs, const bool* covered, double* u) const = 0;
  /// The moving bake: u of the t = 0 field at the back-traced world points `at`.
  virtual void fill_at(const Vec3d* at, const bool* covered, double* u) const = 0;
};

// ---- the particle lattice of a moving bake ---------------------------------------------
// One particle per cell of the lattice (spacing `unit`, node i at world i·unit, the voxel
// centres of the still bake). A particle carries a standard normal value g (or vector); at
// a point between particles the field is Σ w_c g_c / √(Σ w_c²), w the trilinear weights:
// again exactly standard normal (a unit-variance sum of independent normals) and
// continuous in the point, so dust that moves a tenth of a voxel changes a tenth as much.
// Φ(g) is then exactly uniform, the white driver's distribution (docs/bake.md, "Motion").
constexpr double kMaxLattice = double(1 << 20);  // pack_coord's ±2^20 per axis

struct LatticeWeights {
  int32_t i0[3];
  double w[8];
  double inv_norm;
  int nearest;  // the corner of the largest weight
};

LatticeWeights lattice_weights(const Vec3d& p, double inv_unit) {
  LatticeWeights lw;
  double f[3];
  for (int a = 0; a < 3; ++a) {
    const double q = p[a] * inv_unit;
    if (!(std::fabs(q) < kMaxLattice))
      throw InputError("motion: the dust has travelled beyond the particle lattice's range (|position| < 2^20 "
                       "voxels); lower motion.wind, motion.settle or the frame number");
    const double fl = std::floor(q);
    lw.i0[a] = int32_t(fl);
    f[a] = q - fl;
  }
  double sum2 = 0, best = -1;
  for (int c = 0; c < 8; ++c) {
    const double w = ((c & 4) ? f[0] : 1 - f[0]) * ((c & 2) ? f[1] : 1 - f[1]) * ((c & 1) ? f[2] : 1 - f[2]);
    lw.w[c] = w;
    sum2 += w * w;
    if (w > best) {
      best = w;
      lw.nearest = c;
    }
  }
  lw.inv_norm = 1.0 / std::sqrt(sum2);  // Σ w² ≥ 1/64: never zero
  return lw;
}

inline void corner(const LatticeWeights& lw, int c, int32_t& x, int32_t& y, int32_t& z) {
  x = lw.i0[0] + ((c >> 2) & 1);
  y = lw.i0[1] + ((c >> 1) & 1);
  z = lw.i0[2] + (c & 1);
}

// A standard normal from a uniform hash, avoiding the endpoint 0.
inline double normal_from_hash(uint64_t h) { return normal_quantile(unit_double(h) + 0x1.0p-54); }

inline void local_coord(int n, int& x, int& y, int& z) {
  x = n >> 6;
  y = (n >> 3) & 7;
  z = n & 7;
}

double shape_falloff(DriverSpec::Falloff f, double t) {
  t = std::clamp(t, 0.0, 1.0);
  switch (f) {
    case DriverSpec::Falloff::kLinear:
      return t;
    case DriverSpec::Falloff::kSmooth:
      return t * t * (3.0 - 2.0 * t);
    case DriverSpec::Falloff::kGaussian:
      // 1 − exp(−4.5 t²), rescaled to reach exactly 1 at t = 1 (3σ at the end).
      return -std::expm1(-4.5 * t * t) / -std::expm1(-4.5);
  }
  return t;
}

// The particle cell of voxel index i (docs/model.md "Units and spaces"): cells of `unit_voxels`
// voxels centred on multiples of the unit, as voxels are centred on multiples of the voxel
// size, so that unit = voxel size gives cell i for voxel i.
int32_t cell_of(int i, double unit_voxels) { return particle_cell_of(i, unit_voxels); }

// ---- the particle field ---------------------------------------------------------------
// A still bake samples one continuous field at its voxel centres (docs/bake.md "The particle
// field"): each particle cell holds its values (d̄ from the white drivers, a hashed
// direction) at its centre, and between centres the field is their trilinear interpolation,
// which is exactly what the renderer's trilinear lookup reads from a bake at voxel = unit.
// Per axis, voxel index i lies at q = i / unit_voxels cells, between the cells ⌊q⌋ and
// ⌊q⌋ + 1, with weight f = q − ⌊q⌋ on the second.
struct CellAxis {
  int32_t i0[kLeafDim];
  double f[kLeafDim];
};

void cell_axis(int origin, double unit_voxels, CellAxis& a) {
  for (int n = 0; n < kLeafDim; ++n) particle_cell_axis(origin + n, unit_voxels, a.i0[n], a.f[n]);
}

struct CellAxes {
  CellAxis x, y, z;
  CellAxes(const Coord& o, double unit_voxels) {
    cell_axis(o.x(), unit_voxels, x);
    cell_axis(o.y(), unit_voxels, y);
    cell_axis(o.z(), unit_voxels, z);
  }
};

inline int32_t next_cell(int32_t i) { return int32_t(uint32_t(i) + 1u); }

// The trilinear weights of voxel (x, y, z) of a leaf on its 8 cells, corner c = (c>>2, c>>1, c)&1
// as offsets along x, y, z; returns the corner of the largest weight (the nearest cell).
int corner_weights(const CellAxes& a, int x, int y, int z, double* w) {
  const double fx = a.x.f[x], fy = a.y.f[y], fz = a.z.f[z];
  int best = 0;
  for (int c = 0; c < 8; ++c) {
    w[c] = ((c & 4) ? fx : 1 - fx) * ((c & 2) ? fy : 1 - fy) * ((c & 1) ? fz : 1 - fz);
    if (w[c] > w[best]) best = c;
  }
  return best;
}

inline void corner_cell(const CellAxes& a, int x, int y, int z, int c, int32_t& i, int32_t& j, int32_t& k) {
  i = (c & 4) ? next_cell(a.x.i0[x]) : a.x.i0[x];
  j = (c & 2) ? next_cell(a.y.i0[y]) : a.y.i0[y];
  k = (c & 1) ? next_cell(a.z.i0[z]) : a.z.i0[z];
}

// A leaf's cells in a small dense table (voxels no coarser than the unit: at most 10 cells
// per axis), so that each cell's values are computed once per leaf, not once per corner.
struct CellBlock {
  int32_t lo[3];
  int n[3];
  bool ok = false;
  explicit CellBlock(const CellAxes& a) {
    const CellAxis* ax[3] = {&a.x, &a.y, &a.z};
    for (int d = 0; d < 3; ++d) {
      lo[d] = ax[d]->i0[0];
      const int64_t span = int64_t(ax[d]->i0[kLeafDim - 1]) - int64_t(lo[d]) + 2;
      if (span < 1 || span > 12) return;
      n[d] = int(span);
    }
    ok = true;
  }
  size_t size() const { return size_t(n[0]) * n[1] * n[2]; }
  size_t index(int32_t i, int32_t j, int32_t k) const {
    return (size_t(i - lo[0]) * n[1] + size_t(j - lo[1])) * n[2] + size_t(k - lo[2]);
  }
};

// Per leaf, the cell of each of its 8 index values along the three axes.
struct LeafCells {
  int32_t x[kLeafDim], y[kLeafDim], z[kLeafDim];
  LeafCells(const Coord& o, double unit_voxels) {
    for (int n = 0; n < kLeafDim; ++n) {
      x[n] = cell_of(o.x() + n, unit_voxels);
      y[n] = cell_of(o.y() + n, unit_voxels);
      z[n] = cell_of(o.z() + n, unit_voxels);
    }
  }
};

class WhiteDriver : public Driver {
 public:
  WhiteDriver(uint64_t seed, double unit_voxels, double unit)
      : key_(hash_words(uint64_t(Channel::kDensityWhite), seed)), unit_voxels_(unit_voxels), inv_unit_(1.0 / unit) {}
  void fill_at(const Vec3d* at, const bool* covered, double* u) const override {
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      const LatticeWeights lw = lattice_weights(at[n], inv_unit_);
      double g = 0;
      for (int c = 0; c < 8; ++c) {
        if (lw.w[c] == 0.0) continue;
        int32_t x, y, z;
        corner(lw, c, x, y, z);
        g += lw.w[c] * normal_from_hash(hash_coord(x, y, z, key_));
      }
      u[n] = normal_cdf(g * lw.inv_norm);
    }
  }
  /// u of the particle cell (i, j, k): the voxel hash of old when unit = voxel size.
  double cell_value(int32_t i, int32_t j, int32_t k) const { return unit_double(hash_coord(i, j, k, key_)); }
  void fill(const Coord& o, double, const bool*, double* u) const override {
    if (unit_voxels_ != 1.0) return fill_cells(o, u);
    // hash_coord(x, y, z, key) with its z-half computed once per leaf column.
    uint64_t zkey[kLeafDim];
    for (int z = 0; z < kLeafDim; ++z) zkey[z] = mix64(uint64_t(uint32_t(o.z() + z)) ^ key_);
    for (int x = 0; x < kLeafDim; ++x)
      for (int y = 0; y < kLeafDim; ++y) {
        const uint64_t xy = uint64_t(uint32_t(o.x() + x)) | (uint64_t(uint32_t(o.y() + y)) << 32);
        double* row = u + (x << 6) + (y << 3);
        for (int z = 0; z < kLeafDim; ++z) row[z] = unit_double(mix64(xy ^ zkey[z]));
      }
  }

 private:
  // The same hash of the voxel's particle cell instead of the voxel (unit ≠ voxel size).
  void fill_cells(const Coord& o, double* u) const {
    const LeafCells c(o, unit_voxels_);
    for (int x = 0; x < kLeafDim; ++x)
      for (int y = 0; y < kLeafDim; ++y)
        for (int z = 0; z < kLeafDim; ++z) u[(x << 6) + (y << 3) + z] = unit_double(hash_coord(c.x[x], c.y[y], c.z[z], key_));
  }
  uint64_t key_;
  double unit_voxels_;
  double inv_unit_;
};

class GaborDriver : public Driver {
 public:
  GaborDriver(const GaborParams& p, double contrast, uint64_t salt) : noise_(p, salt), contrast_(contrast) {}
  void fill(const Coord& o, double vs, const bool* covered, double* u) const override {
    const double scale = contrast_ / (6.0 * noise_.sigma());
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      int x, y, z;
      local_coord(n, x, y, z);
      const double v = noise_.evaluate((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs);
      u[n] = std::clamp(0.5 + scale * v, 0.0, 1.0);
    }
  }
  void fill_at(const Vec3d* at, const bool* covered, double* u) const override {
    const double scale = contrast_ / (6.0 * noise_.sigma());
    for (int n = 0; n < kLeafVoxels; ++n)
      if (covered[n]) u[n] = std::clamp(0.5 + scale * noise_.evaluate(at[n][0], at[n][1], at[n][2]), 0.0, 1.0);
  }

 private:
  GaborNoise noise_;
  double contrast_;
};

class GradientDriver : public Driver {
 public:
  explicit GradientDriver(const DriverSpec& s) : s_(s) {
    for (int i = 0; i < 3; ++i) d_[i] = s.to[i] - s.from[i];
    inv_len2_ = 1.0 / (d_[0] * d_[0] + d_[1] * d_[1] + d_[2] * d_[2]);
  }
  void fill(const Coord& o, double vs, const bool*, double* u) const override {
    for (int n = 0; n < kLeafVoxels; ++n) {
      int x, y, z;
      local_coord(n, x, y, z);
      u[n] = value((o.x() + x) * vs - s_.from[0], (o.y() + y) * vs - s_.from[1], (o.z() + z) * vs - s_.from[2]);
    }
  }
  void fill_at(const Vec3d* at, const bool* covered, double* u) const override {
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      u[n] = value(at[n][0] - s_.from[0], at[n][1] - s_.from[1], at[n][2] - s_.from[2]);
    }
  }

 private:
  // The driver at a point (px, py, pz) relative to `from`.
  double value(double px, double py, double pz) const {
    const double t = (px * d_[0] + py * d_[1] + pz * d_[2]) * inv_len2_;
    return s_.value_from + (s_.value_to - s_.value_from) * shape_falloff(s_.falloff, t);
  }

  DriverSpec s_;
  double d_[3];
  double inv_len2_;
};

class RadialDriver : public Driver {
 public:
  explicit RadialDriver(const DriverSpec& s) : s_(s) {}
  void fill(const Coord& o, double vs, const bool*, double* u) const override {
    for (int n = 0; n < kLeafVoxels; ++n) {
      int x, y, z;
      local_coord(n, x, y, z);
      const double px = (o.x() + x) * vs - s_.center[0], py = (o.y() + y) * vs - s_.center[1],
                   pz = (o.z() + z) * vs - s_.center[2];
      const double t = std::sqrt(px * px + py * py + pz * pz) / s_.radius;
      u[n] = s_.value_from + (s_.value_to - s_.value_from) * shape_falloff(s_.falloff, t);
    }
  }
  void fill_at(const Vec3d* at, const bool* covered, double* u) const override {
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      const double px = at[n][0] - s_.center[0], py = at[n][1] - s_.center[1], pz = at[n][2] - s_.center[2];
      const double t = std::sqrt(px * px + py * py + pz * pz) / s_.radius;
      u[n] = s_.value_from + (s_.value_to - s_.value_from) * shape_falloff(s_.falloff, t);
    }
  }

 private:
  DriverSpec s_;
};

class GridDriver : public Driver {
 public:
  explicit GridDriver(const DriverSpec& s) : s_(s), grid_(read_float_grid(s.file, s.grid_name)) {}
  void fill(const Coord& o, double vs, const bool* covered, double* u) const override {
    sample(covered, u, [&](int n) {
      int x, y, z;
      local_coord(n, x, y, z);
      return openvdb::Vec3d((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs);
    });
  }
  void fill_at(const Vec3d* at, const bool* covered, double* u) const override {
    sample(covered, u, [&](int n) { return openvdb::Vec3d(at[n][0], at[n][1], at[n][2]); });
  }

 private:
  // u at the covered voxels n: the grid's value at world point `where(n)`, remapped to [0, 1].
  template <class Where>
  void sample(const bool* covered, double* u, Where&& where) const {
    openvdb::FloatGrid::ConstAccessor acc = grid_->getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> sampler(
        acc, grid_->transform());
    const double inv = 1.0 / (s_.grid_max - s_.grid_min);
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      u[n] = std::clamp((sampler.wsSample(where(n)) - s_.grid_min) * inv, 0.0, 1.0);
    }
  }

  DriverSpec s_;
  openvdb::FloatGrid::Ptr grid_;
};

std::unique_ptr<Driver> make_driver(const DriverSpec& s, uint64_t seed, uint64_t index, double unit_voxels,
                                    double unit) {
  switch (s.type) {
    case DriverSpec::Type::kWhite:
      return std::make_unique<WhiteDriver>(hash_words(seed, index), unit_voxels, unit);
    case DriverSpec::Type::kGabor:
      return std::make_unique<GaborDriver>(s.gabor, s.contrast, 0x6A09E667ull + index);
    case DriverSpec::Type::kGradient:
      return std::make_unique<GradientDriver>(s);
    case DriverSpec::Type::kRadial:
      return std::make_unique<RadialDriver>(s);
    case DriverSpec::Type::kGrid:
      return std::make_unique<GridDriver>(s);
  }
  throw RuntimeFailure("unknown driver type");
}

// ---- the density and direction fields ------------------------------------------------
class DensityField {
 public:
  explicit DensityField(const Recipe& r) : spec_(r.density), unit_voxels_(r.domain.unit_voxels()) {
    if (spec_.model == DensitySpec::Model::kGabor) {
      gabor_ = std::make_unique<GaborNoise>(spec_.gabor, 0x243F6A88ull);
    } else {
      bool all_white = true;
      for (size_t i = 0; i < spec_.drivers.size(); ++i) {
        try {
          drivers_.push_back(make_driver(spec_.drivers[i], r.seed, i, r.domain.unit_voxels(), particle_unit(r)));
        } catch (const InputError& e) {  // a grid driver's file: say which key named it
          throw InputError(r.source + ": density.drivers[" + std::to_string(i) + "].file: " + e.what());
        }
        whites_.push_back(dynamic_cast<const WhiteDriver*>(drivers_.back().get()));
        if (whites_.back()) interpolate_ = true;
        else all_white = false;
      }
      all_white_ = all_white;
      // unit = voxel size: every voxel centre is a cell centre, the per-voxel fill of old.
      if (unit_voxels_ == 1.0) interpolate_ = false;
    }
  }

  // d̄ for the covered voxels of the leaf at `o`.
  void fill(const Coord& o, double vs, const bool* covered, float* out) const {
    if (gabor_) {
      const double scale = spec_.contrast / (6.0 * gabor_->sigma());
      for (int n = 0; n < kLeafVoxels; ++n) {
        if (!covered[n]) continue;
        int x, y, z;
        local_coord(n, x, y, z);
        const double v = gabor_->evaluate((o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs);
        out[n] = float(std::clamp(0.5 + scale * v + spec_.offset, 0.0, 1.0));
      }
      return;
    }
    if (interpolate_) return fill_field(o, vs, covered, out);
    double u[kLeafVoxels], tmp[kLeafVoxels];
    drivers_[0]->fill(o, vs, covered, u);
    for (size_t d = 1; d < drivers_.size(); ++d) {
      drivers_[d]->fill(o, vs, covered, tmp);
      combine(u, tmp);
    }
    finish(u, covered, out);
  }

  // d̄ of the t = 0 field at the back-traced points `at` (the moving bake).
  void fill_at(const Vec3d* at, const bool* covered, float* out) const {
    if (gabor_) {
      const double scale = spec_.contrast / (6.0 * gabor_->sigma());
      for (int n = 0; n < kLeafVoxels; ++n) {
        if (!covered[n]) continue;
        const double v = gabor_->evaluate(at[n][0], at[n][1], at[n][2]);
        out[n] = float(std::clamp(0.5 + scale * v + spec_.offset, 0.0, 1.0));
      }
      return;
    }
    double u[kLeafVoxels], tmp[kLeafVoxels];
    std::fill(u, u + kLeafVoxels, 0.0);
    std::fill(tmp, tmp + kLeafVoxels, 0.0);
    drivers_[0]->fill_at(at, covered, u);
    for (size_t d = 1; d < drivers_.size(); ++d) {
      drivers_[d]->fill_at(at, covered, tmp);
      combine(u, tmp);
    }
    finish(u, covered, out);
  }

 private:
  // The particle field at the voxel centres (docs/bake.md "The particle field"): d̄ of each of
  // the 8 cells around a voxel, its white drivers' cell values combined with the other
  // drivers' values at the voxel, interpolated trilinearly.
  void fill_field(const Coord& o, double vs, const bool* covered, float* out) const {
    const CellAxes axes(o, unit_voxels_);
    const size_t nd = drivers_.size();
    // The continuous drivers, at the voxel centres.
    std::vector<double> at(all_white_ ? 0 : nd * kLeafVoxels, 0.0);
    for (size_t d = 0; d < nd; ++d)
      if (!whites_[d]) drivers_[d]->fill(o, vs, covered, at.data() + d * kLeafVoxels);
    auto cell_dbar = [&](int32_t i, int32_t j, int32_t k, int n) {
      double u = 0;
      for (size_t d = 0; d < nd; ++d) {
        const double v = whites_[d] ? whites_[d]->cell_value(i, j, k) : at[d * kLeafVoxels + size_t(n)];
        u = d == 0 ? v : combine_one(u, v);
      }
      return double(dbar_of(u));
    };
    // With white drivers only, a cell's d̄ is the same for every voxel: once per leaf.
    const CellBlock block(axes);
    std::vector<double> table;
    if (all_white_ && block.ok) {
      table.resize(block.size());
      for (int a = 0; a < block.n[0]; ++a)
        for (int b = 0; b < block.n[1]; ++b)
          for (int c = 0; c < block.n[2]; ++c)
            table[(size_t(a) * block.n[1] + b) * block.n[2] + c] =
                cell_dbar(block.lo[0] + a, block.lo[1] + b, block.lo[2] + c, 0);
    }
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      int x, y, z;
      local_coord(n, x, y, z);
      double w[8];
      corner_weights(axes, x, y, z, w);
      double acc = 0;
      for (int c = 0; c < 8; ++c) {
        if (w[c] == 0.0) continue;
        int32_t i, j, k;
        corner_cell(axes, x, y, z, c, i, j, k);
        acc += w[c] * (table.empty() ? cell_dbar(i, j, k, n) : table[block.index(i, j, k)]);
      }
      out[n] = float(acc);
    }
  }

  // Eq. 2 on the authored driver value x = x_min + (x_max − x_min)·u (u of all drivers combined).
  float dbar_of(double u) const {
    if (spec_.combine == DensitySpec::Combine::kMean && drivers_.size() > 1) u /= double(drivers_.size());
    const double x = spec_.x_min + (spec_.x_max - spec_.x_min) * std::clamp(u, 0.0, 1.0);
    return lognormal_cdf_float(x, spec_.mu, 1.0 / spec_.sigma);
  }

  double combine_one(double u, double v) const {
    switch (spec_.combine) {
      case DensitySpec::Combine::kMultiply:
        return u * v;
      case DensitySpec::Combine::kMin:
        return std::min(u, v);
      case DensitySpec::Combine::kMax:
        return std::max(u, v);
      case DensitySpec::Combine::kMean:
        return u + v;
    }
    return u;
  }

  void finish(double* u, const bool* covered, float* out) const {
    if (spec_.combine == DensitySpec::Combine::kMean && drivers_.size() > 1)
      for (int n = 0; n < kLeafVoxels; ++n) u[n] /= double(drivers_.size());
    const double range = spec_.x_max - spec_.x_min;
    const double inv_sigma = 1.0 / spec_.sigma;
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      // Eq. 2 on the authored driver value x = x_min + (x_max − x_min)·u.
      const double x = spec_.x_min + range * std::clamp(u[n], 0.0, 1.0);
      out[n] = lognormal_cdf_float(x, spec_.mu, inv_sigma);
    }
  }

  void combine(double* u, const double* v) const {
    switch (spec_.combine) {
      case DensitySpec::Combine::kMultiply:
        for (int n = 0; n < kLeafVoxels; ++n) u[n] *= v[n];
        break;
      case DensitySpec::Combine::kMin:
        for (int n = 0; n < kLeafVoxels; ++n) u[n] = std::min(u[n], v[n]);
        break;
      case DensitySpec::Combine::kMax:
        for (int n = 0; n < kLeafVoxels; ++n) u[n] = std::max(u[n], v[n]);
        break;
      case DensitySpec::Combine::kMean:
        for (int n = 0; n < kLeafVoxels; ++n) u[n] += v[n];
        break;
    }
  }

  DensitySpec spec_;
  double unit_voxels_;
  std::vector<std::unique_ptr<Driver>> drivers_;
  std::vector<const WhiteDriver*> whites_;  // per driver: itself when it is a white driver, else null
  bool interpolate_ = false;                // the particle field between cell centres (unit ≠ voxel size)
  bool all_white_ = false;
  std::unique_ptr<GaborNoise> gabor_;
};

class DirectionField {
 public:
  explicit DirectionField(const Recipe& r)
      : spec_(r.direction), seed_(r.seed), unit_voxels_(r.domain.unit_voxels()), inv_unit_(1.0 / particle_unit(r)) {
    if (spec_.model == DirectionSpec::Model::kGabor) gabor_ = std::make_unique<GaborDirections>(spec_.gabor);
  }
  void fill(const Coord& o, double vs, const bool* covered, openvdb::Vec3s* out) const {
    if (spec_.model == DirectionSpec::Model::kUniform && unit_voxels_ != 1.0) return fill_field(o, covered, out);
    const LeafCells cells(o, unit_voxels_);
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      int x, y, z;
      local_coord(n, x, y, z);
      // The hashed directions belong to the particle cell (the voxel when unit = voxel size);
      // Gabor directions are a function of the world position.
      const int i = cells.x[x], j = cells.y[y], k = cells.z[z];
      const double px = (o.x() + x) * vs, py = (o.y() + y) * vs, pz = (o.z() + z) * vs;
      Vec3d d{0.0, 0.0, 0.0};
      switch (spec_.model) {
        case DirectionSpec::Model::kUniform:
          d = direction_uniform(i, j, k, seed_);
          break;
        case DirectionSpec::Model::kFibonacci:
          d = direction_fibonacci(i, j, k, spec_.count, seed_);
          break;
        case DirectionSpec::Model::kGabor:
          d = gabor_->at(px, py, pz, i, j, k);
          break;
        case DirectionSpec::Model::kNone:
          d = {0, 0, 0};
          break;
      }
      out[n] = openvdb::Vec3s(float(d[0]), float(d[1]), float(d[2]));
    }
  }

  // Uniform directions between cell centres (docs/bake.md "The particle field"): the cells'
  // unit vectors interpolated trilinearly and normalised. The interpolation of independent
  // isotropic vectors is isotropic, so the directions stay uniform on the sphere; where it
  // is (near) zero the nearest cell's direction stands.
  void fill_field(const Coord& o, const bool* covered, openvdb::Vec3s* out) const {
    const CellAxes axes(o, unit_voxels_);
    const CellBlock block(axes);
    std::vector<Vec3d> table;
    if (block.ok) {
      table.resize(block.size());
      for (int a = 0; a < block.n[0]; ++a)
        for (int b = 0; b < block.n[1]; ++b)
          for (int c = 0; c < block.n[2]; ++c)
            table[(size_t(a) * block.n[1] + b) * block.n[2] + c] =
                direction_uniform(block.lo[0] + a, block.lo[1] + b, block.lo[2] + c, seed_);
    }
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      int x, y, z;
      local_coord(n, x, y, z);
      double w[8];
      const int nearest = corner_weights(axes, x, y, z, w);
      double g[3] = {0, 0, 0};
      Vec3d near{0, 0, 0};
      for (int c = 0; c < 8; ++c) {
        if (w[c] == 0.0) continue;
        int32_t i, j, k;
        corner_cell(axes, x, y, z, c, i, j, k);
        const Vec3d d = table.empty() ? direction_uniform(i, j, k, seed_) : table[block.index(i, j, k)];
        for (int a = 0; a < 3; ++a) g[a] += w[c] * d[a];
        if (c == nearest) near = d;
      }
      const double len = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
      const Vec3d d = len > 1e-6 ? Vec3d{g[0] / len, g[1] / len, g[2] / len} : near;
      out[n] = openvdb::Vec3s(float(d[0]), float(d[1]), float(d[2]));
    }
  }

  // Directions of the t = 0 field at the back-traced points: uniform directions are the
  // normalised interpolation of the particles' standard normal 3-vectors (isotropic for
  // any weights, so uniform on the sphere); Fibonacci directions are the nearest
  // particle's (they stay in the set); Gabor directions are a continuous field.
  void fill_at(const Vec3d* at, const bool* covered, openvdb::Vec3s* out) const {
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      const LatticeWeights lw = lattice_weights(at[n], inv_unit_);
      int32_t x, y, z;
      corner(lw, lw.nearest, x, y, z);
      Vec3d d{0.0, 0.0, 0.0};
      switch (spec_.model) {
        case DirectionSpec::Model::kUniform: {
          double g[3] = {0, 0, 0};
          for (int c = 0; c < 8; ++c) {
            if (lw.w[c] == 0.0) continue;
            int32_t cx, cy, cz;
            corner(lw, c, cx, cy, cz);
            const uint64_t h = cell_hash(pack_coord(cx, cy, cz), Channel::kDirection, seed_);
            for (int a = 0; a < 3; ++a) g[a] += lw.w[c] * normal_from_hash(hash_words(h, uint64_t(a) + 16));
          }
          const double len = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
          if (len > 1e-300) d = {g[0] / len, g[1] / len, g[2] / len};
          else d = direction_uniform(x, y, z, seed_);  // measure zero
          break;
        }
        case DirectionSpec::Model::kFibonacci:
          d = direction_fibonacci(x, y, z, spec_.count, seed_);
          break;
        case DirectionSpec::Model::kGabor:
          d = gabor_->at(at[n][0], at[n][1], at[n][2], x, y, z);
          break;
        case DirectionSpec::Model::kNone:
          break;
      }
      out[n] = openvdb::Vec3s(float(d[0]), float(d[1]), float(d[2]));
    }
  }

 private:
  DirectionSpec spec_;
  uint64_t seed_;
  double unit_voxels_;
  double inv_unit_;
  std::unique_ptr<GaborDirections> gabor_;
};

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


// World points at t = 0 of the dust now (time t) at the covered voxels of the leaf at o.
// A uniform flow is a shift, exact per voxel. Turbulence is traced (through the current
// checkpoint `cp`, flow_map.h) at every `spacing`-th voxel of the leaf (the leaf's far faces
// included, so that neighbouring leaves agree there) and the displacement interpolated
// trilinearly between: the flow varies over length_scale, many voxels, so this costs little
// accuracy (docs/bake.md).
void trace_leaf(const Flow& flow, const FlowCheckpoints* cp, double t, const Coord& o, double vs, int spacing,
                const bool* covered, Vec3d* at) {
  auto origin = [&](const Vec3d& p) { return cp ? cp->origin(p, t) : flow.trace_back(p, t); };
  if (flow.uniform() || spacing <= 1) {
    for (int n = 0; n < kLeafVoxels; ++n) {
      if (!covered[n]) continue;
      int x, y, z;
      local_coord(n, x, y, z);
      at[n] = origin({(o.x() + x) * vs, (o.y() + y) * vs, (o.z() + z) * vs});
    }
    return;
  }
  const int m = kLeafDim / spacing + 1;  // nodes per axis
  Vec3d disp[9 * 9 * 9];
  for (int a = 0; a < m; ++a)
    for (int b = 0; b < m; ++b)
      for (int c = 0; c < m; ++c) {
        const Vec3d p{(o.x() + a * spacing) * vs, (o.y() + b * spacing) * vs, (o.z() + c * spacing) * vs};
        const Vec3d q = origin(p);
        disp[(a * m + b) * m + c] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
      }
  const double inv = 1.0 / spacing;
  for (int n = 0; n < kLeafVoxels; ++n) {
    if (!covered[n]) continue;
    int x, y, z;
    local_coord(n, x, y, z);
    const int a = x / spacing, b = y / spacing, c = z / spacing;
    const double fx = (x - a * spacing) * inv, fy = (y - b * spacing) * inv, fz = (z - c * spacing) * inv;
    Vec3d d{0, 0, 0};
    for (int k = 0; k < 8; ++k) {
      const int da = (k >> 2) & 1, db = (k >> 1) & 1, dc = k & 1;
      const double w = (da ? fx : 1 - fx) * (db ? fy : 1 - fy) * (dc ? fz : 1 - fz);
      if (w == 0.0) continue;
      const Vec3d& v = disp[((a + da) * m + (b + db)) * m + (c + dc)];
      for (int j = 0; j < 3; ++j) d[j] += w * v[j];
    }
    at[n] = {(o.x() + x) * vs + d[0], (o.y() + y) * vs + d[1], (o.z() + z) * vs + d[2]};
  }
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
