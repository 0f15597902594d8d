// Shadowing of one light by the scene's occluders (docs/model.md "Shadowing"): a light-space
// shadow map (Dobashi et al. 2000 / the NVIDIA volume-light sample) filtered with PCF, an
// exact Embree occlusion query per lookup, or nothing when no geometry casts shadows.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "shaft/core/progress.h"
#include "shaft/render/geometry.h"
#include "shaft/render/lights.h"
#include "shaft/render/scene.h"

namespace shaft {

class Visibility {
 public:
  virtual ~Visibility() = default;
  /// Fraction in [0, 1] of the light that reaches p. `queries` counts Embree rays cast.
  virtual double visible(const dvec3& p, uint64_t& queries) const = 0;
  /// Conservative: true only when no point within `radius` of p receives any light (so
  /// neither I_o at R_i nor I_s at any neighbour C_i can be non-zero). Shadow maps answer
  /// from a max-filtered depth image; other modes say false.
  virtual bool dark_within(const dvec3& /*p*/, double /*radius*/) const { return false; }
  /// Conservative, for a whole segment a–b: true only when dark_within(p, radius) would hold
  /// for every point p of it (so a march may skip its samples without testing each).
  virtual bool dark_along(const dvec3& /*a*/, const dvec3& /*b*/, double /*radius*/) const { return false; }
  /// A hint that visible(p) follows soon: shadow maps start loading its texels.
  virtual void prefetch(const dvec3& /*p*/) const {}
  /// True when this visibility does no work (always 1).
  virtual bool trivial() const { return false; }
  /// A short description for the log ("shadow map 1024² perspective", "exact", "none").
  virtual std::string describe() const = 0;
};

struct VisibilityOptions {
  ShadowMode mode = ShadowMode::kShadowMap;
  int map_size = 1024;
  int pcf = 1;
  /// Region the lookups fall in (the volume bounds dilated by the neighbour radius):
  /// a directional light's orthographic map covers it.
  dvec3 region_min{-1}, region_max{1};
  /// Where the active voxels are: true when the ray o + t·d, t ∈ [0, tmax] (|d| = 1), meets
  /// an active leaf (Medium::Sampler::spans); `active_voxel`: a point of the ray found inside
  /// an active voxel. When set, a directional light's map is fitted to the clusters it finds
  /// (docs/render.md "Shadow modes"); called from one thread.
  std::function<bool(const dvec3& o, const dvec3& d, double tmax, bool& active_voxel)> probe;
  /// The grid's voxel size (world units) and how far region_min/max dilate the bounds.
  double voxel_size = 0, dilate = 0;
  /// Largest radius dark_within() is asked about (world units): the neighbour reach.
  double reach = 0;
  /// False when the model never asks dark_within() or dark_along() (the physical model):
  /// the maps then build no max filter or pyramid for them (they answer "not dark").
  bool dark_tests = true;
  /// Ray offset (world units) that avoids self-intersection.
  double epsilon = 1e-5;
  /// The active clusters found by the probe, per light frame, kept for copies of these
  /// options (fit_key and the map it keys probe the same rays); null: probe every time.
  std::shared_ptr<struct FitMemo> fit_memo;
};

/// A memo for VisibilityOptions::fit_memo (one frame's lights; thread-safe).
std::shared_ptr<FitMemo> make_fit_memo();

/// The visibility of `light`. No casters or mode none: a trivial one. Shadow maps are
/// rendered here (in parallel, deterministic), reporting through `progress`.
std::unique_ptr<Visibility> make_visibility(const Geometry& geometry, const LightModel& light,
                                            const VisibilityOptions& options, Progress& progress);

/// What the map of `light` is fitted to beyond `options`' numbers (the active clusters a
/// directional light's map tiles), as text: part of RenderCache's key, so that a sequence
/// whose dust moves inside fixed bounds never reuses a map fitted to another frame.
std::string fit_key(const Geometry& geometry, const LightModel& light, const VisibilityOptions& options);

}  // namespace shaft
