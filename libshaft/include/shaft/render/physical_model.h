// The physical reference (docs/model.md "Rendering: the physical reference"; docs/physical.md):
// single scattering in the dust grids with σ_s = density_scale·d̄, σ_a = absorption·d̄,
// a Henyey–Greenstein phase, and transmittance along the view ray and toward each light
// through the occluders (visibility.h) and the medium itself (a light volume or a march).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"

namespace shaft {

class PhysicalIntegrator final : public Integrator {
 public:
  /// Builds one light volume per light when render.transmittance is "volume" (reporting
  /// through `progress`), or takes them from `keep` when it holds them (then stores the
  /// ones it builds there).
  PhysicalIntegrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                     std::vector<LitLight> lights, Progress* progress = nullptr, IntegratorKeep* keep = nullptr);
  ~PhysicalIntegrator() override;

  /// Midpoint segments of length Δ at t_k = (k + jitter)·Δ over every active span, each
  /// integrated exactly for its constant density; stops once the transmittance is below
  /// render.min_transmittance.
  void march(State& state, const dvec3& o, const dvec3& d, double t_end, double jitter,
             RayResult& out) const override;

  dvec3 light_transmittance(State& state, size_t index, const dvec3& p, double jitter) const override;
  std::vector<std::string> describe_transmittance() const override;

  /// Henyey–Greenstein phase function (1/sr) for the cosine between the light's direction of
  /// travel and the direction toward the viewer; g = 0 gives 1/4π.
  static double hg_phase(double g, double cos_theta);

 private:
  /// One light volume per light (empty: no medium shadow work, or marched shadow rays).
  std::vector<std::shared_ptr<const LightVolume>> light_volumes_;
  dvec3 sigma_s_{0}, sigma_t_{0};  // per unit d̄, per channel
  bool grey_ = true;               // equal channels: one exp serves all three (bit-identical)
  // The light volumes hold τ for sigma_ref = the largest channel of σ_t; channel c is
  // τ · tau_ratio[c] (exactly τ for a grey medium).
  double sigma_ref_ = 0;
  dvec3 tau_ratio_{1};
  double max_tau_ = 0;  // −ln(min_transmittance): rays and shadow rays stop beyond it
};

}  // namespace shaft
