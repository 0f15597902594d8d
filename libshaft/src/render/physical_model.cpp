#include "shaft/render/physical_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "shaft/core/math.h"

namespace shaft {
namespace {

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

double PhysicalIntegrator::hg_phase(double g, double cos_theta) {
  const double denom = 1.0 + g * g - 2.0 * g * cos_theta;
  return (1.0 - g * g) / (4.0 * kPi * denom * std::sqrt(denom));
}

PhysicalIntegrator::PhysicalIntegrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                                       std::vector<LitLight> lights, Progress* progress, IntegratorKeep* keep)
    // The physical model reads densities as they are (a fog grid from elsewhere may exceed 1).
    : Integrator(model, render, medium, std::move(lights), std::numeric_limits<float>::max()) {
  sigma_s_ = model_.density_scale;
  sigma_t_ = model_.density_scale + model_.absorption;
  grey_ = sigma_s_.x == sigma_s_.y && sigma_s_.y == sigma_s_.z && sigma_t_.x == sigma_t_.y && sigma_t_.y == sigma_t_.z;
  sigma_ref_ = std::max({sigma_t_.x, sigma_t_.y, sigma_t_.z});
  if (sigma_ref_ > 0) tau_ratio_ = grey_ ? dvec3(1) : sigma_t_ / sigma_ref_;
  // Rays stop where what lies behind can add at most min_transmittance of its radiance.
  max_tau_ = render_.min_transmittance > 0 ? -std::log(render_.min_transmittance)
                                           : std::numeric_limits<double>::infinity();
  if (render_.transmittance != LightTransmittance::kVolume || !(sigma_ref_ > 0)) return;
  Progress& p = progress ? *progress : null_progress();
  LightVolumeOptions vo = light_volume_options(render_, medium_.info());
  vo.sigma_t = sigma_ref_;
  if (keep && !keep->light_volumes.empty() && keep->light_volumes.size() == lights_.size()) {
    light_volumes_ = keep->light_volumes;
    ++keep->light_volumes_reused;
    return;
  }
  for (const auto& l : lights_) light_volumes_.push_back(std::make_shared<const LightVolume>(*l.model, medium_, vo, p));
  if (keep) keep->light_volumes = light_volumes_;
}

PhysicalIntegrator::~PhysicalIntegrator() = default;

std::vector<std::string> PhysicalIntegrator::describe_transmittance() const {
  std::vector<std::string> out;
  for (size_t i = 0; i < lights_.size(); ++i) {
    if (!(sigma_ref_ > 0)) out.push_back("no extinction: no medium shadow");
    else if (i < light_volumes_.size()) out.push_back(light_volumes_[i]->describe());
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

dvec3 PhysicalIntegrator::light_transmittance(State& st, size_t index, const dvec3& p, double jitter) const {
  if (!(sigma_ref_ > 0)) return dvec3(1.0);
  const bool grey = grey_;
  if (index < light_volumes_.size())
    return exp_neg(light_volumes_[index]->optical_depth(p) * tau_ratio_, grey);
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
  const dvec3 sigma_t = sigma_t_;
  const double max_tau = max_tau_;
  dvec3 tau(0);
  for_segments(st.shadow_spans, render_.light_volume_cell * voxel_size_, jitter, dist, [&](double t, double seg) {
    bool active = false;
    const float dv = st.sampler->density(p + t * to, trilinear, active);
    if (active) tau += sigma_t * double(dv) * seg;
    return live(tau, max_tau);
  });
  return transmittance(tau, max_tau, grey);
}

void PhysicalIntegrator::march(State& st, const dvec3& o, const dvec3& d, double t_end, double jitter,
                               RayResult& out) const {
  out = RayResult{};
  st.sampler->spans(o, d, 0.0, t_end, st.spans);
  const bool trilinear = render_.filter == DensityFilter::kTrilinear;
  const dvec3 sigma_s = sigma_s_, sigma_t = sigma_t_;
  const double max_tau = max_tau_;
  const bool grey = grey_;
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
  const bool medium_shadow = sigma_ref_ > 0;
  const size_t nfast = scatters ? std::min(lights_.size(), kRayLights) : 0;
  for (size_t i = 0; i < nfast; ++i) {
    const LitLight& l = lights_[i];
    RayLight& r = rl[i];
    r.trivial = l.visibility->trivial();
    if (medium_shadow && i < light_volumes_.size()) r.volume = light_volumes_[i].get();
    if (l.model->at_infinity() && l.model->light().type == LightType::kDirectional) {
      r.fixed = true;
      r.a = l.model->arriving(o);
      double dist = 0;
      r.phase = hg_phase(model_.g, glm::dot(l.model->to_light(o, dist), d));
    }
  }
  const dvec3 tau_ratio = tau_ratio_;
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
                                        : PhysicalIntegrator::light_transmittance(st, i, R, jitter);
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
