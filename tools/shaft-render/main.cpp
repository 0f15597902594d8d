// shaft-render: renders dust in a shaft of light (the paper's model) from a scene file.
// A thin front end: options → the library's render job (render/sequence.h: frames, tiles,
// digests, EXR and preview) → its lines on stderr; errors map to exit codes in
// shaft::tool::run.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "shaft/io/vdb_io.h"
#include "shaft/render/scene.h"
#include "shaft/render/sequence.h"
#include "tool_common.h"

namespace {

struct Options {
  shaft::RenderJob job;
  std::string preset, list_grids, exposure;
  std::vector<std::string> sets;
  int threads = 0;
  long long seed = -1;
  bool help_scene = false, schema = false;
};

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

int render_main(const Options& o) {
  shaft::check_render_outputs(o.job);
  shaft::tool::ThreadLimit limit(o.threads);
  shaft::probe_render_outputs(o.job);  // fail before the render, not after it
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
  const shaft::Scene scene = shaft::load_scene(o.job.scene_file, so);
  shaft::StreamProgress progress(stderr, o.job.quiet);
  shaft::RenderJob job = o.job;
  // The leaf buffers about to be read: on huge pages, faulted in by every worker.
  job.before_load = [](double grid_bytes) { shaft::tool::ready_heap(uint64_t(grid_bytes)); };
  shaft::render_job(scene, job, progress, shaft::tool::stderr_messages("shaft-render"));
  return shaft::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  const int code = shaft::tool::run("shaft-render", [&]() -> int {
    shaft::tool::prefer_huge_pages();  // the grids' leaf buffers: tens of thousands of page faults fewer
    Options o;
    shaft::RenderJob& job = o.job;
    job.command_line = quote_command_line(argc, argv);
    job.tool = "shaft-render " + shaft::version();
    CLI::App app{"shaft-render " + shaft::version() +
                 ": renders dust in a shaft of light from a scene file: Shin & Olano's model, or\n"
                 "physical single scattering (model.name: physical; docs/physical.md).\n"
                 "Exit codes: 0 ok, 2 bad input, 3 runtime failure, 130 interrupted."};
    app.footer("Caches: the Sun05 tables and the input files' digests are kept in $SHAFT_CACHE_DIR (else\n"
               "$XDG_CACHE_HOME/shaft, else ~/.cache/shaft; SHAFT_CACHE_DIR=off: none). docs/render.md, docs/sun05.md.");
    app.add_option("scene", job.scene_file, "scene file (JSON, version 1; see --help-scene)");
    app.add_option("-o,--output", job.output, "output EXR (beauty R,G,B,A + Io, Is, depth.Z, steps.Y)");
    app.add_option("--preset", o.preset, "draft | preview | final | reference (overrides the file's render knobs)");
    app.add_option("--set", o.sets, "override a scene key, e.g. --set render.step=0.5 (repeatable)");
    app.add_option("--threads", o.threads, "worker threads (0: all cores)");
    app.add_option("--seed", o.seed, "seed of the samples: sub-pixel positions and march jitter (render.seed)");
    app.add_option("--preview", job.preview, "also write an exposed, tone-mapped sRGB 8-bit picture: NAME.png or NAME.jpg");
    app.add_option("--exposure", o.exposure, "preview exposure in stops, or auto (render.exposure; default auto)");
    app.add_option("--max-memory", job.max_memory,
                   "refuse renders whose frame, shadow maps and grids need more memory than this (e.g. 4G)");
    app.add_option("--region", job.region, "render only pixels [X0, X1) × [Y0, Y1) (X0,Y0,X1,Y1; y = 0 the top row)");
    app.add_option("--tile", job.tile, "render only tile I of N (I/N, 0-based; docs/farm.md); merge with shaft-merge");
    app.add_flag("--resume", job.resume, "skip the render when -o already holds it (same fingerprint and region)");
    app.add_option("--frames", job.frames,
                   "render a sequence: 12, 1-48, 1-10,20 or 1-48x2; -o (and --preview, volume.path) then hold a run "
                   "of '#' for the zero-padded frame number (out.####.exr); keys are evaluated per frame");
    app.add_flag("--skip-existing", job.skip_existing, "with --frames: leave frames whose output exists");
    app.add_flag("-q,--quiet", job.quiet, "no progress or report on stderr");
    app.add_option("--list-grids", o.list_grids, "print the grids of a .vdb file and exit");
    app.add_flag("--help-scene", o.help_scene, "print the scene key reference and exit");
    app.add_flag("--schema", o.schema, "print the scene format as JSON Schema 2020-12 (units, presets) and exit");
    app.set_version_flag("--version", "shaft-render " + shaft::version() + " (" + shaft::library_versions() + ")");
    if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-render")) return *done;
    if (o.schema) return shaft::tool::print_schema(shaft::scene_schema(), "urn:shaft:scene:1", "shaft-render scene");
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
