// Rendering a scene: camera rays over tiles in parallel (TBB), the first surface hit
// (Embree), the march (integrator.h), AOV buffers and end-of-run statistics.
// Deterministic: every pixel is computed on its own from hashes of (pixel, sample, seed),
// so the image is bit-identical for any thread count.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "shaft/geometry.h"
#include "shaft/medium.h"
#include "shaft/progress.h"
#include "shaft/scene.h"

namespace shaft {

struct RenderStats {
  uint64_t pixels = 0, camera_rays = 0, surface_hits = 0;
  uint64_t steps = 0, shadow_queries = 0, neighbours = 0;
  uint64_t nonfinite = 0;  ///< samples that were not finite and were replaced by 0 (should stay 0)
  double seconds = 0, setup_seconds = 0;
  double peak_memory = 0;  ///< bytes
  std::vector<std::string> shadow;  ///< per light: how it was shadowed
};

/// The frame and its AOVs, row-major from the top-left pixel.
struct Frame {
  int width = 0, height = 0;
  std::vector<float> rgba;   ///< beauty: surfaces + Σ I_o Δ + Σ w I_s Δ, A = surface coverage
  std::vector<float> io;     ///< Io.R/G/B
  std::vector<float> is;     ///< Is.R/G/B
  std::vector<float> depth;  ///< depth.Z: distance to the first visible surface (0: none)
  std::vector<float> steps;  ///< steps.Y: march samples per camera ray (mean over spp)
  RenderStats stats;
};

/// Throws InputError when no camera ray meets the volume's bounds (a black frame would
/// follow), naming the bounds and the camera.
void check_camera_sees_volume(const Scene& scene, const MediumInfo& info);

/// Memory the frame buffers (12 float layers) and the shadow maps will take, in bytes.
double estimate_frame_memory(const Scene& scene);

/// Renders the scene. Throws Cancelled when progress.check_cancel() fires.
Frame render(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress);

}  // namespace shaft
