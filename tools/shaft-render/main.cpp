// shaft-render: renders dust in a shaft of light (the paper's model) from a scene file.
// A thin front end: options → load → report → render → write; errors map to exit codes
// in shaft::tool::run.
#include <cstdio>
#include <filesystem>
#include <ctime>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "shaft/io/image_io.h"
#include "shaft/render/fingerprint.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/render.h"
#include "shaft/render/scene.h"
#include "shaft/sun05/sun05.h"
#include "tool_common.h"

namespace {

struct Options {
  std::string scene, output, preset, preview, list_grids, max_memory;
  std::string region, tile;  // farm: a part of the frame (render/region.h)
  bool resume = false;
  std::vector<std::string> sets;
  int threads = 0;
  long long seed = -1;
  bool quiet = false, help_scene = false;
};

std::string iso_time() {
  char buf[32];
  const std::time_t t = std::time(nullptr);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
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

int render_main(const Options& o) {
  if (o.scene.empty()) throw shaft::InputError("missing SCENE.json (see --help)");
  if (o.output.empty()) throw shaft::InputError("missing -o OUT.exr");
  shaft::tool::ThreadLimit limit(o.threads);
  // Fail before the render, not after it, when an output cannot be written.
  for (const auto& [opt, path] : {std::pair<const char*, std::string>{"-o", o.output}, {"--preview", o.preview}}) {
    if (path.empty()) continue;
    const auto dir = std::filesystem::absolute(path).parent_path();
    if (!std::filesystem::is_directory(dir))
      throw shaft::InputError(std::string(opt) + " " + path + ": directory " + dir.string() + " does not exist");
  }
  shaft::SceneOptions so;
  so.overrides = o.sets;
  if (o.seed >= 0) so.overrides.push_back("render.seed=" + std::to_string(o.seed));
  so.preset = o.preset;
  const shaft::Scene scene = shaft::load_scene(o.scene, so);

  std::vector<std::string> inputs{o.scene, scene.volume.path};
  for (const auto& g : scene.geometry)
    if (g.kind == shaft::GeometryKind::kObj) inputs.push_back(g.path);
  shaft::refuse_output_over_input(o.output, inputs, "-o");
  if (!o.preview.empty()) {
    shaft::refuse_output_over_input(o.preview, inputs, "--preview");
    if (o.preview == o.output) throw shaft::InputError("--preview: must differ from -o");
  }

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
  const shaft::Medium medium(scene.volume, need_direction);
  const shaft::MediumInfo& mi = medium.info();
  if (!o.quiet) {
    std::fprintf(stderr,
                 "shaft-render: loaded %s: grid \"%s\": %llu active voxels, voxel %g, world bounds "
                 "(%g, %g, %g) .. (%g, %g, %g), values [%g, %g]; direction grid: %s\n",
                 mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.active_voxels, mi.voxel_size,
                 mi.world_min.x, mi.world_min.y, mi.world_min.z, mi.world_max.x, mi.world_max.y, mi.world_max.z,
                 mi.value_min, mi.value_max, mi.has_direction ? mi.direction_grid.c_str() : "none");
  }
  if (mi.out_of_range > 0)  // a warning even with --quiet: the image differs from the file's values
    std::fprintf(stderr,
                 "shaft-render: warning: %s: grid \"%s\": %llu active voxels hold d̄ outside [0, 1] (range [%g, %g]); "
                 "they are clamped to [0, 1]\n",
                 mi.path.c_str(), mi.density_grid.c_str(), (unsigned long long)mi.out_of_range, mi.value_min,
                 mi.value_max);
  const shaft::Geometry geometry(scene.geometry);
  if (!o.quiet)
    std::fprintf(stderr, "shaft-render: %zu geometry item(s), %zu triangles; preset %s, step %g voxels, spp %d\n",
                 scene.geometry.size(), geometry.triangle_count(), scene.render.preset.c_str(),
                 scene.render.step_voxels, scene.render.spp);
  // After the loads: they name a missing or broken input better than the digest would.
  const shaft::RenderFingerprint fp = shaft::fingerprint(scene);
  if (o.resume && already_done(o.output, fp.id, out_region)) {
    if (!o.quiet) std::fprintf(stderr, "shaft-render: %s is already this render (fingerprint %s); skipped\n",
                               o.output.c_str(), fp.id.c_str());
    return shaft::kExitOk;
  }
  if (geometry.degenerate_count() > 0)
    std::fprintf(stderr, "shaft-render: warning: %zu degenerate (zero-area) OBJ triangles were skipped\n",
                 geometry.degenerate_count());

  if (!o.quiet && scene.render.sun05 == shaft::Sun05Mode::kExact && shaft::needs_direction(scene.model))
    std::fprintf(stderr, "shaft-render: note: render.sun05=exact integrates G0 per neighbour particle (about 1 ms "
                         "each); --set render.sun05=table is ~10^4 times faster at ~1e-4 relative error\n");
  shaft::StreamProgress progress(stderr, o.quiet);
  const shaft::Frame frame = shaft::render(scene, medium, geometry, progress, region);
  const auto& st = frame.stats;

  std::map<std::string, std::string> attrs;
  attrs["shaft:scene"] = scene.resolved.dump();
  attrs["shaft:version"] = "shaft-render " + shaft::version();
  attrs["shaft:libraries"] = shaft::library_versions();
  attrs["shaft:seed"] = std::to_string(scene.render.seed);
  attrs["shaft:render_seconds"] = std::to_string(st.seconds);
  attrs["shaft:setup_seconds"] = std::to_string(st.setup_seconds);
  // The once-per-process Sun05 table build is part of the setup but no knob's cost
  // (bench/trade_study.py takes it out); it was built during setup iff the table is used.
  if (shaft::needs_direction(scene.model) && scene.render.sun05 == shaft::Sun05Mode::kTable)
    attrs["shaft:sun05_table_seconds"] = std::to_string(shaft::sun05::default_table_build_seconds());
  attrs["shaft:date"] = iso_time();
  attrs["shaft:volume"] = mi.path;
  attrs["shaft:fingerprint"] = fp.id;
  attrs["shaft:inputs"] = fp.inputs;
  if (region) attrs["shaft:region"] = out_region.text();
  shaft::write_exr(o.output, frame, attrs);
  if (!o.preview.empty()) shaft::write_png_preview(o.preview, frame, scene.render.exposure);

  if (!o.quiet) {
    for (size_t i = 0; i < st.shadow.size(); ++i)
      std::fprintf(stderr, "shaft-render: light %zu shadows: %s\n", i, st.shadow[i].c_str());
    std::fprintf(stderr,
                 "shaft-render: %llu camera rays, %llu march steps (%.3g M/s), %llu neighbour particles, "
                 "%llu shadow queries; %s (setup %s), peak memory %s\n",
                 (unsigned long long)st.camera_rays, (unsigned long long)st.steps,
                 st.seconds > 0 ? st.steps / st.seconds * 1e-6 : 0.0, (unsigned long long)st.neighbours,
                 (unsigned long long)st.shadow_queries, shaft::format_duration(st.seconds).c_str(),
                 shaft::format_duration(st.setup_seconds).c_str(), shaft::format_bytes(st.peak_memory).c_str());
    std::fprintf(stderr, "shaft-render: wrote %s%s%s\n", o.output.c_str(), o.preview.empty() ? "" : " and ",
                 o.preview.c_str());
  }
  return shaft::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return shaft::tool::run("shaft-render", [&]() -> int {
    Options o;
    CLI::App app{"shaft-render " + shaft::version() +
                 ": renders dust in a shaft of light from a scene file: Shin & Olano's model, or\n"
                 "physical single scattering (model.name: physical; docs/physical.md).\n"
                 "Exit codes: 0 ok, 2 bad input, 3 runtime failure, 130 interrupted."};
    app.add_option("scene", o.scene, "scene file (JSON, version 1; see --help-scene)");
    app.add_option("-o,--output", o.output, "output EXR (beauty R,G,B,A + Io, Is, depth.Z, steps.Y)");
    app.add_option("--preset", o.preset, "draft | preview | final | reference (overrides the file's render knobs)");
    app.add_option("--set", o.sets, "override a scene key, e.g. --set render.step=0.5 (repeatable)");
    app.add_option("--threads", o.threads, "worker threads (0: all cores)");
    app.add_option("--seed", o.seed, "seed of the samples: sub-pixel positions and march jitter (render.seed)");
    app.add_option("--preview", o.preview, "also write an exposed sRGB 8-bit PNG");
    app.add_option("--max-memory", o.max_memory,
                   "refuse renders whose frame, shadow maps and grids need more memory than this (e.g. 4G)");
    app.add_option("--region", o.region, "render only pixels [X0, X1) × [Y0, Y1) (X0,Y0,X1,Y1; y = 0 the top row)");
    app.add_option("--tile", o.tile, "render only tile I of N (I/N, 0-based; docs/farm.md); merge with shaft-merge");
    app.add_flag("--resume", o.resume, "skip the render when -o already holds it (same fingerprint and region)");
    app.add_flag("--quiet", o.quiet, "no progress or report on stderr");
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
}
