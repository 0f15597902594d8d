// Rendering a scene: camera rays over tiles in parallel (TBB), the first surface hit
// (Embree), the march (integrator.h), AOV buffers and end-of-run statistics.
// Deterministic: every pixel is computed on its own from hashes of (pixel, sample, seed),
// so the image is bit-identical for any thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "shaft/core/progress.h"
#include "shaft/io/frame.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/scene.h"

namespace shaft {

/// Throws InputError when no camera ray meets the volume's bounds (a black frame would
/// follow), naming the bounds and the camera.
void check_camera_sees_volume(const Scene& scene, const MediumInfo& info);

/// The number of shutter slices the lights are built at (render.shutter_slices, at most
/// the samples per pixel) when a keyed light moves during the open shutter of a keyed
/// frame; 0 when they are still (one set of lights, at the frame).
int shutter_slices(const Scene& scene);

/// True when camera samples draw a lens point and a shutter time: an aperture, or an open
/// shutter that moves the camera, a light or (`dust_moves`: a velocity grid) the dust.
bool camera_samples_lens(const Scene& scene, bool dust_moves);

/// The samples per pixel a render takes: render.spp, raised to render.lens_spp when
/// camera_samples_lens.
int samples_per_pixel(const Scene& scene, bool dust_moves);

/// Memory the frame buffers (12 float layers, of `region` or the whole frame; with `bands`,
/// render_bands()'s bands in flight and the luminance, 8 bytes a pixel) and the shadow maps
/// (per shutter slice) will take, in bytes.
double estimate_frame_memory(const Scene& scene, const std::optional<PixelRegion>& region = std::nullopt,
                             bool bands = false);

/// What the frames of a sequence share, kept by the caller across render() calls: the
/// lights and their visibility (the shadow maps of the static geometry), reused while the
/// lights, the shadow options, the volume's bounds, the active clusters a directional
/// light's map is fitted to and the ray offset stay the same (a
/// keyed light or camera rebuilds them). One per sequence and geometry; not thread-safe.
/// With `keep_medium_light`, also what the integrator computed from the medium and those
/// lights: the paper model's light cache (render.light_cache) and the physical model's
/// light volumes, reused while the same Medium object is rendered and the scene's keys that
/// feed them (kFeedsLightCache, kFeedsLightVolume) stay the same, so that a camera move
/// re-reads them (identical images: an entry or a volume is a function of those inputs
/// alone). Their memory stays held between renders (an interactive session's choice).
class RenderCache {
 public:
  RenderCache();
  ~RenderCache();
  RenderCache(const RenderCache&) = delete;
  RenderCache& operator=(const RenderCache&) = delete;
  bool keep_medium_light = false;
  size_t reused = 0;  ///< frames whose lights were reused
  size_t built = 0;   ///< frames that built them
  size_t light_cache_reused = 0;    ///< frames that took over the light cache of an earlier one
  size_t light_volumes_reused = 0;  ///< frames that took over the light volumes of an earlier one
  struct Impl;
  std::unique_ptr<Impl> impl;
};

/// Renders the scene, or only the pixels of `region`: those are bit-identical to the same
/// pixels of the full render (a pixel depends on its position in the full frame and the
/// seed only). Throws Cancelled when progress.check_cancel() fires.
/// With `cache`, the lights' shadowing is taken from it when still valid (identical images:
/// the same maps) and stored in it otherwise.
/// With a `lattice` other than the whole frame (no region then), only its pixels: the
/// frame is its columns × rows (full_width, full_height too), each pixel bit-identical to
/// that pixel of the full render; pixels it skips are left 0.
Frame render(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress,
             const std::optional<PixelRegion>& region = std::nullopt, RenderCache* cache = nullptr,
             const PixelLattice& lattice = {});

/// Receives a render's pixels in bands of whole rows of the region, from the top, in order
/// (render_bands): `band` holds rows [band.y0, band.y0 + band.height) of the frame, columns
/// [band.x0, band.x0 + band.width); its stats are empty.
using BandSink = std::function<void(const Frame& band)>;

/// The rows of a band of render_bands(): whole tile rows (render.tile_size), enough that a
/// band holds at least 16 tiles, at most the region's height.
int band_rows(const Scene& scene, const std::optional<PixelRegion>& region = std::nullopt);

/// render() of the whole frame or of `region`, handing the pixels to `sink` band by band as
/// they finish instead of holding the frame: a few bands are held at once (2 × threads + 1,
/// 48 bytes a pixel of them). The pixels are bit-identical to render()'s; returns the
/// statistics render() would.
RenderStats render_bands(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress,
                         const std::optional<PixelRegion>& region, RenderCache* cache, const BandSink& sink);

/// Fills the pixels of `fine` (a frame of lattice `fl`) that it skipped with those of
/// `coarse` (a frame of lattice `cl`, `fl`'s skip_step and skip_phase), and adds coarse's
/// counts to fine's statistics: fine is then the whole of its lattice, as rendered at once
/// (bit for bit; the seconds are the sum, the shadow descriptions coarse's). Throws
/// InputError when the lattices do not nest so.
void merge_lattice(Frame& fine, const PixelLattice& fl, const Frame& coarse, const PixelLattice& cl);

}  // namespace shaft
