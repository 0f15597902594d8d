// The drivers of the log-normal model other than white noise (docs/bake.md "Drivers"):
// Gabor noise, gradients, radial ramps and authored grids, each filling u ∈ [0, 1] per leaf.
#include <algorithm>
#include <cmath>

#include <openvdb/tools/Interpolation.h>

#include "particle_lattice.h"
#include "shaft/bake/gabor.h"
#include "shaft/io/vdb_io.h"

namespace shaft {
namespace bake_detail {
namespace {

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

}  // namespace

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

}  // namespace bake_detail
}  // namespace shaft
