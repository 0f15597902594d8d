#include "shaft/render/render.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <sstream>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"
#include "shaft/core/math.h"
#include "shaft/core/output_file.h"
#include "camera_frame.h"
#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"
#include "shaft/render/lights.h"
#include "shaft/render/sampler.h"
#include "shaft/render/visibility.h"

#include "rig.h"

namespace shaft {
namespace {

using detail::build_lights;
using detail::LightRig;
using detail::rig_key;
using detail::ShutterSlice;
using detail::visibility_options;

// Lambertian surface lit by every light through its occluders and (physical model) the medium.
dvec3 surface_radiance(const SurfaceHit& hit, const dvec3& P, const std::vector<LitLight>& lights, double eps,
                       const Integrator& integrator, Integrator::State& state, double jitter) {
  const dvec3 Pn = P + hit.normal * eps;  // off the surface: no self-shadowing
  dvec3 e(0);
  for (size_t i = 0; i < lights.size(); ++i) {
    const LitLight& l = lights[i];
    double dist = 0;
    const dvec3 to = l.model->to_light(P, dist);
    const double c = glm::dot(hit.normal, to);
    if (!(c > 0)) continue;
    const dvec3 a = l.model->arriving(P);
    if (a.x <= 0 && a.y <= 0 && a.z <= 0) continue;
    const double v = l.visibility->visible(Pn, state.stats.shadow_queries);
    if (!(v > 0)) continue;
    e += a * (c * v * integrator.light_transmittance(state, i, Pn, jitter));
  }
  return hit.albedo / kPi * e;
}

float finite_or_zero(double v, uint64_t& bad) {
  if (std::isfinite(v) && std::fabs(v) < 3e38) return float(v);
  ++bad;
  return 0.f;
}

}  // namespace

namespace {

struct ThreadData {
  std::vector<Integrator::State> states;  ///< one per shutter slice
  uint64_t hits = 0, rays = 0, bad = 0, pixels = 0;
};

// What every pixel needs, shared read-only by the threads.
struct PixelContext {
  const Scene& scene;
  const CameraFrame& cam;
  bool lens;             ///< a thin lens, or an open shutter moving something: samples draw a LensSampler
  bool dust_moves;       ///< an open shutter and a velocity grid: the sampler moves the dust per sample
  double fps;            ///< frames per second of the shutter's frames (keys.fps)
  /// Per shutter slice (one unless lights or geometry move during the shutter): the
  /// geometry, the integrator, the lights and the sky (Σ ambient colour · intensity: the
  /// uniform sky's radiance) at the slice's time.
  std::vector<const Geometry*> geometry;
  std::vector<const Integrator*> integrators;
  std::vector<const std::vector<LitLight>*> lights;
  std::vector<dvec3> sky;
  double eps;
  int spp;
  uint64_t seed;
  dvec3 sky_medium;      ///< physical: σ_s/σ_t per channel, the medium's ambient in-scatter per unit (1 − T); else 0
};

// Sample s's camera ray through image position (x, y); returns its time in the shutter
// (frames from the frame). The pinhole's at the frame, unless the camera has an aperture or
// something moves during an open shutter: then the lens point and the shutter time are the
// sample's stratified ones (LensSampler) and the camera is the keyed one at that time.
// `slice`: the shutter slice of the sample's time stratum (spp a multiple of the slices: the
// strata of slice k are exactly the times in it).
double camera_ray(const PixelContext& c, const LensSampler* lens, int s, double x, double y, dvec3& o, dvec3& d,
                  size_t& slice) {
  slice = 0;
  if (!c.lens) {
    o = c.cam.origin;
    d = c.cam.ray(x, y);
    return 0.0;
  }
  const LensSample ls = (*lens)(s);
  slice = size_t(ls.stratum) * c.integrators.size() / size_t(c.spp);
  const Camera& k = c.scene.camera;
  const double t = k.shutter_is_open() ? k.shutter_open + ls.time * (k.shutter_close - k.shutter_open) : 0.0;
  if (k.shutter_is_open() && c.scene.keys.moves_camera())
    CameraFrame(camera_at(c.scene, t)).lens_ray(x, y, ls.lu, ls.lv, o, d);
  else
    c.cam.lens_ray(x, y, ls.lu, ls.lv, o, d);
  return t;
}

// One pixel, all its samples: a pure function of (pixel, scene, seed).
// `pixel`: its index in the frame's buffers (of a region or a lattice).
void render_pixel(const PixelContext& c, ThreadData& td, int x, int y, size_t pixel, Frame& frame) {
  // The sampler's key is the pixel's index in the full frame.
  const uint64_t key = uint64_t(y) * uint64_t(c.cam.width) + uint64_t(x);
  dvec3 surf(0), io(0), is(0);
  double depth = 0, coverage = 0, steps = 0;
  const PixelSampler sampler(key, c.spp, c.seed);
  const std::optional<LensSampler> lens = c.lens ? std::optional<LensSampler>(LensSampler(key, c.spp, c.seed)) : std::nullopt;
  for (int s = 0; s < c.spp; ++s) {
    const PixelSample ps = sampler(s);
    dvec3 o, d;
    size_t k = 0;
    const double t = camera_ray(c, lens ? &*lens : nullptr, s, x + ps.sx, y + ps.sy, o, d, k);
    Integrator::State& state = td.states[k];
    const Integrator& integrator = *c.integrators[k];
    if (c.dust_moves) state.sampler->set_time(t / c.fps);
    ++td.rays;
    double t_end = std::numeric_limits<double>::infinity();
    SurfaceHit hit;
    dvec3 s_rad(0);
    if (c.geometry[k]->intersect(o, d, 0.0, t_end, hit)) {
      t_end = hit.t;
      ++td.hits;
      s_rad = surface_radiance(hit, o + hit.t * d, *c.lights[k], c.eps, integrator, state, ps.jitter);
      // A uniform, unshadowed sky of radiance L: irradiance π·L, so albedo·L leaves the surface.
      s_rad += hit.albedo * c.sky[k];
      depth += hit.t;
      coverage += 1;
    }
    RayResult r;
    integrator.march(state, o, d, t_end, ps.jitter, r);
    surf += s_rad * r.transmittance;  // seen through the medium (1 in the paper's model)
    io += r.io;
    // Physical model, ambient light in the medium: σ_s/σ_t is the same at every point (both
    // scale with d̄) and the unshadowed sky's in-scatter integrates the phase to 1, so
    // ∫ T σ_s L dt = L·(σ_s/σ_t)·(1 − T(t_end)) exactly.
    if (c.sky_medium.x > 0 || c.sky_medium.y > 0 || c.sky_medium.z > 0)
      io += c.sky[k] * (c.sky_medium * (1.0 - r.transmittance));
    is += r.is;
    steps += r.steps;
  }
  const double inv = 1.0 / c.spp;
  for (int k = 0; k < 3; ++k) {
    const float fi = finite_or_zero(io[k] * inv, td.bad), fs = finite_or_zero(is[k] * inv, td.bad);
    const float fb = finite_or_zero(surf[k] * inv, td.bad);
    frame.io[pixel * 3 + k] = fi;
    frame.is[pixel * 3 + k] = fs;
    frame.rgba[pixel * 4 + k] = fb + fi + fs;
  }
  frame.rgba[pixel * 4 + 3] = float(coverage * inv);
  // depth.Z as compositing tools read it: +inf where no sample hit a surface (0 would read
  // as "at the camera").
  frame.depth[pixel] = coverage > 0 ? finite_or_zero(depth / coverage, td.bad) : std::numeric_limits<float>::infinity();
  frame.steps[pixel] = float(steps * inv);
}

}  // namespace

namespace {

// RenderCache::keep_medium_light: the integrator's parts built from one Medium and the
// rig's lights, with the keys of the scene values that fed them.
struct MediumLightKeep {
  uint64_t medium = 0;  // Medium::serial()
  std::string light_cache_key, light_volume_key;
  IntegratorKeep parts;
};

// A kept light cache larger than this is dropped before the next render rather than grown
// further (its entries are recomputed where needed: the same bits).
constexpr double kKeptLightCacheBytes = 1024.0 * 1024 * 1024;

}  // namespace

struct RenderCache::Impl {
  std::string key;
  LightRig rig;
  std::vector<std::string> descriptions;
  MediumLightKeep kept;  // valid for `rig`: a new rig starts a new Impl
};
RenderCache::RenderCache() = default;
RenderCache::~RenderCache() = default;

namespace {

// The parts of `kept` this render may take over: those built from another Medium, from
// other values of the keys that feed them, or (light cache) grown past its bound are
// dropped first, so that their memory is free before new ones are built.
IntegratorKeep* reusable_parts(MediumLightKeep& kept, const Scene& scene, const Medium& medium) {
  if (kept.medium != medium.serial()) kept = MediumLightKeep{medium.serial(), {}, {}, {}};
  IntegratorKeep& p = kept.parts;
  const std::string lc = scene_key(scene, kFeedsLightCache).dump();
  if (lc != kept.light_cache_key || (p.light_cache && light_cache_bytes(*p.light_cache) > kKeptLightCacheBytes)) {
    p.light_cache.reset();
    kept.light_cache_key = lc;
  }
  const std::string lv = scene_key(scene, kFeedsLightVolume).dump();
  if (lv != kept.light_volume_key) {
    p.light_volumes.clear();
    kept.light_volume_key = lv;
  }
  return &p;
}

// The scene's integrator over the rig's lights; with cache->keep_medium_light, taking over
// the light cache or light volumes the cache keeps for this medium and these keys.
std::unique_ptr<Integrator> make_model(const Scene& scene, const Medium& medium, const Geometry& geometry,
                                       const LightRig& rig, Progress& progress, RenderCache* cache) {
  if (!cache || !cache->keep_medium_light)
    return make_integrator(scene.model, scene.render, medium, rig.lit, &progress, &geometry);
  IntegratorKeep* keep = reusable_parts(cache->impl->kept, scene, medium);
  const size_t lc = keep->light_cache_reused, lv = keep->light_volumes_reused;
  auto model = make_integrator(scene.model, scene.render, medium, rig.lit, &progress, &geometry, keep);
  cache->light_cache_reused += keep->light_cache_reused - lc;
  cache->light_volumes_reused += keep->light_volumes_reused - lv;
  return model;
}

}  // namespace

namespace {

// The lights of a closed shutter (or still lights) and the integrator over them: the rig
// kept in `cache` when its key matches (else built into the cache), or built into `own`.
std::unique_ptr<Integrator> build_still_lights(const Scene& scene, const Medium& medium, const Geometry& geometry,
                                               double eps, Progress& progress, RenderCache* cache, LightRig& own,
                                               std::vector<std::string>& shadow) {
  const LightRig* rig_ptr = &own;
  // One set of options for the key and the build: the clusters the key's fit found are
  // the ones the build's maps are fitted to (found once, FitMemo).
  VisibilityOptions vo = visibility_options(scene, medium, eps);
  vo.fit_memo = make_fit_memo();
  if (cache) {
    const std::string key = rig_key(scene, medium, geometry, eps, vo);
    if (cache->impl && cache->impl->key == key) {
      ++cache->reused;
      shadow = cache->impl->descriptions;
      for (auto& d : shadow) d += " (reused)";
    } else {
      ++cache->built;
      cache->impl.reset();  // free the old maps before building the new ones
      auto impl = std::make_unique<RenderCache::Impl>();
      impl->key = key;
      impl->rig = build_lights(scene, medium, geometry, vo, progress, impl->descriptions);
      shadow = impl->descriptions;
      cache->impl = std::move(impl);
    }
    rig_ptr = &cache->impl->rig;
  } else {
    own = build_lights(scene, medium, geometry, vo, progress, shadow);
  }
  return make_model(scene, medium, geometry, *rig_ptr, progress, cache);
}

}  // namespace

bool camera_samples_lens(const Scene& scene, bool dust_moves) {
  const Camera& c = scene.camera;
  return c.aperture > 0 || (c.shutter_is_open() && (scene.keys.moves_camera() || dust_moves)) ||
         shutter_slices(scene) > 0;
}

int samples_per_pixel(const Scene& scene, bool dust_moves) {
  return camera_samples_lens(scene, dust_moves) ? std::max(scene.render.spp, scene.render.lens_spp)
                                                : scene.render.spp;
}

namespace {
// The bands render_bands() holds at once: two per thread and one.
int bands_in_flight() { return 2 * std::max(1, tbb::this_task_arena::max_concurrency()) + 1; }
}  // namespace

double estimate_frame_memory(const Scene& scene, const std::optional<PixelRegion>& region, bool bands) {
  // The frame's 12 float layers, and per light a cube of 6 float maps, four layers each
  // (depth, its max pyramid or filter, and the PCF taps' min and max).
  const double map_bytes = 4.0 * 6 * double(scene.render.shadow_map_size + 1) * (scene.render.shadow_map_size + 1) * 4;
  const auto shadowed = std::count_if(scene.lights.begin(), scene.lights.end(),
                                      [](const Light& l) { return l.type != LightType::kAmbient; });
  const double pixels = region ? double(region->pixels()) : double(scene.camera.width) * scene.camera.height;
  const double width = region ? double(region->width()) : double(scene.camera.width);
  const double pixel_bytes =
      bands ? std::min(48.0 * pixels, 48.0 * width * band_rows(scene, region) * bands_in_flight()) + 8.0 * pixels
            : 48.0 * pixels;
  return pixel_bytes + map_bytes * double(shadowed) * double(std::max(1, shutter_slices(scene)));
}

namespace {

// What render() builds before the pixels: the checked region, the lights and their
// shadowing, the integrators per shutter slice, and the context every pixel reads.
struct RenderSetup {
  PixelRegion R;
  LightRig own;
  std::unique_ptr<Integrator> model;
  std::vector<ShutterSlice> slices;
  std::vector<std::string> shadow;
  std::optional<CameraFrame> cam;
  std::optional<PixelContext> ctx;
  std::chrono::steady_clock::time_point t_start;
};

// The region a render covers (a lattice's buffers are its own picture: R is in lattice
// coordinates then), checked against the frame; InputError otherwise.
PixelRegion checked_region(const Scene& scene, const std::optional<PixelRegion>& region, const PixelLattice& L) {
  if (!L.whole() && (region || !(L.step > 0 && 0 <= L.phase && L.phase < L.step) || L.columns(scene.camera.width) < 1 ||
                     L.rows(scene.camera.height) < 1 || L.skip_step < 0 || L.skip_phase < 0))
    throw InputError(scene.file + ": a pixel lattice (step " + std::to_string(L.step) + ", phase " +
                     std::to_string(L.phase) + "): expected 0 <= phase < step within the frame, and no region");
  const PixelRegion R = region    ? *region
                        : L.whole() ? full_region(scene.camera.width, scene.camera.height)
                                    : full_region(L.columns(scene.camera.width), L.rows(scene.camera.height));
  if (!(0 <= R.x0 && R.x0 < R.x1 && R.x1 <= scene.camera.width && 0 <= R.y0 && R.y0 < R.y1 &&
        R.y1 <= scene.camera.height))
    throw InputError(scene.file + ": region " + R.text() + " is not a non-empty part of the " +
                     std::to_string(scene.camera.width) + "×" + std::to_string(scene.camera.height) + " frame");
  return R;
}

// The context every pixel reads, from the integrators and lights `s` holds.
void make_context(RenderSetup& s, const Scene& scene, const MediumInfo& info, const Geometry& geometry,
                  RenderCache* cache, double eps) {
  std::vector<const Geometry*> geometries;
  std::vector<const Integrator*> integrators;
  std::vector<const std::vector<LitLight>*> lit;
  std::vector<dvec3> sky;
  for (const ShutterSlice& sl : s.slices) {
    geometries.push_back(sl.geometry ? sl.geometry.get() : &geometry);
    integrators.push_back(sl.model.get());
    lit.push_back(&sl.rig.lit);
    sky.push_back(sl.sky);
  }
  if (s.model) {
    geometries.push_back(&geometry);
    integrators.push_back(s.model.get());
    lit.push_back(cache ? &cache->impl->rig.lit : &s.own.lit);
    sky.push_back(detail::sky_radiance(scene.lights));
  }
  const std::vector<std::string> medium_shadow = integrators.front()->describe_transmittance();
  for (size_t i = 0; i < medium_shadow.size() && i < s.shadow.size(); ++i) s.shadow[i] += "; medium: " + medium_shadow[i];
  s.cam.emplace(scene.camera);
  const dvec3 sigma_t = scene.model.density_scale + scene.model.absorption;
  dvec3 sky_medium(0);
  if (scene.model.kind == ModelKind::kPhysical)
    for (int k = 0; k < 3; ++k) sky_medium[k] = sigma_t[k] > 0 ? scene.model.density_scale[k] / sigma_t[k] : 0.0;
  const bool dust_moves = scene.camera.shutter_is_open() && info.has_velocity;
  s.ctx.emplace(PixelContext{scene, *s.cam, camera_samples_lens(scene, dust_moves), dust_moves, scene.keys.fps,
                             geometries, integrators, lit, sky, eps, samples_per_pixel(scene, dust_moves),
                             scene.render.seed, sky_medium});
}

// Checks the render's inputs and memory (the frame's buffers as this render holds them:
// the whole region, or with `bands` render_bands()'s), then builds the lights and
// integrators into `s`.
void prepare(RenderSetup& s, const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress,
             const std::optional<PixelRegion>& region, RenderCache* cache, const PixelLattice& L, bool bands) {
  s.R = checked_region(scene, region, L);
  s.t_start = std::chrono::steady_clock::now();
  check_camera_sees_volume(scene, medium.info());
  const MediumInfo& info = medium.info();
  // The light cache holds one value per voxel, of the frame's dust: moving dust has none.
  if (scene.camera.shutter_is_open() && info.has_velocity && scene.render.light_cache &&
      scene.model.kind == ModelKind::kShaft)
    throw InputError(scene.file + ": render.light_cache: expected \"off\" with camera.shutter open on a volume with " +
                     "a velocity grid (the cache holds the light of still dust)");

  // The whole frame is checked, not the region: a tile of empty sky is a valid tile.
  // A length that sets ray offsets: Embree works in float, so offsets scale with the scene.
  double extent = glm::length(info.world_max - info.world_min);
  extent = std::max({extent, glm::length(scene.camera.from - info.world_min), info.voxel_size});
  const double eps = 2e-5 * extent;

  // Physical model: a light volume per light (and shutter slice), sized as LightVolume will.
  const int n_slices = shutter_slices(scene);
  const double volume_bytes = estimate_light_volume_memory(scene, medium) * double(std::max(1, n_slices));
  // Geometry moving over the shutter: an Embree scene per slice (about 150 bytes a triangle).
  const double geometry_bytes =
      n_slices > 0 && detail::geometry_moves(scene, n_slices) ? 150.0 * double(geometry.triangle_count()) * n_slices : 0;
  check_memory(estimate_frame_memory(scene, s.R, bands) + volume_bytes + geometry_bytes, 0,
               "the frame buffers, shadow maps, light volumes and moving geometry",
               "lower camera.resolution, render.shadow_map_size or raise render.light_volume_cell");
  if (n_slices > 0)  // lights or geometry moving over the shutter: their own maps per slice, not kept
    s.slices = detail::build_slices(scene, medium, geometry, eps, n_slices, progress, s.shadow);
  else
    s.model = build_still_lights(scene, medium, geometry, eps, progress, cache, s.own, s.shadow);
  make_context(s, scene, info, geometry, cache, eps);
}

using ThreadStates = tbb::enumerable_thread_specific<ThreadData>;

ThreadStates thread_states(const PixelContext& ctx) {
  return ThreadStates([&ctx] {
    ThreadData td;
    for (const Integrator* i : ctx.integrators) td.states.push_back(i->make_state());
    return td;
  });
}

// Buffers of `rows` rows of the region's width, for the band starting at region row y0.
void size_buffers(Frame& f, const PixelRegion& R, int y0, int rows) {
  f.width = R.width();
  f.height = rows;
  f.x0 = R.x0;
  f.y0 = y0;
  const size_t np = size_t(f.width) * size_t(rows);
  f.rgba.assign(np * 4, 0.f);
  f.io.assign(np * 3, 0.f);
  f.is.assign(np * 3, 0.f);
  f.depth.assign(np, 0.f);
  f.steps.assign(np, 0.f);
}

// Render tile `tile` of the region's tiles_x-wide grid of T×T tiles into `out`, whose
// buffers start at region row out.y0 (in the region's or lattice's coordinates).
void render_tile(const RenderSetup& s, ThreadData& td, const PixelLattice& L, int T, int tiles_x, int tile,
                 Progress& progress, Frame& out) {
  const PixelRegion& R = s.R;
  const int x0 = R.x0 + (tile % tiles_x) * T, y0 = R.y0 + (tile / tiles_x) * T;
  for (int y = y0; y < std::min(R.y1, y0 + T); ++y) {
    progress.check_cancel();  // per row too: a tile of slow pixels (sun05 exact) takes seconds
    for (int x = x0; x < std::min(R.x1, x0 + T); ++x) {
      const size_t pixel = size_t(y - out.y0) * size_t(R.width()) + size_t(x - R.x0);
      const int fx = L.phase + x * L.step, fy = L.phase + y * L.step;  // x, y for the whole frame
      if (L.skips(fx, fy)) continue;
      render_pixel(*s.ctx, td, fx, fy, pixel, out);
      ++td.pixels;
    }
  }
  progress.advance(1);
}

// Tiles [first, first + count) into `out`, in any order on any thread: each pixel is written
// once, from its own samples.
void render_tiles(const RenderSetup& s, ThreadStates& tls, const PixelLattice& L, int T, int tiles_x, int first,
                  int count, Progress& progress, Frame& out) {
  tbb::parallel_for(tbb::blocked_range<int>(first, first + count, 1), [&](const tbb::blocked_range<int>& r) {
    ThreadData& td = tls.local();
    for (int tile = r.begin(); tile < r.end(); ++tile) {
      progress.check_cancel();
      render_tile(s, td, L, T, tiles_x, tile, progress, out);
    }
  });
}

RenderStats collect_stats(RenderSetup& s, const ThreadStates& tls) {
  RenderStats st;
  st.shadow = std::move(s.shadow);
  MarchStats march;
  for (const auto& td : tls) {
    st.pixels += td.pixels;
    st.camera_rays += td.rays;
    st.surface_hits += td.hits;
    st.nonfinite += td.bad;
    for (const Integrator::State& state : td.states) march.add(state.stats);
  }
  march.add_to(st);
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - s.t_start).count();
  st.peak_memory = peak_memory_bytes();
  return st;
}

}  // namespace

Frame render(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress,
             const std::optional<PixelRegion>& region, RenderCache* cache, const PixelLattice& lattice) {
  const PixelLattice& L = lattice;
  RenderSetup s;
  prepare(s, scene, medium, geometry, progress, region, cache, L, false);
  const PixelRegion& R = s.R;
  const int T = scene.render.tile_size;
  Frame frame;
  size_buffers(frame, R, R.y0, R.height());
  frame.full_width = L.whole() ? s.cam->width : R.width();
  frame.full_height = L.whole() ? s.cam->height : R.height();
  // Render tiles cover the region from its corner; which tile a pixel falls in changes no bit.
  const int tiles_x = (R.width() + T - 1) / T, tiles_y = (R.height() + T - 1) / T;
  const int tiles = tiles_x * tiles_y;
  const double setup = std::chrono::duration<double>(std::chrono::steady_clock::now() - s.t_start).count();
  ThreadStates tls = thread_states(*s.ctx);
  progress.begin("rendering", uint64_t(tiles));
  render_tiles(s, tls, L, T, tiles_x, 0, tiles, progress, frame);
  progress.end();
  frame.stats = collect_stats(s, tls);
  frame.stats.setup_seconds = setup;
  return frame;
}

int band_rows(const Scene& scene, const std::optional<PixelRegion>& region) {
  const int T = scene.render.tile_size;
  const PixelRegion R = region ? *region : full_region(scene.camera.width, scene.camera.height);
  const int tiles_x = (R.width() + T - 1) / T;
  // At least 16 tiles a band: bands side by side in the pipeline keep every core busy.
  const int tile_rows = std::max(1, (16 + tiles_x - 1) / tiles_x);
  return std::min(R.height(), T * tile_rows);
}

RenderStats render_bands(const Scene& scene, const Medium& medium, const Geometry& geometry, Progress& progress,
                         const std::optional<PixelRegion>& region, RenderCache* cache, const BandSink& sink) {
  const int B = band_rows(scene, region), T = scene.render.tile_size;
  const int tokens = bands_in_flight();
  RenderSetup s;
  prepare(s, scene, medium, geometry, progress, region, cache, {}, true);
  const PixelRegion& R = s.R;
  const int tiles_x = (R.width() + T - 1) / T, tiles_y = (R.height() + T - 1) / T;
  const int bands = (R.height() + B - 1) / B, tiles_per_band = tiles_x * ((B + T - 1) / T);
  const double setup = std::chrono::duration<double>(std::chrono::steady_clock::now() - s.t_start).count();
  ThreadStates tls = thread_states(*s.ctx);
  progress.begin("rendering", uint64_t(tiles_x * tiles_y));
  int next = 0;
  // Bands are taken from the top, rendered side by side (their tiles in parallel) and handed
  // to the sink in order: at most `tokens` bands are held at once. The pipeline passes band
  // indices; the bands live in `held`, so that a cancelled pipeline (an interrupt, an error)
  // frees the ones in flight.
  std::vector<std::unique_ptr<Frame>> held(static_cast<size_t>(bands));
  tbb::parallel_pipeline(
      size_t(tokens),
      tbb::make_filter<void, int>(tbb::filter_mode::serial_in_order,
                                  [&](tbb::flow_control& fc) -> int {
                                    if (next == bands) {
                                      fc.stop();
                                      return 0;
                                    }
                                    auto band = std::make_unique<Frame>();
                                    const int y0 = R.y0 + next * B;
                                    size_buffers(*band, R, y0, std::min(B, R.y1 - y0));
                                    band->full_width = s.cam->width;
                                    band->full_height = s.cam->height;
                                    held[size_t(next)] = std::move(band);
                                    return next++;
                                  }) &
          tbb::make_filter<int, int>(tbb::filter_mode::parallel,
                                     [&](int i) {
                                       Frame& band = *held[size_t(i)];
                                       const int first = (band.y0 - R.y0) / T * tiles_x;
                                       const int count = std::min(tiles_per_band, tiles_x * tiles_y - first);
                                       render_tiles(s, tls, {}, T, tiles_x, first, count, progress, band);
                                       return i;
                                     }) &
          tbb::make_filter<int, void>(tbb::filter_mode::serial_in_order, [&](int i) {
            sink(*held[size_t(i)]);
            held[size_t(i)].reset();
          }));
  progress.end();
  RenderStats st = collect_stats(s, tls);
  st.setup_seconds = setup;
  return st;
}

}  // namespace shaft
