// The header of a rendered frame's EXR: the attributes shaft-render writes (the resolved
// scene, versions, seed, timings, the fingerprint and the inputs' digests) and OpenEXR's
// standard camera matrices. One assembly for every front end that writes frames (the
// shaft-render tool, the Python module), so that their files agree.
#pragma once

#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "shaft/io/frame.h"
#include "shaft/render/fingerprint.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/scene.h"

namespace shaft {

/// What a front end knows about the run beyond the frame itself.
struct FrameHeaderRun {
  std::string scene_file;    ///< the scene file as given ("" when the scene had no file)
  std::string command_line;  ///< how the frame was made, for replay
  std::optional<PixelRegion> region;  ///< a region render: its pixels (shaft:region)
};

struct FrameHeader {
  std::map<std::string, std::string> attributes;
  std::map<std::string, std::array<double, 16>> matrices;  ///< worldToCamera, worldToNDC
  double pixel_aspect = 1.0;
};

/// The SHA-256 of every input file as a JSON object {absolute path: "sha256:..."}
/// (shaft:input_hashes). Throws InputError when one cannot be read.
std::string input_sha256_json(const std::vector<std::string>& inputs);

/// The header of `frame` rendered from `scene` over `medium`; `input_hashes` is
/// input_sha256_json of the run's inputs. Every attribute but shaft:render_seconds,
/// shaft:setup_seconds, shaft:sun05_table_seconds, shaft:date and shaft:command_line is a
/// function of the scene, the inputs and the versions.
FrameHeader frame_header(const Scene& scene, const Frame& frame, const MediumInfo& medium,
                         const RenderFingerprint& fingerprint, const std::string& input_hashes,
                         const FrameHeaderRun& run);

/// write_exr of `frame` with `header` (io/image_io.h): atomic, RuntimeFailure on I/O errors.
void write_frame_exr(const std::string& path, const Frame& frame, const FrameHeader& header);

}  // namespace shaft
