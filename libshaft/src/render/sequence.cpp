#include "shaft/render/sequence.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "shaft/core/error.h"
#include "shaft/core/frames.h"
#include "shaft/core/output_file.h"
#include "shaft/core/version.h"
#include "shaft/io/image_io.h"
#include "shaft/render/diagnostics.h"
#include "shaft/render/geometry.h"
#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"
#include "shaft/render/load_region.h"
#include "shaft/render/medium.h"
#include "shaft/render/render.h"
#include "shaft/sun05/sun05.h"

namespace shaft {
namespace {

std::string iso_time() {
  char buf[32];
  const std::time_t t = std::time(nullptr);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

bool ends_with_exr(const std::string& path) {
  if (path.size() < 4) return false;
  std::string ext = path.substr(path.size() - 4);
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".exr";
}

// --region / --tile: the pixels to render (nothing: the whole frame).
std::optional<PixelRegion> job_region(const RenderJob& o, const Scene& scene) {
  if (!o.region.empty() && !o.tile.empty()) throw InputError("--region and --tile: give one of them");
  const int w = scene.camera.width, h = scene.camera.height;
  if (!o.region.empty()) return parse_region(o.region, w, h);
  if (!o.tile.empty()) return parse_tile(o.tile, w, h);
  return std::nullopt;
}

// --resume: true when OUT already holds this render (same fingerprint and data window).
bool already_done(const std::string& path, const std::string& fingerprint, const PixelRegion& r) {
  if (!std::filesystem::exists(path)) return false;
  try {
    const ExrImage old = read_exr(path, false);  // the header: no frame read for a check
    const auto it = old.attributes.find("shaft:fingerprint");
    return it != old.attributes.end() && it->second == fingerprint && old.x0 == r.x0 && old.y0 == r.y0 &&
           old.width == r.width() && old.height == r.height();
  } catch (const Error&) {
    return false;  // unreadable (e.g. a truncated file): render again
  }
}

// Wall time of a frame's phases, for the report: where a frame's seconds go.
class PhaseClock {
 public:
  void lap(const char* name) {
    const auto now = std::chrono::steady_clock::now();
    text_ += (text_.empty() ? "" : ", ") + std::string(name) +
             format_text(" %.3f s", std::chrono::duration<double>(now - last_).count());
    last_ = now;
  }
  const std::string& text() const { return text_; }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
  std::string text_;
};

// One frame of the job: its scene (volume.path already the frame's file, keys applied).
struct FrameJob {
  int64_t frame;
  Scene scene;
  std::string output, preview;
  std::vector<std::string> inputs;
};

struct FrameResult {
  double seconds = 0;
  bool skipped = false;
};

// A sequence's preview exposure: with render.exposure "auto" it is measured on the first
// frame rendered and held for the rest, so that previews do not flicker.
struct HeldExposure {
  bool held = false;
  double stops = 0;
};

// What the Sun05 tables' first use did: loaded from the cache or built (and stored).
std::string sun05_table_origin() {
  const sun05::TableCacheResult& t = sun05::default_table_info();
  const double ms = t.seconds * 1e3;
  const std::string took = ms < 1000 ? std::to_string(int(std::lround(ms))) + " ms" : format_duration(t.seconds);
  std::string how = t.loaded       ? "loaded in " + took + " from " + t.file
                    : t.stored     ? "built in " + took + " and stored in " + t.file
                    : t.file.empty() ? "built in " + took + " (no cache directory)"
                                     : "built in " + took + " (could not store " + t.file + ")";
  if (!t.loaded && !t.file.empty() && !t.rejected.empty() && t.rejected != "missing")
    how += " (the cached file was " + t.rejected + ")";
  return how;
}

// A clipped load's pad covers the light volume's lattice at the cell it was asked for: true
// when a light's volume (at the frame or either end of the shutter) plans a coarser one.
bool light_volume_outgrows(const Scene& scene, const Medium& medium, const LoadRegion& clip) {
  const double cell = clip.light_cell(medium.info());
  if (!(cell > 0) || medium.info().clipped_to.empty()) return false;
  const LightVolumeOptions vo = light_volume_options(scene.render, medium.info());
  for (const double t : {0.0, scene.camera.shutter_open, scene.camera.shutter_close})
    for (const Light& l : lights_at(scene, t))
      if (l.type != LightType::kAmbient &&
          LightVolume::planned_cell(LightModel(l, 0.5 * medium.info().voxel_size), medium, vo) > cell * (1 + 1e-9))
        return true;
  return false;
}

// One frame: the scene → the EXR (and preview) of `j`. The geometry and the cache (shadow
// maps) are shared by every frame of a sequence.
FrameResult render_frame(const RenderJob& o, const FrameJob& j, const Geometry& geometry, RenderCache& cache,
                         bool report, bool first, HeldExposure* held, Progress& progress, const MessageSink& say) {
  const Scene& scene = j.scene;
  const std::string& output = j.output;
  const std::string& preview = j.preview;
  const std::optional<PixelRegion> region = job_region(o, scene);
  const PixelRegion out_region = region ? *region : full_region(scene.camera.width, scene.camera.height);
  const bool need_direction = needs_direction(scene.model);
  // Before anything large is allocated: frame, shadow maps and grids (from the .vdb's
  // descriptors) against --max-memory or the machine's available memory.
  const double max_memory = o.max_memory.empty() ? 0.0 : parse_memory_size(o.max_memory, "--max-memory");
  const double frame_bytes = estimate_frame_memory(scene, region, true);
  const double grid_bytes = estimate_grid_memory(scene.volume, need_direction, scene.camera.shutter_is_open());
  // A clipped load checks (and prepares the heap for) its share of the grids once it knows
  // it, after the topology and before any leaf buffer.
  std::optional<LoadRegion> clip = LoadRegion::of_scene(scene, region);
  const auto check_grids = [&](double bytes) {
    check_memory(frame_bytes + bytes, max_memory,
                 o.scene_file + ": this render (frame and " + std::to_string(scene.lights.size()) + " shadow map(s) " +
                     format_bytes(frame_bytes) + ", grids " + format_bytes(bytes) + ")",
                 "lower camera.resolution or render.shadow_map_size, or use a coarser grid");
  };
  if (clip)
    clip->before_read = [&](uint64_t read, uint64_t total) {
      const double bytes = total > 0 ? grid_bytes * double(read) / double(total) : grid_bytes;
      check_grids(bytes);
      if (o.before_load) o.before_load(bytes);
    };
  else
    check_grids(grid_bytes);
  const auto t0 = std::chrono::steady_clock::now();
  PhaseClock clock;
  InputDigests digests(scene, j.inputs);
  std::optional<Medium> loaded;
  try {
    if (o.before_load && !clip) o.before_load(grid_bytes);  // inside the load's time
    loaded.emplace(scene.volume, need_direction, scene.camera.shutter_is_open(), clip ? &*clip : nullptr);
    if (clip && light_volume_outgrows(scene, *loaded, *clip)) {  // the pad assumed a finer cell
      loaded.reset();
      check_grids(grid_bytes);
      loaded.emplace(scene.volume, need_direction, scene.camera.shutter_is_open());
    }
  } catch (...) {
    digests.wait();  // the load's error wins; the digests' (if any) are dropped
    throw;
  }
  const Medium& medium = *loaded;
  clock.lap("load");
  const MediumInfo& mi = medium.info();
  // Once loaded, the physical model's light volumes (sized from the loaded grid): against
  // --max-memory with everything this render holds, and against what the machine still
  // gives (the frame and shadow maps were checked with the grids before the load).
  if (const double volume_bytes = estimate_light_volume_memory(scene, medium); volume_bytes > 0) {
    const double held = mi.density_bytes + mi.direction_bytes + mi.table_bytes;
    const std::string what = o.scene_file + ": this render (grids " + format_bytes(held) + " loaded, frame and " +
                             "shadow map(s) " + format_bytes(frame_bytes) + ", light volume(s) " +
                             format_bytes(volume_bytes) + ")";
    const std::string hint = "raise render.light_volume_cell, use render.transmittance=march or a coarser grid";
    if (max_memory > 0 && held + frame_bytes + volume_bytes > max_memory)
      throw InputError(what + " would need about " + format_bytes(held + frame_bytes + volume_bytes) +
                       " of memory, more than the --max-memory limit of " + format_bytes(max_memory) + "; " + hint);
    check_memory(volume_bytes, 0, o.scene_file + ": the light volume(s) of this render (" + format_bytes(volume_bytes) +
                                      ")", hint);
  }
  const std::string direction_text = mi.direction_store == "hashed" ? std::string("hashed (recomputed per lookup, none stored)")
                                     : mi.direction_store == "octahedral" ? mi.direction_grid + " (octahedral 2x16-bit codes)"
                                     : mi.has_direction                   ? mi.direction_grid
                                     : mi.direction_in_file ? mi.direction_grid + " (not read: this model does not use it)"
                                                            : std::string("none");
  if (report)
    say(format_text("loaded %s: grid \"%s\": %llu active voxels, voxel %g, world bounds "
                    "(%g, %g, %g) .. (%g, %g, %g), values [%g, %g]; direction grid: %s; particle cell %g (%s); "
                    "held: density %s, direction %s, tables %s",
                    mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.active_voxels, mi.voxel_size,
                    mi.world_min.x, mi.world_min.y, mi.world_min.z, mi.world_max.x, mi.world_max.y, mi.world_max.z,
                    mi.value_min, mi.value_max, direction_text.c_str(),
                    particle_unit(scene.model, mi),
                    scene.model.unit > 0 ? "model.unit" : mi.unit_voxels > 0 ? "recorded in the grid" : "the voxel size",
                    format_bytes(mi.density_bytes).c_str(), format_bytes(mi.direction_bytes).c_str(),
                    format_bytes(mi.table_bytes).c_str()));
  if (report && !mi.clipped_to.empty())
    say(format_text("read %llu of %llu leaves: clipped to %s", (unsigned long long)mi.leaves_read,
                    (unsigned long long)mi.leaves_total, mi.clipped_to.c_str()));
  if (mi.out_of_range > 0)  // a warning even with --quiet: the image differs from the file's values
    say(format_text("warning: %s: grid \"%s\": %llu active voxels hold d̄ outside [0, 1] (range [%g, %g]); %s",
                    mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.out_of_range, mi.value_min,
                    mi.value_max,
                    scene.model.kind == ModelKind::kPhysical
                        ? "the physical model reads values below 0 as 0 and uses values above 1 as they are "
                          "(sigma_s = density_scale * d̄; docs/model.md)"
                        : "the paper's model clamps them to [0, 1] (docs/model.md)"));
  if (report)
    say(format_text("%zu geometry item(s), %zu triangles; preset %s, step %g voxels, spp %d", scene.geometry.size(),
                    geometry.triangle_count(), scene.render.preset.c_str(), scene.render.step_voxels,
                    samples_per_pixel(scene, scene.camera.shutter_is_open() && mi.has_velocity)));
  // After the loads: they name a missing or broken input better than the digest would.
  // --resume needs the fingerprint before the render; otherwise the digests finish beside
  // it (on a core the render would otherwise wait for) and are collected before the write.
  if (o.resume) {
    const RenderFingerprint& early = digests.fingerprint();
    clock.lap("digests");
    if (already_done(output, early.id, out_region)) {
      if (!o.quiet) say(output + " is already this render (fingerprint " + early.id + "); skipped");
      return {0.0, true};
    }
  }
  if (first && geometry.degenerate_count() > 0)
    say(format_text("warning: %zu degenerate (zero-area) OBJ triangles were skipped", geometry.degenerate_count()));

  if (first)  // warnings even with --quiet
    for (const std::string& w : render_warnings(scene, medium)) say(w);
  if (report && scene.render.sun05 == Sun05Mode::kExact && need_direction)
    say("note: render.sun05=exact integrates G0 per neighbour particle (about 1 ms "
        "each); --set render.sun05=table is ~10^4 times faster at ~1e-4 relative error");
  // The Sun05 tables are built once per process on first use: a phase of its own, so that
  // the wait before the first progress line is explained.
  if (report && need_direction && scene.render.sun05 == Sun05Mode::kTable) {
    if (!o.quiet) say("Sun05 tables: from the cache, or built once per machine ...");
    const std::string how = sun05_table_origin();
    if (!o.quiet) say("Sun05 tables: " + how);
  }
  // The frame is not held: its bands go to the EXR as they finish, and only their
  // luminance (8 bytes a pixel) is kept; the preview is made from the EXR read back.
  LuminanceAccumulator luminance(out_region.pixels());
  Frame shape;
  shape.width = out_region.width();
  shape.height = out_region.height();
  shape.x0 = out_region.x0;
  shape.y0 = out_region.y0;
  shape.full_width = scene.camera.width;
  shape.full_height = scene.camera.height;
  ExrBandWriter bands(output, shape, scene.camera.pixel_aspect);
  const RenderStats st = render_bands(scene, medium, geometry, progress, region, &cache, [&](const Frame& band) {
    bands.write(band);
    luminance.add(band);
  });
  clock.lap("render");
  const RenderFingerprint fp = digests.fingerprint();
  const std::string input_hashes = digests.hashes();
  if (!o.resume) clock.lap("digests");

  const std::map<std::string, std::array<double, 16>> matrices{{"worldToCamera", world_to_camera(scene.camera)},
                                                                 {"worldToNDC", world_to_ndc(scene.camera)}};
  const auto attributes = frame_attributes(scene, st, o, fp, input_hashes, region);
  bands.finish(attributes, matrices);
  clock.lap("write exr");
  // One pass over the beauty's luminance (linear-time selection) serves the auto exposure,
  // the all-black warning and the report.
  const LuminanceStats lum = luminance.stats();
  double exposure = scene.render.exposure;
  if (scene.render.exposure_auto) {
    if (held && held->held) {
      exposure = held->stops;
    } else {
      exposure = auto_exposure(lum);
      if (held) *held = {true, exposure};
    }
  }
  double saturated = 0;  // the preview's fraction of pixels at full white
  if (!preview.empty()) {
    saturated = write_preview_of_exr(preview, output, exposure);
    clock.lap("write preview");
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  if (!(lum.max > 0) && !region)  // a tile of sky may well be 0
    say("warning: the whole image is 0: no light reaches the dust or a surface the camera "
        "sees; check the warnings above, the lights' intensity and aim, and what casts shadows "
        "(geometry[].casts_shadow)");

  if (report) {
    for (size_t i = 0; i < st.shadow.size(); ++i) say(format_text("light %zu shadows: %s", i, st.shadow[i].c_str()));
    say(format_text("%llu camera rays, %llu march steps (%.3g M/s), %llu neighbour particles, "
                    "%llu shadow queries, %llu neighbour-segment queries; %s (setup %s), peak memory %s",
                    (unsigned long long)st.camera_rays, (unsigned long long)st.steps,
                    st.seconds > 0 ? st.steps / st.seconds * 1e-6 : 0.0, (unsigned long long)st.neighbours,
                    (unsigned long long)st.shadow_queries, (unsigned long long)st.segment_queries,
                    format_duration(st.seconds).c_str(), format_duration(st.setup_seconds).c_str(),
                    format_bytes(st.peak_memory).c_str()));
    say(format_text("luminance: median %.4g, 90%% %.4g, 99%% %.4g, 99.9%% %.4g, max %.4g; %.1f%% of pixels are 0",
                    lum.p50, lum.p90, lum.p99, lum.p999, lum.max, 100.0 * lum.zero_fraction));
    if (!preview.empty())
      say(format_text("preview exposure %+.2f stops%s; %.1f%% of pixels at full white", exposure,
                      !scene.render.exposure_auto ? ""
                      : held ? " (auto: the first frame's 99th percentile at the tone curve's knee, held for the "
                               "sequence)"
                             : " (auto: the 99th percentile at the tone curve's knee; pin it with --exposure for a "
                               "sequence rendered frame by frame)",
                      100.0 * saturated));
    if (st.cached_voxels > 0)
      say(format_text("light cache: %llu voxels lit once, each shared by %.3g samples",
                      (unsigned long long)st.cached_voxels, double(st.steps) / double(st.cached_voxels)));
    say("time: " + clock.text());
    say("wrote " + output + (preview.empty() ? "" : " and ") + preview);
  }
  return {seconds, false};
}

}  // namespace

void check_render_outputs(const RenderJob& o) {
  if (o.scene_file.empty()) throw InputError("missing SCENE.json (see --help)");
  if (o.output.empty()) throw InputError("missing -o OUT.exr");
  // Write what the extension says, or refuse: -o is always a multi-layer EXR.
  if (!ends_with_exr(o.output))
    throw InputError("-o " + o.output + ": the output is a multi-layer float EXR; name it *.exr (for a "
                     "picture add --preview NAME.png or NAME.jpg)");
  if (!o.preview.empty() && preview_format(o.preview) == PreviewFormat::kUnknown)
    throw InputError("--preview " + o.preview + ": expected a name ending in .png, .jpg or .jpeg");
}

void probe_render_outputs(const RenderJob& o) {
  for (const auto& [opt, path] : {std::pair<const char*, std::string>{"-o", o.output}, {"--preview", o.preview}}) {
    if (path.empty()) continue;
    const auto dir = std::filesystem::absolute(path).parent_path();
    if (!std::filesystem::is_directory(dir))
      throw InputError(std::string(opt) + " " + path + ": directory " + dir.string() + " does not exist");
    AtomicOutput::probe(path);  // read-only or full: exit 3 now, not after the render
  }
}

void render_job(const Scene& scene, const RenderJob& o, Progress& progress, const MessageSink& say) {
  // The frames: one (no --frames), or a sequence whose -o, --preview and volume.path
  // carry a run of '#' for the frame number. Everything is checked before the first
  // frame renders: a bad list or a missing frame file writes nothing.
  const bool sequence = !o.frames.empty();
  const std::vector<int64_t> frames = job_frames(o.frames, 0, o.output, "-o");
  if (sequence && !o.preview.empty()) check_frame_pattern(o.preview, frames, "--preview");
  if (!sequence && has_frame_pattern(scene.volume.path))
    throw InputError(o.scene_file + ": volume.path " + scene.volume.path + " is a frame pattern ('#'); give --frames");
  if (o.skip_existing && !sequence) throw InputError("--skip-existing: needs --frames");
  std::vector<FrameJob> jobs;
  for (int64_t f : frames) {
    FrameJob j{f, scene, sequence ? frame_path(o.output, f) : o.output,
               sequence && !o.preview.empty() ? frame_path(o.preview, f) : o.preview, {}};
    j.scene.volume.path = sequence ? frame_path(scene.volume.path, f) : scene.volume.path;
    if (sequence) apply_keys(j.scene, f);
    if (sequence && !std::filesystem::exists(j.scene.volume.path))
      throw InputError(o.scene_file + ": volume.path: frame " + std::to_string(f) + ": " + j.scene.volume.path +
                       " does not exist");
    std::vector<std::string> inputs{o.scene_file, j.scene.volume.path};
    for (const auto& g : scene.geometry)
      if (g.kind == GeometryKind::kObj) inputs.push_back(g.path);
    refuse_output_over_input(j.output, inputs, "-o");
    if (!j.preview.empty()) {
      refuse_output_over_input(j.preview, inputs, "--preview");
      if (j.preview == j.output) throw InputError("--preview: must differ from -o");
    }
    j.inputs = std::move(inputs);
    jobs.push_back(std::move(j));
  }

  // Built once for the whole sequence: the Embree scene (and, process-wide, the Sun05 table);
  // keys that move the geometry rebuild it for each frame whose items differ.
  const auto t_geo = std::chrono::steady_clock::now();
  const Geometry geometry(scene.geometry);
  const double geometry_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_geo).count();
  std::unique_ptr<Geometry> keyed;
  std::string keyed_items;
  HeldExposure held;
  bool reported = false;  // the full report and the warnings: once, for the first frame rendered
  RenderCache cache;      // shadow maps: rebuilt only when a light, the bounds or the camera offset change
  std::vector<double> times;
  size_t skipped = 0;
  for (size_t i = 0; i < jobs.size(); ++i) {
    const FrameJob& j = jobs[i];
    if (o.skip_existing && std::filesystem::exists(j.output)) {
      ++skipped;
      continue;
    }
    if (sequence && !o.quiet)
      say(format_text("frame %lld (%zu/%zu) %s -> %s", (long long)j.frame, i + 1, jobs.size(),
                      j.scene.volume.path.c_str(), j.output.c_str()));
    const std::string items = scene.keys.moves_geometry() ? j.scene.resolved.value("geometry", Json()).dump() : "";
    if (!items.empty() && items != keyed_items) {
      keyed.reset();
      keyed = std::make_unique<Geometry>(j.scene.geometry);
      keyed_items = items;
    }
    const FrameResult r = render_frame(o, j, keyed ? *keyed : geometry, cache, !o.quiet && !reported, !reported,
                                       sequence ? &held : nullptr, progress, say);
    reported = true;
    if (!r.skipped) times.push_back(r.seconds);
    else ++skipped;
    if (sequence && !o.quiet && !r.skipped)
      say(format_text("frame %lld took %s", (long long)j.frame, format_duration(r.seconds).c_str()));
  }
  if (sequence && !o.quiet) {
    std::vector<double> later(times.size() > 1 ? times.begin() + 1 : times.end(), times.end());
    std::sort(later.begin(), later.end());
    say(format_text("%zu frame(s) rendered, %zu skipped; geometry %s once, shadow maps built %zu time(s), "
                    "reused %zu; first frame %s, later frames median %s",
                    times.size(), skipped, format_duration(geometry_s).c_str(), cache.built, cache.reused,
                    format_duration(times.empty() ? 0.0 : times.front()).c_str(),
                    later.empty() ? "-" : format_duration(later[later.size() / 2]).c_str()));
  }
}

std::map<std::string, std::string> frame_attributes(const Scene& scene, const RenderStats& st, const RenderJob& o,
                                                    const RenderFingerprint& fp, const std::string& input_hashes,
                                                    const std::optional<PixelRegion>& region) {
  std::map<std::string, std::string> attrs;
  attrs["shaft:scene"] = scene.resolved.dump();
  attrs["shaft:version"] = o.tool;
  attrs["shaft:libraries"] = library_versions();
  attrs["shaft:seed"] = std::to_string(scene.render.seed);
  attrs["shaft:render_seconds"] = std::to_string(st.seconds);
  attrs["shaft:setup_seconds"] = std::to_string(st.setup_seconds);
  // The once-per-process Sun05 table build is part of the setup but no knob's cost
  // (bench/trade_study.py takes it out); it was built during setup iff the table is used.
  if (needs_direction(scene.model) && scene.render.sun05 == Sun05Mode::kTable)
    attrs["shaft:sun05_table_seconds"] = std::to_string(sun05::default_table_build_seconds());
  attrs["shaft:date"] = iso_time();
  attrs["shaft:volume"] = scene.volume.path;
  attrs["shaft:scene_file"] = std::filesystem::absolute(o.scene_file).lexically_normal().string();
  attrs["shaft:command_line"] = o.command_line;
  attrs["shaft:input_hashes"] = input_hashes;
  attrs["shaft:fingerprint"] = fp.id;
  attrs["shaft:inputs"] = fp.inputs;
  if (region) attrs["shaft:region"] = region->text();
  return attrs;
}

}  // namespace shaft
