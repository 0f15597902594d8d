// shaft-bake: density parameters → .vdb (particle density d̄ and neighbour directions).
// A thin front end: options → the recipe → the library's bake job (bake/bake.h: frames,
// memory check, files, summary) → its lines on stderr.
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "tool_common.h"

namespace {

struct Options {
  shaft::BakeJob job;  // -o, --frames, --skip-existing, --max-memory, -q
  std::string recipe;
  std::vector<std::string> overrides;
  int threads = 0;
  int64_t seed = -1;
  bool help_recipe = false;
  bool schema = false;
  bool print_resolved = false;
  bool velocity = false;
};

int run(int argc, char** argv) {
  Options opt;
  CLI::App app{"shaft-bake " + shaft::version() +
               ": bakes a particle-density field (log-normal CDF or Gabor noise) and a unit direction field "
               "into one OpenVDB file.\nWithout RECIPE.json the built-in default (the paper's mu = 0.5, "
               "sigma = 0.5) is baked.\nExit codes: 0 success, 2 bad input, 3 runtime failure, 130 interrupted."};
  app.add_option("recipe", opt.recipe, "recipe file (JSON); see --help-recipe for every key");
  app.add_option("-o,--output", opt.job.output, "output .vdb path (written to a temporary name, then renamed)");
  app.add_option("--set", opt.overrides, "override a recipe key: --set density.mu=2 (repeatable)");
  app.add_option("--threads", opt.threads, "worker threads (0: all cores); output is identical for any count");
  app.add_option("--seed", opt.seed, "seed for every random draw (overrides the recipe's seed)");
  app.add_option("--max-memory", opt.job.max_memory, "refuse bakes needing more memory than this (e.g. 4G)");
  app.add_option("--frames", opt.job.frames,
                 "bake these frames of the recipe's motion: 12, 1-48, 1-10,20 or 1-48x2; -o then needs a run of "
                 "'#' for the zero-padded frame number (dust.####.vdb)");
  app.add_flag("--skip-existing", opt.job.skip_existing, "with --frames: leave frames whose file exists (resume a sequence)");
  app.add_flag("--velocity", opt.velocity, "also write a `velocity` Vec3SGrid (the flow, world units/s; needs motion)");
  app.add_flag("-q,--quiet", opt.job.quiet, "no progress line or summary");
  app.add_flag("--help-recipe", opt.help_recipe, "print every recipe key with its default and unit");
  app.add_flag("--schema", opt.schema, "print the recipe format as JSON Schema 2020-12 (units) and exit");
  app.add_flag("--print-recipe", opt.print_resolved, "print the resolved recipe (defaults filled in) and exit");
  app.set_version_flag("--version", "shaft-bake " + shaft::version() + " (" + shaft::library_versions() + ")");
  if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-bake")) return *done;
  if (opt.help_recipe) {
    std::printf("%s", shaft::recipe_reference().c_str());
    return 0;
  }
  if (opt.schema) return shaft::tool::print_schema(shaft::recipe_schema(), "urn:shaft:recipe:1", "shaft-bake recipe");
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
  shaft::StreamProgress progress(stderr, opt.job.quiet);
  shaft::bake_job(recipe, opt.job, progress, shaft::tool::stderr_messages("shaft-bake"));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return shaft::tool::run("shaft-bake", [&] { return run(argc, argv); });
}
