// The paper's model along one camera ray (docs/model.md "Rendering: the paper's model";
// paper §4 steps 3.1–3.6, Eq. 1, 3–5, 9). docs/render.md derives and documents the clamps.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "shaft/render/integrator.h"
#include "shaft/sun05/sun05.h"

namespace shaft {

class OccluderGrid;  // where shadow casters lie near the dust (paper_model.cpp)

class PaperIntegrator final : public Integrator {
 public:
  /// `occluders`: the scene's geometry, whose shadow casters block the segment R_i → C_i
  /// of a neighbour particle (model.neighbour_occlusion); null: nothing blocks it.
  /// `keep`: render.light_cache's cache is taken from it when there, else made and stored in it.
  PaperIntegrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                  std::vector<LitLight> lights, const Geometry* occluders = nullptr, IntegratorKeep* keep = nullptr);
  ~PaperIntegrator() override;

  /// Samples t_k = (k + jitter)·Δ, k ≥ 0, restricted to active leaf nodes ∩ the lights'
  /// reach dilated by the neighbour radius; provably dark samples are skipped unlooked-up.
  void march(State& state, const dvec3& o, const dvec3& d, double t_end, double jitter,
             RayResult& out) const override;

  /// Light scattered by one sample at R with density d̄ (exposed for tests):
  /// I_o (with visibility, times io_gain) and I_s (Eq. 8/9 averaged over the neighbours).
  /// `ray_dir`: the camera ray's unit direction, which the specular term (k_s > 0) mirrors
  /// about the particle's facing; (0,0,0) leaves the specular term out.
  void sample(State& state, const dvec3& R, float dbar, dvec3& io, dvec3& is,
              const dvec3& ray_dir = dvec3(0)) const;
  /// What the march adds for a sample at R with density d̄: sample(), or with
  /// render.light_cache R's I_o and specular term plus the diffuse I_s of R's voxel,
  /// interpolated between d̄ nodes computed once per voxel on first use by any thread (a
  /// pure function of the voxel, so the image does not depend on the order). Exposed for
  /// tests.
  void shade(State& state, const dvec3& R, float dbar, dvec3& io, dvec3& is, const dvec3& ray_dir) const;

  /// True when the neighbour segment R → C needs an occlusion test near p (some shadow
  /// caster lies within the neighbour reach of p; conservative). Exposed for tests.
  bool walls_near(const dvec3& p) const;

 private:
  /// Which of a sample's terms to gather (bit flags): I_o, its io_weight factor, the
  /// diffuse and the specular I_s. `weight`, when given, receives Eq. 1's w(d̄).
  enum Terms : unsigned { kIo = 1, kIoWeight = 2, kDiffuse = 4, kSpecular = 8, kAll = 15 };
  void gather(State& state, const dvec3& R, double dbar, dvec3& io, dvec3& is, const dvec3& ray_dir,
              unsigned terms, double* weight = nullptr) const;
  /// render.light_cache: the diffuse I_s of voxel v for d̄ node e (1 … 8), computed on
  /// first use.
  void cached_light(State& state, const glm::ivec3& v, int e, float* out) const;
  double surface_lp(double k_d, double beta, double T_sp, double D_sp, double cos_s) const {
    return sun_->surface_radiance(1.0, k_d, beta, T_sp, D_sp, cos_s).total();
  }

  double reach_;
  bool radiometric_ = false;  ///< model.units radiometric: both terms times sigma_ref_ · d̄/io_reference
  dvec3 sigma_ref_{1.0};      ///< σ_s(io_reference)/(4π), per channel
  bool has_boundary_ = false;  // the grid records a soft boundary: the constant I_o fades with it
  const Geometry* occluders_ = nullptr;
  /// Built only when the I_s term is on (table mode builds its tables on first use).
  std::optional<sun05::Evaluator> sun_;
  /// render.light_cache "voxels": null when off (shared with an IntegratorKeep).
  std::shared_ptr<LightCache> light_cache_;
  /// Where the neighbour segment R → C needs an occlusion test (null: nowhere).
  std::unique_ptr<OccluderGrid> walls_;
};

}  // namespace shaft
