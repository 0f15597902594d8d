// shaft-bake: density parameters → .vdb (particle density d̄ and neighbour directions).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/frames.h"
#include "shaft/core/output_file.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "tool_common.h"

namespace {

struct Options {
  std::string recipe;
  std::string output;
  std::vector<std::string> overrides;
  int threads = 0;
  int64_t seed = -1;
  std::string max_memory;
  bool quiet = false;
  bool help_recipe = false;
  bool schema = false;
  bool print_resolved = false;
  std::string frames;
  bool skip_existing = false;
  bool velocity = false;
};

void print_summary(const shaft::Recipe& r, const shaft::BakedGrids& g, const std::string& path, double write_s) {
  const auto& s = g.stats;
  const double vs = r.domain.voxel_size;
  const auto& b = s.index_bounds;
  std::fprintf(stderr, "shaft-bake: wrote %s\n", path.c_str());
  std::fprintf(stderr, "  grids          %s (float, fog volume)%s\n", r.output.density_name.c_str(),
               g.direction ? (", " + r.output.direction_name + " (vec3s, unit)").c_str() : "");
  std::fprintf(stderr, "  voxel size     %g world units\n", vs);
  std::fprintf(stderr, "  active voxels  %llu in %llu leaf nodes\n", (unsigned long long)s.active_voxels,
               (unsigned long long)s.leaves);
  // The outer edges of the active voxels (voxel i spans (i ± ½)·vs), as shaft-render reports them.
  std::fprintf(stderr, "  world bounds   (%g, %g, %g) .. (%g, %g, %g) (active voxels' outer edges)\n",
               (b.min().x() - 0.5) * vs, (b.min().y() - 0.5) * vs, (b.min().z() - 0.5) * vs, (b.max().x() + 0.5) * vs,
               (b.max().y() + 0.5) * vs, (b.max().z() + 0.5) * vs);
  std::fprintf(stderr, "  density        min %.6g  max %.6g  mean %.6g\n", s.density_min, s.density_max,
               s.density_mean);
  std::fprintf(stderr, "  memory         %s\n", shaft::format_bytes(s.memory_bytes).c_str());
  std::fprintf(stderr, "  time           bake %s (%.1f M voxels/s), write %s\n", shaft::format_duration(s.seconds).c_str(),
               s.seconds > 0 ? s.active_voxels / s.seconds * 1e-6 : 0.0, shaft::format_duration(write_s).c_str());
}

int run(int argc, char** argv) {
  Options opt;
  CLI::App app{"shaft-bake " + shaft::version() +
               ": bakes a particle-density field (log-normal CDF or Gabor noise) and a unit direction field "
               "into one OpenVDB file.\nWithout RECIPE.json the built-in default (the paper's mu = 0.5, "
               "sigma = 0.5) is baked.\nExit codes: 0 success, 2 bad input, 3 runtime failure, 130 interrupted."};
  app.add_option("recipe", opt.recipe, "recipe file (JSON); see --help-recipe for every key");
  app.add_option("-o,--output", opt.output, "output .vdb path (written to a temporary name, then renamed)");
  app.add_option("--set", opt.overrides, "override a recipe key: --set density.mu=2 (repeatable)");
  app.add_option("--threads", opt.threads, "worker threads (0: all cores); output is identical for any count");
  app.add_option("--seed", opt.seed, "seed for every random draw (overrides the recipe's seed)");
  app.add_option("--max-memory", opt.max_memory, "refuse bakes needing more memory than this (e.g. 4G)");
  app.add_option("--frames", opt.frames,
                 "bake these frames of the recipe's motion: 12, 1-48, 1-10,20 or 1-48x2; -o then needs a run of "
                 "'#' for the zero-padded frame number (dust.####.vdb)");
  app.add_flag("--skip-existing", opt.skip_existing, "with --frames: leave frames whose file exists (resume a sequence)");
  app.add_flag("--velocity", opt.velocity, "also write a `velocity` Vec3SGrid (the flow, world units/s; needs motion)");
  app.add_flag("-q,--quiet", opt.quiet, "no progress line or summary");
  app.add_flag("--help-recipe", opt.help_recipe, "print every recipe key with its default and unit");
  app.add_flag("--schema", opt.schema, "print the recipe format as JSON Schema 2020-12 (units) and exit");
  app.add_flag("--print-recipe", opt.print_resolved, "print the resolved recipe (defaults filled in) and exit");
  app.set_version_flag("--version", "shaft-bake " + shaft::version() + " (" + shaft::library_versions() + ")");
  if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-bake")) return *done;
  if (opt.help_recipe) {
    std::printf("%s", shaft::recipe_reference().c_str());
    return 0;
  }
  if (opt.schema) {
    const shaft::Json doc = shaft::json_schema_document(shaft::recipe_schema(), "urn:shaft:recipe:1", "shaft-bake recipe");
    std::printf("%s\n", doc.dump(1).c_str());
    return 0;
  }
  const shaft::tool::ThreadLimit limit(opt.threads);
  if (opt.seed < -1) throw shaft::InputError("--seed: expected a non-negative integer");
  const uint64_t seed = uint64_t(opt.seed);
  shaft::Recipe recipe = shaft::load_recipe(opt.recipe, opt.overrides, opt.seed >= 0 ? &seed : nullptr);
  if (opt.velocity) {
    if (!recipe.motion.enabled)
      throw shaft::InputError("--velocity: " + recipe.source + " has no motion section (nothing moves); add one, "
                              "e.g. --set motion.wind=[0.1,0,0]");
    std::vector<std::string> overrides = opt.overrides;
    overrides.push_back("motion.velocity=true");
    recipe = shaft::load_recipe(opt.recipe, overrides, opt.seed >= 0 ? &seed : nullptr);
  }
  if (opt.print_resolved) {
    std::printf("%s\n", recipe.resolved.dump(2).c_str());
    return 0;
  }
  if (opt.output.empty()) throw shaft::InputError("-o OUT.vdb is required (see shaft-bake --help)");
  // Every frame is checked before the first is baked: a bad list writes nothing.
  const bool sequence = !opt.frames.empty();
  const std::vector<int64_t> frames =
      sequence ? shaft::parse_frames(opt.frames, "--frames") : std::vector<int64_t>{recipe.motion.start_frame};
  if (sequence) shaft::check_frame_pattern(opt.output, frames, "-o");
  else if (shaft::has_frame_pattern(opt.output))
    throw shaft::InputError("-o " + opt.output + ": the name holds '#' (a frame pattern); give --frames");
  if (opt.skip_existing && !sequence) throw shaft::InputError("--skip-existing: needs --frames");
  if (sequence && frames.size() > 1 && !recipe.motion.enabled && !opt.quiet)
    std::fprintf(stderr, "shaft-bake: note: %s has no motion section: every frame is the same still field\n",
                 recipe.source.c_str());
  std::vector<std::string> paths;
  for (int64_t f : frames) {
    paths.push_back(shaft::frame_path(opt.output, f));
    shaft::refuse_output_over_input(paths.back(), recipe.inputs(), "-o");
  }
  const double max_memory = opt.max_memory.empty() ? 0.0 : shaft::tool::parse_memory_size(opt.max_memory, "--max-memory");
  shaft::AtomicOutput::probe(paths.front());  // fail on an unwritable path before the bake, not after

  shaft::StreamProgress progress(stderr, opt.quiet);
  size_t done = 0, skipped = 0;
  const auto start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < frames.size(); ++i) {
    if (opt.skip_existing && std::filesystem::exists(paths[i])) {
      ++skipped;
      continue;
    }
    if (sequence && !opt.quiet)
      std::fprintf(stderr, "shaft-bake: frame %lld (%zu/%zu) t = %g s -> %s\n", (long long)frames[i], i + 1,
                   frames.size(), recipe.motion.enabled ? recipe.motion.time_of(frames[i]) : 0.0, paths[i].c_str());
    // Each frame is written through a temporary name and renamed: an interrupted sequence
    // leaves the finished frames and no partial one.
    const shaft::BakedGrids grids = shaft::bake_frame(recipe, frames[i], progress, max_memory);
    const auto t0 = std::chrono::steady_clock::now();
    shaft::write_baked(recipe, grids, paths[i]);
    const double write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!opt.quiet && (!sequence || frames.size() == 1)) print_summary(recipe, grids, paths[i], write_s);
    ++done;
  }
  if (sequence && !opt.quiet) {
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "shaft-bake: %zu frame(s) written, %zu skipped (existing), %s (%s per frame)\n", done,
                 skipped, shaft::format_duration(total).c_str(),
                 shaft::format_duration(done ? total / double(done) : 0.0).c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return shaft::tool::run("shaft-bake", [&] { return run(argc, argv); });
}
