#include "shaft/render/integrator.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>

#include "integrator_impl.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

// The 26 cells around a voxel: the k-th neighbour particle (k ≥ 1) takes its direction
// from one of them, picked by a hash of (voxel, k) alone (docs/model.md step 3: "a deterministic
// neighbouring cell"). The choice is part of the model, like the grids, so render.seed,
// which moves only the samples, leaves it alone: renders with different seeds are
// independent estimates of one answer (docs/trade.md measures the reference that way).
glm::ivec3 neighbour_cell(const glm::ivec3& voxel, int k) {
  if (k == 0) return {0, 0, 0};
  const uint64_t h = cell_hash(hash_words(pack_coord(voxel.x, voxel.y, voxel.z), uint64_t(k)), Channel::kNeighbour, 0);
  int idx = int(h % 26);
  if (idx >= 13) ++idx;  // skip the centre (index 13 of the 3×3×3 block)
  return {idx % 3 - 1, (idx / 3) % 3 - 1, idx / 9 - 1};
}

}  // namespace

double neighbour_reach(const ModelParams& model, double voxel_size) {
  return (needs_direction(model) ? model.k_c : 0.0) * voxel_size * 1.01 + voxel_size;
}

Integrator::Integrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                       std::vector<LitLight> lights, Progress* progress)
    : model_(model),
      render_(render),
      medium_(medium),
      lights_(std::move(lights)),
      voxel_size_(medium.info().voxel_size),
      step_(render.step_voxels * medium.info().voxel_size),
      impl_(std::make_unique<Impl>(needs_direction(model), render.sun05)) {
  reach_ = neighbour_reach(model_, voxel_size_);
  if (model_.kind == ModelKind::kPhysical) build_physical(*impl_, model_, render_, medium_, lights_, progress);
}

Integrator::~Integrator() = default;

Integrator::State Integrator::make_state() const {
  State s;
  // The physical model reads densities as they are (a fog grid from elsewhere may exceed 1).
  s.sampler = medium_.make_sampler(model_.kind == ModelKind::kPhysical ? std::numeric_limits<float>::max() : 1.f);
  return s;
}

void Integrator::sample(State& st, const dvec3& R, float dbar_f, dvec3& io, dvec3& is) const {
  const double dbar = dbar_f;
  io = dvec3(0);
  is = dvec3(0);
  // Model only what the scene requires: where every light is shadowed within the
  // neighbour reach, neither I_o nor any I_s can be non-zero (exactly: same image).
  if (render_.skip_dark) {
    bool all_dark = true;
    for (const auto& l : lights_) all_dark = all_dark && l.visibility->dark_within(R, reach_);
    if (all_dark) return;
  }
  // Step 2: I_o, the light arriving at R_i with its visibility.
  for (const auto& l : lights_) {
    if (!(model_.io_gain > 0)) break;  // I_o is off: no light or shadow work for it
    const dvec3 a = l.model->arriving(R);
    if (a.x <= 0 && a.y <= 0 && a.z <= 0) continue;  // outside the cone: no shadow work
    const double v = l.visibility->visible(R, st.stats.shadow_queries);
    io += a * v;
  }
  io *= model_.io_gain;

  // Eq. 1 weight first: with d̄ = 0 it is exactly 0 and I_s is never evaluated.
  const double w = 1.0 - std::pow(1.0 - dbar, model_.exponent);
  if (!(w > 0) || !(model_.is_gain > 0)) return;

  // Step 3: the neighbour particle C_i = R_i + D_i·dir(R_i), D_i = k_c (1 − d̄) voxels (Eq. 3–4).
  const double D_vox = model_.k_c * (1.0 - dbar);
  const double D_i = D_vox * voxel_size_;
  // β = ((1 − d̄) + c1)·c2 per voxel (Eq. 5), in 1/world unit for Sun's formulas.
  const double beta_vox = ((1.0 - dbar) + model_.c1) * model_.c2;
  const double beta = beta_vox / voxel_size_;
  const glm::ivec3 voxel = st.sampler->voxel(R);
  const int n = model_.neighbours;
  for (int k = 0; k < n; ++k) {
    const dvec3 dir = st.sampler->direction(R, neighbour_cell(voxel, k));
    if (dir.x == 0 && dir.y == 0 && dir.z == 0) continue;  // "no direction": no particle
    ++st.stats.neighbours;
    const dvec3 C = R + D_i * dir;
    const dvec3 facing = -dir;  // n = normalize(R_i − C_i), well defined also as D_i → 0
    for (const auto& l : lights_) {
      const double prof = l.model->profile(C);
      if (!(prof > 0)) continue;
      const double vis = l.visibility->visible(C, st.stats.shadow_queries);
      if (!(vis > 0)) continue;
      double D_sp = 0;
      const dvec3 to = l.model->to_light(C, D_sp);
      if (l.model->at_infinity()) D_sp = l.model->light().distance;
      // T_sp: the paper's App. A form d̄ / |C_i − R_i| (in voxels, the paper's unit space),
      // or Sun's physical β·D_sp; clamped because the paper form diverges (docs/render.md).
      double T_sp = model_.t_sp == TspForm::kPaper ? (D_vox > 0 ? dbar / D_vox : model_.t_sp_max)
                                                   : beta * D_sp;
      T_sp = std::clamp(T_sp, model_.t_sp_min, model_.t_sp_max);
      const double cos_s = std::clamp(glm::dot(facing, to), -1.0, 1.0);
      // Eq. 9 with I0 = cone profile × V(C_i) (no distance falloff: Eq. 9 has its own 1/D_sp²).
      const double Lp = impl_->Lp(model_.k_d, beta, T_sp, D_sp, cos_s);
      if (std::isfinite(Lp)) is += l.model->power() * (prof * vis * Lp);
    }
  }
  is *= model_.is_gain * w / double(n);
}

void Integrator::march(State& st, const dvec3& o, const dvec3& d, double t_end, double jitter,
                       RayResult& out) const {
  if (model_.kind == ModelKind::kPhysical) return march_physical(st, o, d, t_end, jitter, out);
  out = RayResult{};
  // The lights' reach along the ray: the hull of each light's (dilated) interval.
  double lit0 = 0, lit1 = t_end;
  {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& l : lights_) {
      double a = 0, b = t_end;
      if (l.model->clip(o, d, reach_, a, b)) {
        lo = std::min(lo, a);
        hi = std::max(hi, b);
      }
    }
    if (!(hi > lo)) return;
    lit0 = std::max(0.0, lo);
    lit1 = std::min(t_end, hi);
    if (!(lit1 > lit0)) return;
  }
  st.sampler->spans(o, d, lit0, lit1, st.spans);
  const bool trilinear = render_.filter == DensityFilter::kTrilinear;
  const double inv = 1.0 / step_;
  for (const Span& s : st.spans) {
    // Lattice points t_k = (k + jitter)·Δ inside [t0, t1).
    const double k0 = std::ceil(s.t0 * inv - jitter), k1 = std::ceil(s.t1 * inv - jitter);
    for (double k = std::max(0.0, k0); k < k1; k += 1.0) {
      const double t = (k + jitter) * step_;
      const dvec3 R = o + t * d;
      bool active = false;
      const float dbar = st.sampler->density(R, trilinear, active);
      if (!active) continue;
      ++out.steps;
      dvec3 io, is;
      sample(st, R, dbar, io, is);
      out.io += io * step_;  // Eq. 1 × Δ: a Riemann sum that converges as Δ → 0
      out.is += is * step_;
    }
  }
  st.stats.steps += out.steps;
}

}  // namespace shaft
