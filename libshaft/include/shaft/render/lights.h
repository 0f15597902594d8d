// Light arriving at a point: cone profile, distance falloff, colour (docs/model.md step 2),
// and the region a light can reach, for "model only what the scene requires".
#pragma once

#include <glm/vec3.hpp>

#include "shaft/render/scene.h"

namespace shaft {

class LightModel {
 public:
  /// `r_min`: distances are clamped to at least this (world units), so that a light inside
  /// the dust (D_sp → 0) stays finite: the light is treated as a ball of that radius.
  LightModel(const Light& light, double r_min);

  const Light& light() const { return light_; }
  bool at_infinity() const { return light_.type == LightType::kDirectional; }
  /// colour · intensity.
  const dvec3& power() const { return power_; }
  /// Unit vector from p toward the light; `distance` = |light − p| (clamped to r_min;
  /// infinity for a directional light).
  dvec3 to_light(const dvec3& p, double& distance) const;
  /// Spot cone profile at p in [0, 1]: 1 inside cone_angle − soft_edge, a smoothstep to 0
  /// at cone_angle, times cos(angle to the axis) when `axis_cosine` is set. 1 for point and
  /// directional lights.
  double profile(const dvec3& p) const;
  /// power · profile · falloff (1/r², none for directional): what I_o uses (no visibility).
  dvec3 arriving(const dvec3& p) const;
  /// The part [t0, t1] of the ray o + t·d (|d| = 1) inside the region this light reaches,
  /// dilated by `dilate` world units. Returns false when empty. Point and directional
  /// lights reach everywhere.
  bool clip(const dvec3& o, const dvec3& d, double dilate, double& t0, double& t1) const;

 private:
  Light light_;
  dvec3 power_;
  double r_min_;
  double cos_outer_, cos_inner_;
};

}  // namespace shaft
