// The paper's model along one camera ray (docs/model.md "Rendering: the paper's model";
// paper §4 steps 3.1–3.6, Eq. 1, 3–5, 9). docs/render.md derives and documents the clamps.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/render/geometry.h"
#include "shaft/render/lights.h"
#include "shaft/render/medium.h"
#include "shaft/render/scene.h"
#include "shaft/render/visibility.h"

namespace shaft {

/// Counters of one thread's work (summed after the render; never part of the image).
struct MarchStats {
  uint64_t steps = 0;           ///< march samples evaluated: active, and not provably dark when render.skip_dark
  uint64_t shadow_queries = 0;  ///< Embree rays cast for visibility
  uint64_t neighbours = 0;      ///< neighbour particles evaluated (I_s)
  uint64_t segment_queries = 0; ///< Embree rays R_i → C_i (neighbour occlusion by walls)
  uint64_t cached_voxels = 0;   ///< render.light_cache: voxels whose light was computed (once each)
  void add(const MarchStats& o) {
    cached_voxels += o.cached_voxels;
    steps += o.steps;
    shadow_queries += o.shadow_queries;
    neighbours += o.neighbours;
    segment_queries += o.segment_queries;
  }
};

/// What one ray gathers: Eq. 1 summed over the march, split into its two terms; in the
/// physical model `io` is the single-scattered radiance and `is` stays 0.
struct RayResult {
  dvec3 io{0};       ///< Σ I_o·Δ (physical: Σ T·σ_s·p·E·T_light·(1 − e^{−σ_t Δ})/σ_t)
  dvec3 is{0};       ///< Σ (1 − (1 − d̄)^0.4)·I_s·Δ
  dvec3 transmittance{1};    ///< physical: of the medium up to t_end, per channel (what a surface behind is seen through)
  uint32_t steps = 0;
};

/// The particle cell in world units (docs/model.md "Units and spaces"): model.unit, else the
/// value the grid records, else its voxel size.
double particle_unit(const ModelParams& model, const MediumInfo& info);

/// The radius around a sample within which its I_o and I_s can gather light, world units:
/// the neighbour distance k_c·unit (with 1% margin) when I_s is on, plus one voxel for the
/// trilinear kernel. Samples farther than this from a light's reach see none of it.
double neighbour_reach(const ModelParams& model, double voxel_size, double unit);

/// One light with its shadowing.
struct LitLight {
  const LightModel* model;
  const Visibility* visibility;
};

class Integrator {
 public:
  /// The physical model's light volumes are built here (reporting through `progress`).
  /// `occluders`: the scene's geometry, whose shadow casters block the segment R_i → C_i
  /// of a neighbour particle (model.neighbour_occlusion); null: nothing blocks it.
  Integrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
             std::vector<LitLight> lights, Progress* progress = nullptr, const Geometry* occluders = nullptr);
  ~Integrator();

  /// Per-thread state: the medium's accessors and scratch buffers.
  struct State {
    std::unique_ptr<Medium::Sampler> sampler;
    std::vector<Span> spans, shadow_spans;
    MarchStats stats;
    /// render.light_cache: the blocks of the cache this thread used last (direct-mapped by
    /// block coordinate; the cache itself is shared by all threads).
    struct CacheSlot {
      glm::ivec3 key{0};
      void* block = nullptr;
    };
    CacheSlot cache_slots[8];
  };
  State make_state() const;

  /// Marches o + t·d (|d| = 1) over t ∈ [0, t_end): samples t_k = (k + jitter)·Δ, k ≥ 0,
  /// restricted to active leaf nodes ∩ the lights' reach dilated by the neighbour radius.
  void march(State& state, const dvec3& o, const dvec3& d, double t_end, double jitter, RayResult& out) const;
  /// The physical model's march (march() dispatches to it): midpoint segments of length Δ
  /// at t_k = (k + jitter)·Δ over every active span, each integrated exactly for its
  /// constant density; stops once the transmittance is below render.min_transmittance.
  void march_physical(State& state, const dvec3& o, const dvec3& d, double t_end, double jitter,
                      RayResult& out) const;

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

  /// Step Δ in world units.
  double step() const { return step_; }
  /// The particle cell in world units.
  double unit() const { return unit_; }
  /// True when the neighbour segment R → C needs an occlusion test near p (some shadow
  /// caster lies within the neighbour reach of p; conservative). Exposed for tests.
  bool walls_near(const dvec3& p) const;

  /// Physical model: the medium's transmittance from p toward light `index`, per channel (1
  /// in the paper's model, which has no medium shadow). Surfaces use it for their lighting.
  dvec3 light_transmittance(State& state, size_t index, const dvec3& p, double jitter) const;

  /// Henyey–Greenstein phase function (1/sr) for the cosine between the light's direction of
  /// travel and the direction toward the viewer; g = 0 gives 1/4π.
  static double hg_phase(double g, double cos_theta);

  /// One line per light on how the medium shadows it (empty in the paper's model).
  std::vector<std::string> describe_transmittance() const;

  struct Impl;

 private:
  /// Which of a sample's terms to gather (bit flags): I_o, its io_weight factor, the
  /// diffuse and the specular I_s. `weight`, when given, receives Eq. 1's w(d̄).
  enum Terms : unsigned { kIo = 1, kIoWeight = 2, kDiffuse = 4, kSpecular = 8, kAll = 15 };
  void gather(State& state, const dvec3& R, double dbar, dvec3& io, dvec3& is, const dvec3& ray_dir,
              unsigned terms, double* weight = nullptr) const;
  /// render.light_cache: the diffuse I_s of voxel v for d̄ node e (1 … 8), computed on
  /// first use.
  void cached_light(State& state, const glm::ivec3& v, int e, float* out) const;

  ModelParams model_;
  RenderParams render_;
  const Medium& medium_;
  std::vector<LitLight> lights_;
  double voxel_size_, step_, reach_;
  double unit_ = 0, unit_voxels_ = 1;  // the particle cell: world units, voxels
  bool has_boundary_ = false;         // the grid records a soft boundary: the constant I_o fades with it
  const Geometry* occluders_ = nullptr;
  std::unique_ptr<Impl> impl_;
};

}  // namespace shaft
