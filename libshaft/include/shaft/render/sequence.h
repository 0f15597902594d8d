// A render job as shaft-render runs it: one frame or a sequence (`--frames`, '#' patterns in
// the output, preview and volume.path names, per-frame keys, `--skip-existing`, an auto
// exposure held over the sequence), the farm's region, tile and `--resume`, the memory check,
// the input digests and the EXR header attributes. The library does not print: every line
// for the user goes to the caller's `MessageSink`.
#pragma once

#include <array>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "shaft/core/progress.h"
#include "shaft/io/frame.h"
#include "shaft/render/fingerprint.h"
#include "shaft/render/region.h"
#include "shaft/render/scene.h"

namespace shaft {

/// What the caller asks of a render job (shaft-render's options).
struct RenderJob {
  std::string scene_file;      ///< the scene file as given: inputs, reports, shaft:scene_file
  std::string output;          ///< the EXR; with `frames`, a name with a run of '#'
  std::string preview;         ///< "" or a .png/.jpg name (with `frames`, a '#' run)
  std::string frames;          ///< "" (one frame) or a frame list (core/frames.h)
  bool skip_existing = false;  ///< with `frames`: leave frames whose output exists
  bool resume = false;         ///< skip a frame whose output already holds this render
  std::string region, tile;    ///< "" or `X0,Y0,X1,Y1` / `I/N` (region.h); one of them at most
  std::string max_memory;      ///< "" (the machine's available memory) or a size ("4G")
  bool quiet = false;          ///< only warnings
  std::string tool;            ///< "shaft-render 0.1.0": shaft:version
  std::string command_line;    ///< shaft:command_line
  /// Called with the grids' estimated bytes once the memory check passed, right before
  /// they are read (a tool readies its heap for them); may be empty.
  std::function<void(double grid_bytes)> before_load;
};

/// Checks the job's scene and output names (a scene file and an -o given, -o an EXR, the
/// preview a .png or .jpg). Throws InputError.
void check_render_outputs(const RenderJob& job);
/// Checks that the outputs can be written (their directories exist, a probe file can be
/// made) before the scene is read: an output that cannot be written fails now, not after a
/// render. Throws InputError, or RuntimeFailure for a read-only or full file system.
void probe_render_outputs(const RenderJob& job);

/// Renders every frame of the job with `scene` (loaded with the job's overrides), reporting
/// through `progress` and `messages` (one line each, without the tool's name). Every frame
/// is checked before the first renders: a bad list or a missing frame file writes nothing.
void render_job(const Scene& scene, const RenderJob& job, Progress& progress, const MessageSink& messages);

/// The string attributes of a frame's EXR header (docs/render.md "Output"): the resolved
/// scene, versions, seed, times, date, volume, scene file, command line, the inputs'
/// SHA-256 (`input_hashes`, JSON) and the fingerprint; `region`: the data window of a part.
std::map<std::string, std::string> frame_attributes(const Scene& scene, const RenderStats& stats,
                                                    const RenderJob& job, const RenderFingerprint& fingerprint,
                                                    const std::string& input_hashes,
                                                    const std::optional<PixelRegion>& region);

}  // namespace shaft
