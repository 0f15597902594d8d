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

struct Integrator::Impl {
  // Built only when the I_s term is on (table mode builds its tables on first use).
  std::optional<sun05::Evaluator> sun;
  // Physical model, transmittance "volume": one light volume per light (null: no medium shadow work).
  std::vector<std::unique_ptr<LightVolume>> light_volumes;
  double sigma_s = 0, sigma_t = 0;  // per unit d̄
  double max_tau = 0;               // −ln(min_transmittance): rays and shadow rays stop beyond it

  Impl(bool needed, Sun05Mode mode) {
    if (!needed) return;
    if (mode == Sun05Mode::kFine) {
      // 2× the nodes per axis of the default surface table: G0 error ~5e-5 (docs/sun05.md).
      sun05::TableResolution res;
      res.surface_t = 1024;
      res.surface_angle = 513;
      sun.emplace(res);
    } else {
      sun.emplace(mode == Sun05Mode::kExact ? sun05::Mode::exact : sun05::Mode::table);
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
