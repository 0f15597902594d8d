// Rendering a scene: camera rays over tiles in parallel (TBB), the first surface hit
// (Embree), the march (integrator.h), AOV buffers and end-of-run statistics.
// Deterministic: every pixel is computed on its own from hashes of (pixel, sample, seed),
// so the image is bit-identical for any thread count.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/io/frame.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/scene.h"

namespace shaft {

/// Throws InputError when no camera ray meets the volume's bounds (a black frame would
/// follow), naming the bounds and the camera.
void check_camera_sees_volume(const Scene& scene, const MediumInfo& info);

/// Memory the frame buffers (12 float layers) and the shadow maps will take, in bytes.
double estimate_frame_memory(const Scene& scene);

/// Renders the scene. Throws Cancelled when progress.check_cancel() fires.
Frame render(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress);

}  // namespace shaft
