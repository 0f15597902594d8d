// Integrator internals shared by the paper's model (integrator.cpp) and the physical model
// (physical.cpp). Not installed; include only from those two files.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"
#include "shaft/sun05/sun05.h"

namespace shaft {

/// Where shadow casters lie within a distance `reach`: a coarse grid of cells over a
/// region, each marked when some caster triangle may come within `reach` of a point in it
/// (conservative). Points outside the region count as near.
class OccluderGrid {
 public:
  OccluderGrid(const Geometry& geometry, const dvec3& lo, const dvec3& hi, double reach);
  bool near(const dvec3& p) const;
  size_t marked() const { return marked_; }
  size_t cells() const { return cells_.size(); }

 private:
  dvec3 lo_;
  double inv_h_ = 1;
  int n_[3] = {1, 1, 1};
  std::vector<uint8_t> cells_;
  size_t marked_ = 0;
};

struct Integrator::Impl {
  // Built only when the I_s term is on (table mode builds its tables on first use).
  std::optional<sun05::Evaluator> sun;
  // Physical model, transmittance "volume": one light volume per light (null: no medium shadow work).
  std::vector<std::unique_ptr<LightVolume>> light_volumes;
  dvec3 sigma_s{0}, sigma_t{0};     // per unit d̄, per channel
  bool grey = true;                 // equal channels: one exp serves all three (bit-identical)
  // The light volumes hold τ for sigma_ref = the largest channel of σ_t; channel c is
  // τ · tau_ratio[c] (exactly τ for a grey medium).
  double sigma_ref = 0;
  dvec3 tau_ratio{1};
  double max_tau = 0;               // −ln(min_transmittance): rays and shadow rays stop beyond it
  // The paper's model: where the neighbour segment R → C needs an occlusion test (null: nowhere).
  std::unique_ptr<OccluderGrid> walls;

  /// `specular`: the Phong exponents whose G_n tables are built up front (lock-free lookups).
  Impl(bool needed, Sun05Mode mode, const std::vector<double>& specular = {}) {
    if (!needed) return;
    if (mode == Sun05Mode::kFine) {
      // 2× the nodes per axis of the default surface table: G0 error ~5e-5 (docs/sun05.md).
      sun05::TableResolution res;
      res.surface_t = 1024;
      res.surface_angle = 513;
      sun.emplace(res, specular);
    } else {
      sun.emplace(mode == Sun05Mode::kExact ? sun05::Mode::exact : sun05::Mode::table, specular);
    }
  }
  double Lp(double k_d, double beta, double T_sp, double D_sp, double cos_s) const {
    return sun->surface_radiance(1.0, k_d, beta, T_sp, D_sp, cos_s).total();
  }
};

/// Sets up the physical model's coefficients and light volumes (physical.cpp).
void build_physical(Integrator::Impl& impl, const ModelParams& model, const RenderParams& render,
                    const Medium& medium, const std::vector<LitLight>& lights, Progress* progress);

}  // namespace shaft
