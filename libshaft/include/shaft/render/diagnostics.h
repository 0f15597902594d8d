// Checks that catch a black or unreadable picture before it is rendered: does a light reach
// any dust, and how much of the light does the physical medium let through, and the
// warnings that say what to change (docs/render.md "Warnings").
#pragma once

#include <string>
#include <vector>

#include "shaft/render/medium.h"
#include "shaft/render/scene.h"

namespace shaft {

/// What a light's rays meet in the dust, from a fixed, deterministic bundle of rays:
/// directions in the spot's cone (or toward the volume's bounding sphere for a point light,
/// whichever is narrower), parallel rays over the volume for a directional light.
/// Occluders are not considered (their shadow shows in the image).
struct LightReach {
  int rays = 0;           ///< rays traced
  int rays_in_dust = 0;   ///< rays that met an active voxel of positive density
  /// Rays that crossed leaves a clipped load did not read (render.load_clip): they count
  /// neither as in the dust nor toward the depth.
  int rays_unread = 0;
  /// Median over those rays of the optical depth ∫ σ_t ds across the whole dust along the
  /// ray, σ_t = (density_scale + absorption)·d̄ (the physical model's medium; d̄ unclamped;
  /// the largest channel of a coloured medium).
  double median_optical_depth = 0;
};
LightReach light_reach(const Light& light, const Medium& medium, const ModelParams& model);

/// Above this median optical depth across the dust toward a light, the physical model's
/// medium lets less than e^-8 = 0.03 % of the light through to the far side: the warning
/// suggests a density_scale for an optical depth of 2 (13 % through).
constexpr double kThickOpticalDepth = 8.0;

/// The warnings that say, before the render, why its picture would be black or unreadable:
/// a light of intensity or colour 0, a light that reaches no dust, a physical medium too
/// thick toward a light (kThickOpticalDepth). One line each, starting "warning: ".
std::vector<std::string> render_warnings(const Scene& scene, const Medium& medium);

}  // namespace shaft
