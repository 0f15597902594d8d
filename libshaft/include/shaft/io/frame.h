// The rendered frame and its AOV layers, plain data shared by the renderer that fills it
// and the image I/O that writes and reads it (the io stage, below render).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace shaft {

struct RenderStats {
  uint64_t pixels = 0, camera_rays = 0, surface_hits = 0;
  uint64_t steps = 0, shadow_queries = 0, neighbours = 0;
  uint64_t segment_queries = 0;  ///< Embree rays R_i → C_i testing neighbour particles for walls
  uint64_t cached_voxels = 0;    ///< render.light_cache: voxels whose light was computed
  uint64_t nonfinite = 0;  ///< samples that were not finite and were replaced by 0 (should stay 0)
  double seconds = 0, setup_seconds = 0;
  double peak_memory = 0;  ///< bytes
  std::vector<std::string> shadow;  ///< per light: how it was shadowed
};

/// The frame and its AOVs, row-major from the top-left pixel. A region render holds only
/// its region: the buffers are width × height pixels from pixel (x0, y0) of the full frame.
struct Frame {
  int width = 0, height = 0;  ///< of the buffers (the EXR data window)
  int x0 = 0, y0 = 0;         ///< the buffers' top-left pixel in the full frame
  int full_width = 0, full_height = 0;  ///< the full frame (EXR display window); 0: width × height
  int display_width() const { return full_width > 0 ? full_width : width; }
  int display_height() const { return full_height > 0 ? full_height : height; }
  std::vector<float> rgba;   ///< beauty: surfaces + Σ I_o Δ + Σ w I_s Δ, A = surface coverage
  std::vector<float> io;     ///< Io.R/G/B
  std::vector<float> is;     ///< Is.R/G/B
  std::vector<float> depth;  ///< depth.Z: distance to the first visible surface (0: none)
  std::vector<float> steps;  ///< steps.Y: march samples per camera ray (mean over spp)
  RenderStats stats;
};

}  // namespace shaft
