// merge_lattice: a progressive render's levels put together (render.h).
#include <algorithm>
#include <string>

#include "shaft/core/error.h"
#include "shaft/render/render.h"

namespace shaft {
namespace {

void add_stats(RenderStats& to, const RenderStats& from) {
  to.pixels += from.pixels;
  to.camera_rays += from.camera_rays;
  to.surface_hits += from.surface_hits;
  to.steps += from.steps;
  to.shadow_queries += from.shadow_queries;
  to.neighbours += from.neighbours;
  to.segment_queries += from.segment_queries;
  to.cached_voxels += from.cached_voxels;
  to.nonfinite += from.nonfinite;
  to.seconds += from.seconds;
  to.setup_seconds += from.setup_seconds;
  to.peak_memory = std::max(to.peak_memory, from.peak_memory);
  to.shadow = from.shadow;  // the first level's: it built (or reused) the maps the others reuse
}

}  // namespace

void merge_lattice(Frame& fine, const PixelLattice& fl, const Frame& coarse, const PixelLattice& cl) {
  const bool nested = fl.skip_step == cl.step && fl.skip_phase == cl.phase && cl.step % fl.step == 0 &&
                      cl.phase % fl.step == fl.phase;
  const int ratio = nested ? cl.step / fl.step : 1;
  const int off = nested ? (cl.phase - fl.phase) / fl.step : 0;  // coarse (i, j) is fine's (off + i·ratio, off + j·ratio)
  if (!nested || off + (coarse.width - 1) * ratio >= fine.width || off + (coarse.height - 1) * ratio >= fine.height)
    throw InputError("merge_lattice: a " + std::to_string(coarse.width) + "x" + std::to_string(coarse.height) +
                     " frame of step " + std::to_string(cl.step) + ", phase " + std::to_string(cl.phase) +
                     " is not the lattice the " + std::to_string(fine.width) + "x" + std::to_string(fine.height) +
                     " frame of step " + std::to_string(fl.step) + " skipped");
  for (int j = 0; j < coarse.height; ++j) {
    const int fy = off + j * ratio;
    for (int i = 0; i < coarse.width; ++i) {
      const int fx = off + i * ratio;
      const size_t c = size_t(j) * size_t(coarse.width) + size_t(i), f = size_t(fy) * size_t(fine.width) + size_t(fx);
      std::copy_n(&coarse.rgba[c * 4], 4, &fine.rgba[f * 4]);
      std::copy_n(&coarse.io[c * 3], 3, &fine.io[f * 3]);
      std::copy_n(&coarse.is[c * 3], 3, &fine.is[f * 3]);
      fine.depth[f] = coarse.depth[c];
      fine.steps[f] = coarse.steps[c];
    }
  }
  add_stats(fine.stats, coarse.stats);
}

}  // namespace shaft
