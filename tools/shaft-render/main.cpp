// shaft-render: renders dust in a shaft of light (the paper's model) from a scene file.
// A thin front end: options → load → report → render → write; errors map to exit codes
// in shaft::tool::run.
#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <tbb/task_group.h>

#include "shaft/core/error.h"
#include "shaft/core/frames.h"
#include "shaft/core/output_file.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "shaft/io/image_io.h"
#include "shaft/render/diagnostics.h"
#include "shaft/render/fingerprint.h"
#include "shaft/render/frame_header.h"
#include "shaft/render/geometry.h"
#include "shaft/render/integrator.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/render.h"
#include "shaft/render/scene.h"
#include "shaft/sun05/sun05.h"
#include "tool_common.h"

namespace {

// Above this median optical depth across the dust toward a light, the physical model's
// medium lets less than e^-8 = 0.03 % of the light through to the far side: the warning
// suggests a density_scale for an optical depth of 2 (13 % through).
constexpr double kThickOpticalDepth = 8.0;

struct Options {
  std::string scene, output, preset, preview, list_grids, max_memory, exposure, command_line;
  std::string region, tile;  // farm: a part of the frame (render/region.h)
  bool resume = false;
  std::string frames;  // a sequence: --frames, with '#' in -o and volume.path
  bool skip_existing = false;
  std::vector<std::string> sets;
  int threads = 0;
  long long seed = -1;
  bool quiet = false, help_scene = false;
};

bool ends_with_exr(const std::string& path) {
  if (path.size() < 4) return false;
  std::string ext = path.substr(path.size() - 4);
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".exr";
}

// The command line as a shell would take it back: arguments with special characters quoted.
std::string quote_command_line(int argc, char** argv) {
  std::string out;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    const bool plain = !a.empty() && a.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                                         "0123456789-_./=:,+@%") == std::string::npos;
    std::string q = "'";
    for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    q += "'";
    out += (i ? " " : "") + (plain ? a : q);
  }
  return out;
}

// Warnings that say, before the render, why its picture would be black or unreadable.
void warn_before_render(const shaft::Scene& scene, const shaft::Medium& medium) {
  const bool physical = scene.model.kind == shaft::ModelKind::kPhysical;
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const shaft::Light& l = scene.lights[i];
    const std::string key = "lights[" + std::to_string(i) + "]";
    if (!(l.intensity > 0) || !(l.color.x > 0 || l.color.y > 0 || l.color.z > 0)) {
      std::fprintf(stderr, "shaft-render: warning: %s: %s is 0: this light adds nothing; raise %s.%s\n",
                   scene.file.c_str(), (key + (l.intensity > 0 ? ".color" : ".intensity")).c_str(), key.c_str(),
                   l.intensity > 0 ? "color" : "intensity");
      continue;
    }
    if (l.type == shaft::LightType::kAmbient) continue;  // reaches everything, unshadowed
    const shaft::LightReach reach = shaft::light_reach(l, medium, scene.model);
    if (reach.rays_in_dust == 0) {
      std::fprintf(stderr,
                   "shaft-render: warning: %s: %s reaches no active voxel of the dust (%d rays from it, none met "
                   "the volume at (%g, %g, %g) .. (%g, %g, %g)); aim %s.%s at the volume%s\n",
                   scene.file.c_str(), key.c_str(), reach.rays, medium.info().world_min.x, medium.info().world_min.y,
                   medium.info().world_min.z, medium.info().world_max.x, medium.info().world_max.y,
                   medium.info().world_max.z, key.c_str(),
                   l.type == shaft::LightType::kPoint ? "position" : "direction",
                   l.type == shaft::LightType::kSpot ? " or widen its cone_angle" : "");
    } else if (physical && reach.median_optical_depth > kThickOpticalDepth) {
      // Scaling σ_s (all channels alike) by 2/τ brings the median depth of the most
      // extinguished channel (light_reach's) to 2 when σ_a is small beside it.
      const double f = 2.0 / reach.median_optical_depth;
      const shaft::dvec3 ds = scene.model.density_scale;
      const auto rgb = [](const shaft::dvec3& v) {
        char buf[96];
        if (v.x == v.y && v.y == v.z) std::snprintf(buf, sizeof buf, "%g", v.x);
        else std::snprintf(buf, sizeof buf, "[%g, %g, %g]", v.x, v.y, v.z);
        return std::string(buf);
      };
      const shaft::dvec3 st = ds + scene.model.absorption;
      const bool grey = st.x == st.y && st.y == st.z;
      std::fprintf(stderr,
                   "shaft-render: warning: %s: the medium is optically thick toward %s: optical depth %.3g across "
                   "the dust along its rays (median%s; transmittance e^-%.3g = %.2g), so little light gets in; lower "
                   "model.density_scale (now %s) to about %s for an optical depth of 2\n",
                   scene.file.c_str(), key.c_str(), reach.median_optical_depth, grey ? "" : ", the densest channel",
                   reach.median_optical_depth, std::exp(-reach.median_optical_depth), rgb(ds).c_str(),
                   rgb(ds * f).c_str());
    }
  }
}

// --region / --tile: the pixels to render (nothing: the whole frame).
std::optional<shaft::PixelRegion> region_option(const Options& o, const shaft::Scene& scene) {
  if (!o.region.empty() && !o.tile.empty()) throw shaft::InputError("--region and --tile: give one of them");
  const int w = scene.camera.width, h = scene.camera.height;
  if (!o.region.empty()) return shaft::parse_region(o.region, w, h);
  if (!o.tile.empty()) return shaft::parse_tile(o.tile, w, h);
  return std::nullopt;
}

// --resume: true when OUT already holds this render (same fingerprint and data window).
bool already_done(const std::string& path, const std::string& fingerprint, const shaft::PixelRegion& r) {
  if (!std::filesystem::exists(path)) return false;
  try {
    const shaft::ExrImage old = shaft::read_exr(path);
    const auto it = old.attributes.find("shaft:fingerprint");
    return it != old.attributes.end() && it->second == fingerprint && old.x0 == r.x0 && old.y0 == r.y0 &&
           old.width == r.width() && old.height == r.height();
  } catch (const shaft::Error&) {
    return false;  // unreadable (e.g. a truncated file): render again
  }
}

// Wall time of a frame's phases, for the report: where a frame's seconds go.
class PhaseClock {
 public:
  void lap(const char* name) {
    const auto now = std::chrono::steady_clock::now();
    char buf[32];
    std::snprintf(buf, sizeof buf, " %.3f s", std::chrono::duration<double>(now - last_).count());
    text_ += (text_.empty() ? "" : ", ") + std::string(name) + buf;
    last_ = now;
  }
  const std::string& text() const { return text_; }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
  std::string text_;
};

// The fingerprint (render/fingerprint.h) and the SHA-256 of every input (shaft:input_hashes)
// come from one read of each input, shared by the two and cached across processes while the
// file is unchanged (core/file_digests.h): they need nothing of the load, so they run as TBB
// tasks beside the load and the render (with one thread the tasks run in turn
// when waited for). They are collected before the write (before the render with --resume,
// which needs the fingerprint). Errors are kept and rethrown in a fixed order after the load:
// the load's first, since it names a missing or broken input better.
class InputDigests {
 public:
  InputDigests(const shaft::Scene& scene, const std::vector<std::string>& inputs) {
    group_.run([this, &scene] { capture(fp_error_, [&] { fp_ = shaft::fingerprint(scene); }); });
    group_.run([this, &inputs] {
      capture(hash_error_, [&] { hashes_ = shaft::input_sha256_json(inputs); });
    });
  }
  InputDigests(const InputDigests&) = delete;
  InputDigests& operator=(const InputDigests&) = delete;
  ~InputDigests() { wait(); }  // never leave a task reading after the frame is gone
  void wait() {
    if (!waited_) group_.wait();
    waited_ = true;
  }
  const shaft::RenderFingerprint& fingerprint() {
    wait();
    if (fp_error_) std::rethrow_exception(fp_error_);
    return fp_;
  }
  const std::string& hashes() {
    wait();
    if (hash_error_) std::rethrow_exception(hash_error_);
    return hashes_;
  }

 private:
  template <class F>
  static void capture(std::exception_ptr& error, F&& f) {
    try {
      f();
    } catch (...) {
      error = std::current_exception();
    }
  }
  tbb::task_group group_;
  bool waited_ = false;
  shaft::RenderFingerprint fp_;
  std::string hashes_;
  std::exception_ptr fp_error_, hash_error_;
};

// One frame: the scene (its volume.path already the frame's file) → the EXR at `output`.
// The geometry is shared by every frame of a sequence (it does not move).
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

FrameResult render_frame(const Options& o, const shaft::Scene& scene, const shaft::Geometry& geometry,
                         shaft::RenderCache& cache, const std::vector<std::string>& inputs, const std::string& output,
                         const std::string& preview, bool report, bool first, HeldExposure* held) {
  const std::optional<shaft::PixelRegion> region = region_option(o, scene);
  const shaft::PixelRegion out_region =
      region ? *region : shaft::full_region(scene.camera.width, scene.camera.height);
  const bool need_direction = shaft::needs_direction(scene.model);
  // Before anything large is allocated: frame, shadow maps and grids (from the .vdb's
  // descriptors) against --max-memory or the machine's available memory.
  const double max_memory = o.max_memory.empty() ? 0.0 : shaft::tool::parse_memory_size(o.max_memory, "--max-memory");
  const double frame_bytes = shaft::estimate_frame_memory(scene, region);
  const double grid_bytes = shaft::estimate_grid_memory(scene.volume, need_direction);
  shaft::check_memory(frame_bytes + grid_bytes, max_memory,
                      o.scene + ": this render (frame and " + std::to_string(scene.lights.size()) + " shadow map(s) " +
                          shaft::format_bytes(frame_bytes) + ", grids " + shaft::format_bytes(grid_bytes) + ")",
                      "lower camera.resolution or render.shadow_map_size, or use a coarser grid");
  const auto t0 = std::chrono::steady_clock::now();
  PhaseClock clock;
  InputDigests digests(scene, inputs);
  std::optional<shaft::Medium> loaded;
  try {
    loaded.emplace(scene.volume, need_direction);
  } catch (...) {
    digests.wait();  // the load's error wins; the digests' (if any) are dropped
    throw;
  }
  const shaft::Medium& medium = *loaded;
  clock.lap("load");
  const shaft::MediumInfo& mi = medium.info();
  if (report) {
    std::fprintf(stderr,
                 "shaft-render: loaded %s: grid \"%s\": %llu active voxels, voxel %g, world bounds "
                 "(%g, %g, %g) .. (%g, %g, %g), values [%g, %g]; direction grid: %s; particle cell %g (%s)\n",
                 mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.active_voxels, mi.voxel_size,
                 mi.world_min.x, mi.world_min.y, mi.world_min.z, mi.world_max.x, mi.world_max.y, mi.world_max.z,
                 mi.value_min, mi.value_max, mi.has_direction ? mi.direction_grid.c_str() : "none",
                 shaft::particle_unit(scene.model, mi),
                 scene.model.unit > 0 ? "model.unit" : mi.unit_voxels > 0 ? "recorded in the grid" : "the voxel size");
  }
  if (mi.out_of_range > 0)  // a warning even with --quiet: the image differs from the file's values
    std::fprintf(stderr,
                 "shaft-render: warning: %s: grid \"%s\": %llu active voxels hold d̄ outside [0, 1] (range [%g, %g]); "
                 "%s\n",
                 mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.out_of_range, mi.value_min,
                 mi.value_max,
                 scene.model.kind == shaft::ModelKind::kPhysical
                     ? "the physical model reads values below 0 as 0 and uses values above 1 as they are "
                       "(sigma_s = density_scale * d̄; docs/model.md)"
                     : "the paper's model clamps them to [0, 1] (docs/model.md)");
  if (report)
    std::fprintf(stderr, "shaft-render: %zu geometry item(s), %zu triangles; preset %s, step %g voxels, spp %d\n",
                 scene.geometry.size(), geometry.triangle_count(), scene.render.preset.c_str(),
                 scene.render.step_voxels, scene.render.spp);
  // After the loads: they name a missing or broken input better than the digest would.
  // --resume needs the fingerprint before the render; otherwise the digests finish beside
  // it (on a core the render would otherwise wait for) and are collected before the write.
  if (o.resume) {
    const shaft::RenderFingerprint& early = digests.fingerprint();
    clock.lap("digests");
    if (already_done(output, early.id, out_region)) {
      if (!o.quiet) std::fprintf(stderr, "shaft-render: %s is already this render (fingerprint %s); skipped\n",
                                 output.c_str(), early.id.c_str());
      return {0.0, true};
    }
  }
  if (first && geometry.degenerate_count() > 0)
    std::fprintf(stderr, "shaft-render: warning: %zu degenerate (zero-area) OBJ triangles were skipped\n",
                 geometry.degenerate_count());

  if (first) warn_before_render(scene, medium);  // warnings even with --quiet
  if (report && scene.render.sun05 == shaft::Sun05Mode::kExact && shaft::needs_direction(scene.model))
    std::fprintf(stderr, "shaft-render: note: render.sun05=exact integrates G0 per neighbour particle (about 1 ms "
                         "each); --set render.sun05=table is ~10^4 times faster at ~1e-4 relative error\n");
  // The Sun05 tables are built once per process on first use: a phase of its own, so that
  // the wait before the first progress line is explained.
  if (report && shaft::needs_direction(scene.model) && scene.render.sun05 == shaft::Sun05Mode::kTable) {
    if (!o.quiet) std::fprintf(stderr, "shaft-render: Sun05 tables: from the cache, or built once per machine ...\n");
    const shaft::sun05::TableCacheResult& t = shaft::sun05::default_table_info();
    const double ms = t.seconds * 1e3;
    const std::string took = ms < 1000 ? std::to_string(int(std::lround(ms))) + " ms" : shaft::format_duration(t.seconds);
    std::string how = t.loaded   ? "loaded in " + took + " from " + t.file
                      : t.stored ? "built in " + took + " and stored in " + t.file
                      : t.file.empty() ? "built in " + took + " (no cache directory)"
                                       : "built in " + took + " (could not store " + t.file + ")";
    if (!t.loaded && !t.file.empty() && !t.rejected.empty() && t.rejected != "missing")
      how += " (the cached file was " + t.rejected + ")";
    if (!o.quiet) std::fprintf(stderr, "shaft-render: Sun05 tables: %s\n", how.c_str());
  }
  shaft::StreamProgress progress(stderr, o.quiet);
  const shaft::Frame frame = shaft::render(scene, medium, geometry, progress, region, &cache);
  clock.lap("render");
  const shaft::RenderFingerprint fp = digests.fingerprint();
  const std::string input_hashes = digests.hashes();
  if (!o.resume) clock.lap("digests");
  const auto& st = frame.stats;

  shaft::FrameHeaderRun run;
  run.scene_file = o.scene;
  run.command_line = o.command_line;
  if (region) run.region = out_region;
  shaft::write_frame_exr(output, frame, shaft::frame_header(scene, frame, mi, fp, input_hashes, run));
  clock.lap("write exr");
  // One pass over the beauty's luminance (linear-time selection) serves the auto exposure,
  // the all-black warning and the report.
  const shaft::LuminanceStats lum = shaft::luminance_stats(frame);
  double exposure = scene.render.exposure;
  if (scene.render.exposure_auto) {
    if (held && held->held) {
      exposure = held->stops;
    } else {
      exposure = shaft::auto_exposure(lum);
      if (held) *held = {true, exposure};
    }
  }
  if (!preview.empty()) {
    shaft::write_preview(preview, frame, exposure);
    clock.lap("write preview");
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  if (!(lum.max > 0) && !region)  // a tile of sky may well be 0
    std::fprintf(stderr,
                 "shaft-render: warning: the whole image is 0: no light reaches the dust or a surface the camera "
                 "sees; check the warnings above, the lights' intensity and aim, and what casts shadows "
                 "(geometry[].casts_shadow)\n");

  if (report) {
    for (size_t i = 0; i < st.shadow.size(); ++i)
      std::fprintf(stderr, "shaft-render: light %zu shadows: %s\n", i, st.shadow[i].c_str());
    std::fprintf(stderr,
                 "shaft-render: %llu camera rays, %llu march steps (%.3g M/s), %llu neighbour particles, "
                 "%llu shadow queries, %llu neighbour-segment queries; %s (setup %s), peak memory %s\n",
                 (unsigned long long)st.camera_rays, (unsigned long long)st.steps,
                 st.seconds > 0 ? st.steps / st.seconds * 1e-6 : 0.0, (unsigned long long)st.neighbours,
                 (unsigned long long)st.shadow_queries, (unsigned long long)st.segment_queries,
                 shaft::format_duration(st.seconds).c_str(),
                 shaft::format_duration(st.setup_seconds).c_str(), shaft::format_bytes(st.peak_memory).c_str());
    std::fprintf(stderr,
                 "shaft-render: luminance: median %.4g, 90%% %.4g, 99%% %.4g, 99.9%% %.4g, max %.4g; %.1f%% of pixels "
                 "are 0\n",
                 lum.p50, lum.p90, lum.p99, lum.p999, lum.max, 100.0 * lum.zero_fraction);
    if (!preview.empty())
      std::fprintf(stderr, "shaft-render: preview exposure %+.2f stops%s; %.1f%% of pixels at full white\n", exposure,
                   !scene.render.exposure_auto ? ""
                   : held ? " (auto: the first frame's 99th percentile at the tone curve's knee, held for the "
                            "sequence)"
                          : " (auto: the 99th percentile at the tone curve's knee; pin it with --exposure for a "
                            "sequence rendered frame by frame)",
                   100.0 * shaft::preview_saturated_fraction(frame, exposure));
    if (st.cached_voxels > 0)
      std::fprintf(stderr, "shaft-render: light cache: %llu voxels lit once, each shared by %.3g samples\n",
                   (unsigned long long)st.cached_voxels, double(st.steps) / double(st.cached_voxels));
    std::fprintf(stderr, "shaft-render: time: %s\n", clock.text().c_str());
    std::fprintf(stderr, "shaft-render: wrote %s%s%s\n", output.c_str(), preview.empty() ? "" : " and ",
                 preview.c_str());
  }
  return {seconds, false};
}

int render_main(const Options& o) {
  if (o.scene.empty()) throw shaft::InputError("missing SCENE.json (see --help)");
  if (o.output.empty()) throw shaft::InputError("missing -o OUT.exr");
  // Write what the extension says, or refuse: -o is always a multi-layer EXR.
  if (!ends_with_exr(o.output))
    throw shaft::InputError("-o " + o.output + ": the output is a multi-layer float EXR; name it *.exr (for a "
                            "picture add --preview NAME.png or NAME.jpg)");
  if (!o.preview.empty() && shaft::preview_format(o.preview) == shaft::PreviewFormat::kUnknown)
    throw shaft::InputError("--preview " + o.preview + ": expected a name ending in .png, .jpg or .jpeg");
  shaft::tool::ThreadLimit limit(o.threads);
  // Fail before the render, not after it, when an output cannot be written.
  for (const auto& [opt, path] : {std::pair<const char*, std::string>{"-o", o.output}, {"--preview", o.preview}}) {
    if (path.empty()) continue;
    const auto dir = std::filesystem::absolute(path).parent_path();
    if (!std::filesystem::is_directory(dir))
      throw shaft::InputError(std::string(opt) + " " + path + ": directory " + dir.string() + " does not exist");
    shaft::AtomicOutput::probe(path);  // read-only or full: exit 3 now, not after the render
  }
  shaft::SceneOptions so;
  so.overrides = o.sets;
  if (o.seed >= 0) so.overrides.push_back("render.seed=" + std::to_string(o.seed));
  if (!o.exposure.empty()) {
    char* end = nullptr;
    const double e = std::strtod(o.exposure.c_str(), &end);
    if (o.exposure != "auto" && (end == o.exposure.c_str() || *end != '\0' || !(e >= -64 && e <= 64)))
      throw shaft::InputError("--exposure " + o.exposure + ": expected a number of stops in [-64, 64] or auto");
    so.overrides.push_back("render.exposure=" + (o.exposure == "auto" ? std::string("\"auto\"") : o.exposure));
  }
  so.preset = o.preset;
  const shaft::Scene scene = shaft::load_scene(o.scene, so);

  // The frames: one (no --frames), or a sequence whose -o, --preview and volume.path
  // carry a run of '#' for the frame number. Everything is checked before the first
  // frame renders: a bad list or a missing frame file writes nothing.
  const bool sequence = !o.frames.empty();
  const std::vector<int64_t> frames = sequence ? shaft::parse_frames(o.frames, "--frames") : std::vector<int64_t>{0};
  if (sequence) {
    shaft::check_frame_pattern(o.output, frames, "-o");
    if (!o.preview.empty()) shaft::check_frame_pattern(o.preview, frames, "--preview");
  } else {
    if (shaft::has_frame_pattern(o.output)) throw shaft::InputError("-o " + o.output + ": the name holds '#' (a frame pattern); give --frames");
    if (shaft::has_frame_pattern(scene.volume.path))
      throw shaft::InputError(o.scene + ": volume.path " + scene.volume.path + " is a frame pattern ('#'); give --frames");
  }
  if (o.skip_existing && !sequence) throw shaft::InputError("--skip-existing: needs --frames");
  struct Job {
    int64_t frame;
    shaft::Scene scene;
    std::string output, preview;
    std::vector<std::string> inputs;
  };
  std::vector<Job> jobs;
  for (int64_t f : frames) {
    Job j{f, scene, sequence ? shaft::frame_path(o.output, f) : o.output,
          sequence && !o.preview.empty() ? shaft::frame_path(o.preview, f) : o.preview, {}};
    j.scene.volume.path = sequence ? shaft::frame_path(scene.volume.path, f) : scene.volume.path;
    if (sequence) shaft::apply_keys(j.scene, f);
    if (sequence && !std::filesystem::exists(j.scene.volume.path))
      throw shaft::InputError(o.scene + ": volume.path: frame " + std::to_string(f) + ": " + j.scene.volume.path +
                              " does not exist");
    std::vector<std::string> inputs{o.scene, j.scene.volume.path};
    for (const auto& g : scene.geometry)
      if (g.kind == shaft::GeometryKind::kObj) inputs.push_back(g.path);
    shaft::refuse_output_over_input(j.output, inputs, "-o");
    if (!j.preview.empty()) {
      shaft::refuse_output_over_input(j.preview, inputs, "--preview");
      if (j.preview == j.output) throw shaft::InputError("--preview: must differ from -o");
    }
    j.inputs = std::move(inputs);
    jobs.push_back(std::move(j));
  }

  // Built once for the whole sequence: the Embree scene (and, process-wide, the Sun05 table).
  const auto t_geo = std::chrono::steady_clock::now();
  const shaft::Geometry geometry(scene.geometry);
  const double geometry_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_geo).count();
  HeldExposure held;
  bool reported = false;  // the full report and the warnings: once, for the first frame rendered
  shaft::RenderCache cache;  // shadow maps: rebuilt only when a light, the bounds or the camera offset change
  std::vector<double> times;
  size_t skipped = 0;
  for (size_t i = 0; i < jobs.size(); ++i) {
    const Job& j = jobs[i];
    if (o.skip_existing && std::filesystem::exists(j.output)) {
      ++skipped;
      continue;
    }
    if (sequence && !o.quiet)
      std::fprintf(stderr, "shaft-render: frame %lld (%zu/%zu) %s -> %s\n", (long long)j.frame, i + 1, jobs.size(),
                   j.scene.volume.path.c_str(), j.output.c_str());
    const FrameResult r = render_frame(o, j.scene, geometry, cache, j.inputs, j.output, j.preview,
                                       !o.quiet && !reported, !reported, sequence ? &held : nullptr);
    reported = true;
    if (!r.skipped) times.push_back(r.seconds);
    else ++skipped;
    if (sequence && !o.quiet && !r.skipped)
      std::fprintf(stderr, "shaft-render: frame %lld took %s\n", (long long)j.frame, shaft::format_duration(r.seconds).c_str());
  }
  if (sequence && !o.quiet) {
    std::vector<double> later(times.size() > 1 ? times.begin() + 1 : times.end(), times.end());
    std::sort(later.begin(), later.end());
    std::fprintf(stderr,
                 "shaft-render: %zu frame(s) rendered, %zu skipped; geometry %s once, shadow maps built %zu time(s), "
                 "reused %zu; first frame %s, later frames median %s\n",
                 times.size(), skipped, shaft::format_duration(geometry_s).c_str(), cache.built, cache.reused,
                 shaft::format_duration(times.empty() ? 0.0 : times.front()).c_str(),
                 later.empty() ? "-" : shaft::format_duration(later[later.size() / 2]).c_str());
  }
  return shaft::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  const int code = shaft::tool::run("shaft-render", [&]() -> int {
    shaft::tool::prefer_huge_pages();  // the grids' leaf buffers: tens of thousands of page faults fewer
    Options o;
    o.command_line = quote_command_line(argc, argv);
    CLI::App app{"shaft-render " + shaft::version() +
                 ": renders dust in a shaft of light from a scene file: Shin & Olano's model, or\n"
                 "physical single scattering (model.name: physical; docs/physical.md).\n"
                 "Exit codes: 0 ok, 2 bad input, 3 runtime failure, 130 interrupted."};
    app.footer("Caches: the Sun05 tables and the input files' digests are kept in $SHAFT_CACHE_DIR (else\n"
               "$XDG_CACHE_HOME/shaft, else ~/.cache/shaft; SHAFT_CACHE_DIR=off: none). docs/render.md, docs/sun05.md.");
    app.add_option("scene", o.scene, "scene file (JSON, version 1; see --help-scene)");
    app.add_option("-o,--output", o.output, "output EXR (beauty R,G,B,A + Io, Is, depth.Z, steps.Y)");
    app.add_option("--preset", o.preset, "draft | preview | final | reference (overrides the file's render knobs)");
    app.add_option("--set", o.sets, "override a scene key, e.g. --set render.step=0.5 (repeatable)");
    app.add_option("--threads", o.threads, "worker threads (0: all cores)");
    app.add_option("--seed", o.seed, "seed of the samples: sub-pixel positions and march jitter (render.seed)");
    app.add_option("--preview", o.preview, "also write an exposed, tone-mapped sRGB 8-bit picture: NAME.png or NAME.jpg");
    app.add_option("--exposure", o.exposure, "preview exposure in stops, or auto (render.exposure; default auto)");
    app.add_option("--max-memory", o.max_memory,
                   "refuse renders whose frame, shadow maps and grids need more memory than this (e.g. 4G)");
    app.add_option("--region", o.region, "render only pixels [X0, X1) × [Y0, Y1) (X0,Y0,X1,Y1; y = 0 the top row)");
    app.add_option("--tile", o.tile, "render only tile I of N (I/N, 0-based; docs/farm.md); merge with shaft-merge");
    app.add_flag("--resume", o.resume, "skip the render when -o already holds it (same fingerprint and region)");
    app.add_option("--frames", o.frames,
                   "render a sequence: 12, 1-48, 1-10,20 or 1-48x2; -o (and --preview, volume.path) then hold a run "
                   "of '#' for the zero-padded frame number (out.####.exr); keys are evaluated per frame");
    app.add_flag("--skip-existing", o.skip_existing, "with --frames: leave frames whose output exists");
    app.add_flag("-q,--quiet", o.quiet, "no progress or report on stderr");
    app.add_option("--list-grids", o.list_grids, "print the grids of a .vdb file and exit");
    app.add_flag("--help-scene", o.help_scene, "print the scene key reference and exit");
    app.set_version_flag("--version", "shaft-render " + shaft::version() + " (" + shaft::library_versions() + ")");
    if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-render")) return *done;
    if (o.help_scene) {
      std::fputs(shaft::scene_reference().c_str(), stdout);
      return shaft::kExitOk;
    }
    if (!o.list_grids.empty()) {
      std::fputs(shaft::grid_report(o.list_grids).c_str(), stdout);
      return shaft::kExitOk;
    }
    return render_main(o);
  });
  return shaft::tool::end_process(code);
}
