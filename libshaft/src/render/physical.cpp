// The physical reference (docs/model.md "Rendering: the physical reference"; docs/physical.md):
// single scattering in the dust grids with σ_s = density_scale·d̄, σ_a = absorption·d̄,
// a Henyey–Greenstein phase, and transmittance along the view ray and toward each light
// through the occluders (visibility.h) and the medium itself (a light volume or a march).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <glm/geometric.hpp>

#include "integrator_impl.h"
#include "shaft/core/error.h"

namespace shaft {
namespace {

constexpr double kPi = 3.14159265358979323846;

// ∫₀^Δ e^{−σ t} dt = (1 − e^{−σΔ})/σ, exact and without cancellation for small σΔ.
double segment_weight(double sigma_t, double delta) {
  const double x = sigma_t * delta;
  if (!(x > 1e-300)) return delta;
  return -std::expm1(-x) / sigma_t;
}

// Per channel. A grey medium (all channels equal) computes one channel and copies it:
// the same bits as three evaluations, for a third of the work.
dvec3 segment_weight(const dvec3& sigma_t, double delta, bool grey) {
  if (grey) return dvec3(segment_weight(sigma_t.x, delta));
  return {segment_weight(sigma_t.x, delta), segment_weight(sigma_t.y, delta), segment_weight(sigma_t.z, delta)};
}
dvec3 exp_neg(const dvec3& tau, bool grey) {
  if (grey) return dvec3(std::exp(-tau.x));
  return {std::exp(-tau.x), std::exp(-tau.y), std::exp(-tau.z)};
}
// T = e^{−τ}, 0 in a channel whose τ passed max_tau (the ray stopped there).
dvec3 transmittance(const dvec3& tau, double max_tau, bool grey) {
  dvec3 T = exp_neg(tau, grey);
  for (int c = 0; c < 3; ++c)
    if (tau[c] > max_tau) T[c] = 0.0;
  return T;
}
// True while some channel still carries light (τ ≤ max_tau).
bool live(const dvec3& tau, double max_tau) { return tau.x <= max_tau || tau.y <= max_tau || tau.z <= max_tau; }

}  // namespace

double Integrator::hg_phase(double g, double cos_theta) {
  const double denom = 1.0 + g * g - 2.0 * g * cos_theta;
  return (1.0 - g * g) / (4.0 * kPi * denom * std::sqrt(denom));
}

void build_physical(Integrator::Impl& impl, const ModelParams& model, const RenderParams& render,
                    const Medium& medium, const std::vector<LitLight>& lights, Progress* progress) {
  impl.sigma_s = model.density_scale;
  impl.sigma_t = model.density_scale + model.absorption;
  impl.grey = impl.sigma_s.x == impl.sigma_s.y && impl.sigma_s.y == impl.sigma_s.z &&
              impl.sigma_t.x == impl.sigma_t.y && impl.sigma_t.y == impl.sigma_t.z;
  impl.sigma_ref = std::max({impl.sigma_t.x, impl.sigma_t.y, impl.sigma_t.z});
  if (impl.sigma_ref > 0) impl.tau_ratio = impl.grey ? dvec3(1) : impl.sigma_t / impl.sigma_ref;
  // Rays stop where what lies behind can add at most min_transmittance of its radiance.
  impl.max_tau = render.min_transmittance > 0 ? -std::log(render.min_transmittance)
                                              : std::numeric_limits<double>::infinity();
  if (render.transmittance != LightTransmittance::kVolume || !(impl.sigma_ref > 0)) return;
  Progress& p = progress ? *progress : null_progress();
  LightVolumeOptions vo = light_volume_options(render, medium.info());
  vo.sigma_t = impl.sigma_ref;
  for (const auto& l : lights) impl.light_volumes.push_back(std::make_unique<LightVolume>(*l.model, medium, vo, p));
}

std::vector<std::string> Integrator::describe_transmittance() const {
  std::vector<std::string> out;
  if (model_.kind != ModelKind::kPhysical) return out;
  for (size_t i = 0; i < lights_.size(); ++i) {
    if (!(impl_->sigma_ref > 0)) out.push_back("no extinction: no medium shadow");
    else if (i < impl_->light_volumes.size()) out.push_back(impl_->light_volumes[i]->describe());
    else {
      char buf[96];
      std::snprintf(buf, sizeof buf, "marched shadow rays, step %g voxels", render_.light_volume_cell);
      out.push_back(buf);
    }
  }
  return out;
}

// Visits the segments [(k + jitter − ½)·h, (k + jitter + ½)·h] ∩ [0, t_end] that overlap the
// spans, once each, in order: f(t_mid, length) with t_mid the clipped segment's centre.
// The segments tile [0, t_end] (a homogeneous medium integrates exactly); density outside
// the spans is 0, so segments that meet no span are skipped. f returns false to stop.
template <class F>
void for_segments(const std::vector<Span>& spans, double h, double jitter, double t_end, F&& f) {
  const double inv = 1.0 / h;
  double next_k = -std::numeric_limits<double>::infinity();
  for (const Span& s : spans) {
    const double k0 = std::max(next_k, std::floor(s.t0 * inv - jitter - 0.5) + 1.0);
    const double k1 = std::ceil(std::min(s.t1, t_end) * inv - jitter + 0.5);
    for (double k = k0; k < k1; k += 1.0) {
      const double a = std::max(0.0, (k + jitter - 0.5) * h), b = std::min(t_end, (k + jitter + 0.5) * h);
      if (!(b > a)) continue;
      if (!f(0.5 * (a + b), b - a)) return;
    }
    next_k = std::max(next_k, k1);
  }
}

dvec3 Integrator::light_transmittance(State& st, size_t index, const dvec3& p, double jitter) const {
  if (model_.kind != ModelKind::kPhysical || !(impl_->sigma_ref > 0)) return dvec3(1.0);
  const bool grey = impl_->grey;
  if (index < impl_->light_volumes.size())
    return exp_neg(impl_->light_volumes[index]->optical_depth(p) * impl_->tau_ratio, grey);
  // March toward the light: the same exact segments as the view ray, every light_volume_cell voxels.
  const LightModel& l = *lights_[index].model;
  double dist = 0;
  const dvec3 to = l.to_light(p, dist);
  if (l.at_infinity()) {
    const MediumInfo& mi = medium_.info();
    dist = glm::length(p - 0.5 * (mi.world_min + mi.world_max)) + glm::length(mi.world_max - mi.world_min) + voxel_size_;
  }
  st.sampler->spans(p, to, 0.0, dist, st.shadow_spans);
  const bool trilinear = render_.filter == DensityFilter::kTrilinear;
  const dvec3 sigma_t = impl_->sigma_t;
  const double max_tau = impl_->max_tau;
  dvec3 tau(0);
  for_segments(st.shadow_spans, render_.light_volume_cell * voxel_size_, jitter, dist, [&](double t, double seg) {
    bool active = false;
    const float dv = st.sampler->density(p + t * to, trilinear, active);
    if (active) tau += sigma_t * double(dv) * seg;
    return live(tau, max_tau);
  });
  return transmittance(tau, max_tau, grey);
}

void Integrator::march_physical(State& st, const dvec3& o, const dvec3& d, double t_end, double jitter,
                                RayResult& out) const {
  out = RayResult{};
  st.sampler->spans(o, d, 0.0, t_end, st.spans);
  const bool trilinear = render_.filter == DensityFilter::kTrilinear;
  const dvec3 sigma_s = impl_->sigma_s, sigma_t = impl_->sigma_t;
  const double max_tau = impl_->max_tau;
  const bool grey = impl_->grey;
  const bool scatters = sigma_s.x > 0 || sigma_s.y > 0 || sigma_s.z > 0;
  // What does not change along the ray, per light, worked out once (the same values and
  // operations as per step, so the same bits): a directional light arrives with its power
  // from one direction, so its phase is the ray's; a trivial visibility is 1; a light
  // volume's transmittance needs only the lookup.
  struct RayLight {
    bool fixed = false;   // directional: `a` and `phase` hold for every point of the ray
    bool trivial = false;  // visibility is 1 everywhere
    const LightVolume* volume = nullptr;  // medium transmittance from this volume
    dvec3 a{0};
    double phase = 0;
  };
  constexpr size_t kRayLights = 8;  // lights beyond these work out every term per step
  RayLight rl[kRayLights];
  const RayLight kPerStep;  // nothing known ahead
  const bool medium_shadow = impl_->sigma_ref > 0;
  const size_t nfast = scatters ? std::min(lights_.size(), kRayLights) : 0;
  for (size_t i = 0; i < nfast; ++i) {
    const LitLight& l = lights_[i];
    RayLight& r = rl[i];
    r.trivial = l.visibility->trivial();
    if (medium_shadow && i < impl_->light_volumes.size()) r.volume = impl_->light_volumes[i].get();
    if (l.model->at_infinity() && l.model->light().type == LightType::kDirectional) {
      r.fixed = true;
      r.a = l.model->arriving(o);
      double dist = 0;
      r.phase = hg_phase(model_.g, glm::dot(l.model->to_light(o, dist), d));
    }
  }
  const dvec3 tau_ratio = impl_->tau_ratio;
  dvec3 tau(0);  // optical depth from the eye to the current segment's start, per channel
  dvec3 L(0);
  for_segments(st.spans, step_, jitter, t_end, [&](double t, double seg) {
    const dvec3 R = o + t * d;
    bool active = false;
    const double dbar = st.sampler->density(R, trilinear, active);
    if (!active) return true;
    ++out.steps;
    if (!(dbar > 0)) return true;
    const dvec3 st_local = sigma_t * dbar;
    if (scatters) {
      dvec3 Ls(0);
      for (size_t i = 0; i < lights_.size(); ++i) {
        const LitLight& l = lights_[i];
        const RayLight& r = i < nfast ? rl[i] : kPerStep;
        const dvec3 a = r.fixed ? r.a : l.model->arriving(R);
        if (a.x <= 0 && a.y <= 0 && a.z <= 0) continue;  // outside the cone: no shadow work
        const double v = r.trivial ? 1.0 : l.visibility->visible(R, st.stats.shadow_queries);
        if (!(v > 0)) continue;
        const dvec3 tl = !medium_shadow ? dvec3(1.0)
                         : r.volume     ? exp_neg(r.volume->optical_depth(R) * tau_ratio, grey)
                                        : light_transmittance(st, i, R, jitter);
        if (!(tl.x > 0 || tl.y > 0 || tl.z > 0)) continue;
        double phase = r.phase;
        if (!r.fixed) {
          double dist = 0;
          phase = hg_phase(model_.g, glm::dot(l.model->to_light(R, dist), d));
        }
        Ls += a * (v * tl * phase);
      }
      // The segment's own attenuation integrated exactly: T(start)·(1 − e^{−σ_t seg})/σ_t,
      // per channel; a channel whose ray has stopped (τ > max_tau) adds nothing more.
      dvec3 f = exp_neg(tau, grey) * sigma_s * dbar * segment_weight(st_local, seg, grey);
      for (int c = 0; c < 3; ++c)
        if (tau[c] > max_tau) f[c] = 0.0;
      L += Ls * f;
    }
    tau += st_local * seg;
    return live(tau, max_tau);
  });
  out.io = L;
  out.transmittance = transmittance(tau, max_tau, grey);
  st.stats.steps += out.steps;
}

}  // namespace shaft
