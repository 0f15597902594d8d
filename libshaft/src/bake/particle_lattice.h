// The particle lattice and the drivers of the log-normal model, shared by the bake's fields
// (fields.h, bake.cpp) and the drivers it builds (drivers.cpp). Not installed; include
// only from libshaft/src/bake.
#pragma once

#include <cmath>
#include <cstdint>
#include <memory>

#include <openvdb/openvdb.h>

#include "shaft/bake/directions.h"
#include "shaft/bake/lognormal.h"
#include "shaft/bake/motion.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"
#include "shaft/core/math.h"

namespace shaft {
namespace bake_detail {

using openvdb::Coord;
using FloatLeaf = openvdb::FloatTree::LeafNodeType;
using VecLeaf = openvdb::Vec3STree::LeafNodeType;
using CodeLeaf = openvdb::Int32Tree::LeafNodeType;
constexpr int kLeafDim = int(FloatLeaf::DIM);            // 8
constexpr int kLeafVoxels = int(FloatLeaf::NUM_VALUES);  // 512

// The spacing of the moving bake's particle lattice, world units: one particle per
// particle cell (domain.unit; the voxel size by default).
inline double particle_unit(const Recipe& r) { return r.domain.unit; }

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

inline LatticeWeights lattice_weights(const Vec3d& p, double inv_unit) {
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


// The particle cell of voxel index i (docs/model.md "Units and spaces"): cells of `unit_voxels`
// voxels centred on multiples of the unit, as voxels are centred on multiples of the voxel
// size, so that unit = voxel size gives cell i for voxel i.
inline int32_t cell_of(int i, double unit_voxels) { return particle_cell_of(i, unit_voxels); }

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

inline void cell_axis(int origin, double unit_voxels, CellAxis& a) {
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
inline int corner_weights(const CellAxes& a, int x, int y, int z, double* w) {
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

/// The driver `s` of the density (its index among the drivers salts its noise).
std::unique_ptr<Driver> make_driver(const DriverSpec& s, uint64_t seed, uint64_t index, double unit_voxels, double unit);

}  // namespace bake_detail
}  // namespace shaft
