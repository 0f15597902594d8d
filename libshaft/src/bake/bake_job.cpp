#include "shaft/bake/bake.h"

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "shaft/core/error.h"
#include "shaft/core/frames.h"
#include "shaft/core/output_file.h"

namespace shaft {
namespace {

// The summary of one baked file: its grids, voxels, bounds, density range, memory and times.
void say_summary(const Recipe& r, const BakedGrids& g, const std::string& path, double write_s,
                 const MessageSink& say) {
  const auto& s = g.stats;
  const double vs = r.domain.voxel_size;
  const auto& b = s.index_bounds;
  say("wrote " + path);
  say(format_text("  grids          %s (float, fog volume)%s", r.output.density_name.c_str(),
                  g.direction ? (", " + r.output.direction_name + " (vec3s, unit)").c_str() : ""));
  say(format_text("  voxel size     %g world units", vs));
  say(format_text("  active voxels  %llu in %llu leaf nodes", (unsigned long long)s.active_voxels,
                  (unsigned long long)s.leaves));
  // The outer edges of the active voxels (voxel i spans (i ± ½)·vs), as shaft-render reports them.
  say(format_text("  world bounds   (%g, %g, %g) .. (%g, %g, %g) (active voxels' outer edges)",
                  (b.min().x() - 0.5) * vs, (b.min().y() - 0.5) * vs, (b.min().z() - 0.5) * vs,
                  (b.max().x() + 0.5) * vs, (b.max().y() + 0.5) * vs, (b.max().z() + 0.5) * vs));
  say(format_text("  density        min %.6g  max %.6g  mean %.6g", s.density_min, s.density_max, s.density_mean));
  say("  memory         " + format_bytes(s.memory_bytes));
  say(format_text("  time           bake %s (%.1f M voxels/s), write %s", format_duration(s.seconds).c_str(),
                  s.seconds > 0 ? s.active_voxels / s.seconds * 1e-6 : 0.0, format_duration(write_s).c_str()));
}

}  // namespace

void bake_job(const Recipe& recipe, const BakeJob& job, Progress& progress, const MessageSink& say) {
  if (job.output.empty()) throw InputError("-o OUT.vdb is required (see shaft-bake --help)");
  // Every frame is checked before the first is baked: a bad list writes nothing.
  const bool sequence = !job.frames.empty();
  const std::vector<int64_t> frames = job_frames(job.frames, recipe.motion.start_frame, job.output, "-o");
  if (job.skip_existing && !sequence) throw InputError("--skip-existing: needs --frames");
  if (sequence && frames.size() > 1 && !recipe.motion.enabled && !job.quiet)
    say("note: " + recipe.source + " has no motion section: every frame is the same still field");
  std::vector<std::string> paths;
  for (int64_t f : frames) {
    paths.push_back(frame_path(job.output, f));
    refuse_output_over_input(paths.back(), recipe.inputs(), "-o");
  }
  const double max_memory = job.max_memory.empty() ? 0.0 : parse_memory_size(job.max_memory, "--max-memory");
  AtomicOutput::probe(paths.front());  // fail on an unwritable path before the bake, not after

  size_t done = 0, skipped = 0;
  BakeCarry carry;  // a turbulent flow's checkpoint, carried from frame to frame
  const auto start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < frames.size(); ++i) {
    if (job.skip_existing && std::filesystem::exists(paths[i])) {
      ++skipped;
      continue;
    }
    if (sequence && !job.quiet)
      say(format_text("frame %lld (%zu/%zu) t = %g s -> %s", (long long)frames[i], i + 1, frames.size(),
                      recipe.motion.enabled ? recipe.motion.time_of(frames[i]) : 0.0, paths[i].c_str()));
    // Each frame is written through a temporary name and renamed: an interrupted sequence
    // leaves the finished frames and no partial one.
    const BakedGrids grids = bake_frame(recipe, frames[i], carry, progress, max_memory);
    const auto t0 = std::chrono::steady_clock::now();
    write_baked(recipe, grids, paths[i]);
    const double write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!job.quiet && (!sequence || frames.size() == 1)) say_summary(recipe, grids, paths[i], write_s, say);
    ++done;
  }
  if (sequence && !job.quiet) {
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    say(format_text("%zu frame(s) written, %zu skipped (existing), %s (%s per frame)", done, skipped,
                    format_duration(total).c_str(), format_duration(done ? total / double(done) : 0.0).c_str()));
  }
}

}  // namespace shaft
