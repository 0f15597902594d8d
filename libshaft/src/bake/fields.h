// The density and direction fields of a bake, filled leaf by leaf (docs/bake.md "The particle
// field", "Motion"), and the back-traced points of a moving bake. Included by bake.cpp only;
// not installed.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "particle_lattice.h"
#include "shaft/bake/flow_map.h"
#include "shaft/bake/gabor.h"
#include "shaft/bake/lognormal.h"

namespace shaft {
namespace bake_detail {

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

// World points at t = 0 of the dust now (time t) at the covered voxels of the leaf at o.
// A uniform flow is a shift, exact per voxel. Turbulence is traced (through the current
// checkpoint `cp`, flow_map.h) at every `spacing`-th voxel of the leaf (the leaf's far faces
// included, so that neighbouring leaves agree there) and the displacement interpolated
// trilinearly between: the flow varies over length_scale, many voxels, so this costs little
// accuracy (docs/bake.md).
inline void trace_leaf(const Flow& flow, const FlowCheckpoints* cp, double t, const Coord& o, double vs, int spacing,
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

}  // namespace bake_detail
}  // namespace shaft
