// The march of one camera ray through the dust: the interface both models implement,
// built by make_integrator from model.name. paper_model.h: the paper's model (docs/model.md
// "Rendering: the paper's model"; Eq. 1, neighbour particles, Sun05 I_s); physical_model.h:
// single scattering with extinction (docs/physical.md).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/io/frame.h"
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
    steps += o.steps;
    shadow_queries += o.shadow_queries;
    neighbours += o.neighbours;
    segment_queries += o.segment_queries;
    cached_voxels += o.cached_voxels;
  }
  /// Adds these counters to the frame's statistics (io/frame.h), which report them.
  void add_to(RenderStats& stats) const {
    stats.steps += steps;
    stats.shadow_queries += shadow_queries;
    stats.neighbours += neighbours;
    stats.segment_queries += segment_queries;
    stats.cached_voxels += cached_voxels;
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

/// The march of one model. One virtual call per camera ray (march) or surface point
/// (light_transmittance); the march's steps run inside the model's own final class.
class Integrator {
 public:
  virtual ~Integrator();
  Integrator(const Integrator&) = delete;
  Integrator& operator=(const Integrator&) = delete;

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

  /// Marches o + t·d (|d| = 1) over t ∈ [0, t_end) with the lattice t_k = (k + jitter)·Δ.
  virtual void march(State& state, const dvec3& o, const dvec3& d, double t_end, double jitter,
                     RayResult& out) const = 0;

  /// The medium's transmittance from p toward light `index`, per channel: what surfaces are
  /// lit through. 1 in a model without medium shadow (the paper's).
  virtual dvec3 light_transmittance(State& state, size_t index, const dvec3& p, double jitter) const;

  /// One line per light on how the medium shadows it (empty in a model without medium shadow).
  virtual std::vector<std::string> describe_transmittance() const;

  /// Step Δ in world units.
  double step() const { return step_; }
  /// The particle cell in world units.
  double unit() const { return unit_; }

 protected:
  /// `density_limit`: the sampler's clamp of d̄ (1 for the paper's model, none for physical).
  Integrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
             std::vector<LitLight> lights, float density_limit);

  ModelParams model_;
  RenderParams render_;
  const Medium& medium_;
  std::vector<LitLight> lights_;
  double voxel_size_, step_;
  double unit_ = 0, unit_voxels_ = 1;  // the particle cell: world units, voxels
  float density_limit_ = 1.f;
};

class LightCache;   // render.light_cache's per-voxel diffuse I_s (paper_model.cpp)
class LightVolume;  // light_volume.h

/// What an integrator built from the medium and the lights that a later integrator of the
/// same inputs may take over (render.h's RenderCache keeps it across renders): the paper
/// model's light cache (render.light_cache: its entries are pure functions of their voxel,
/// not of the camera) and the physical model's light volumes. The caller empties a part
/// whenever what built it changed (RenderCache: the keys in render.cpp); an integrator
/// takes a part that is there and stores the one it builds.
struct IntegratorKeep {
  std::shared_ptr<LightCache> light_cache;
  std::vector<std::shared_ptr<const LightVolume>> light_volumes;  ///< one per lit light
  size_t light_cache_reused = 0, light_volumes_reused = 0;        ///< renders that took one over
};

/// The bytes a light cache holds (its blocks of 8³ voxels × 16 nodes).
double light_cache_bytes(const LightCache& cache);

/// The integrator of scene model `model.kind` (model.name): the paper's model or the
/// physical one. The physical model's light volumes are built here (reporting through
/// `progress`). `occluders`: the scene's geometry, whose shadow casters block the segment
/// R_i → C_i of a neighbour particle (model.neighbour_occlusion); null: nothing blocks it.
/// `keep`: the light cache or light volumes to take over and where to store new ones (null:
/// built for this integrator alone).
std::unique_ptr<Integrator> make_integrator(const ModelParams& model, const RenderParams& render,
                                            const Medium& medium, std::vector<LitLight> lights,
                                            Progress* progress = nullptr, const Geometry* occluders = nullptr,
                                            IntegratorKeep* keep = nullptr);

}  // namespace shaft
