// Internal to the render stage: the lights with their shadowing (shadow maps, the options
// they are built with and the key of what they depend on), and the shutter slices of an
// open shutter during which a keyed light or geometry item moves (render.shutter_slices).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/render/geometry.h"
#include "shaft/render/integrator.h"
#include "shaft/render/lights.h"
#include "shaft/render/medium.h"
#include "shaft/render/scene.h"
#include "shaft/render/visibility.h"

namespace shaft {
namespace detail {

/// The lights with their shadowing, built once per render (shadow maps are rendered here).
struct LightRig {
  std::vector<std::unique_ptr<LightModel>> models;
  std::vector<std::unique_ptr<Visibility>> visibility;
  std::vector<LitLight> lit;
};

/// The options every light's visibility is built with; the probe reads the medium's active
/// leaves (Sampler::spans) so that a directional light's map fits the active clusters.
VisibilityOptions visibility_options(const Scene& scene, const Medium& medium, double eps);

/// The non-ambient lights of `scene` with their visibility through `geometry`; one line per
/// light into `descriptions`.
LightRig build_lights(const Scene& scene, const Medium& medium, const Geometry& geometry, const VisibilityOptions& vo,
                      Progress& progress, std::vector<std::string>& descriptions);

/// What the shadowing of the lights depends on, as text (RenderCache's key).
std::string rig_key(const Scene& scene, const Medium& medium, const Geometry& geometry, double eps,
                    const VisibilityOptions& vo);

/// Σ colour · intensity of the ambient lights: the uniform sky's radiance.
dvec3 sky_radiance(const std::vector<Light>& lights);

/// The centre of slice k of n over the open shutter, frames from the frame.
double slice_time(const Camera& c, int k, int n);

/// True when a keyed geometry item is elsewhere at a centre of the n slices than at the frame.
bool geometry_moves(const Scene& scene, int n);

/// One slice of an open shutter: the geometry (own when it moves over the shutter, else
/// null: the frame's), the lights with their shadowing and the integrator, and the sky, at
/// the slice's time.
struct ShutterSlice {
  std::unique_ptr<Geometry> geometry;
  LightRig rig;
  std::unique_ptr<Integrator> model;
  dvec3 sky{0};
};

/// The n slices of the scene's open shutter (`frame_geometry`: the geometry at the frame,
/// which slices share unless the geometry moves). Slice 1's light lines into `descriptions`.
std::vector<ShutterSlice> build_slices(const Scene& scene, const Medium& medium, const Geometry& frame_geometry,
                                       double eps, int n, Progress& progress, std::vector<std::string>& descriptions);

}  // namespace detail
}  // namespace shaft
