// Frame sequences: `--frames` lists ("1-48", "12", "1-10,20", "1-48x2") and file-name
// patterns whose run of '#' is the zero-padded frame number ("dust.####.vdb"). Shared by
// shaft-bake, shaft-render and the farm scripts' callers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace shaft {

/// The most frames one --frames list may name (a typo such as 1-1000000000 is refused,
/// not started).
constexpr int64_t kMaxFrames = 1000000;
/// Frames are in [0, kMaxFrame].
constexpr int64_t kMaxFrame = 999999999;

/// Parses a frame list: comma-separated items, each N, A-B (A ≤ B) or A-BxS (step S ≥ 1).
/// Frames are kept in the order given; a frame listed twice, B < A, a negative or huge
/// frame, or an empty item is an InputError naming `option` and the item.
std::vector<int64_t> parse_frames(const std::string& spec, const std::string& option = "--frames");

/// True when `path`'s file name holds a run of '#'.
bool has_frame_pattern(const std::string& path);

/// `pattern` with its run of '#' replaced by `frame`, zero-padded to the run's length
/// (longer numbers keep all their digits). Throws InputError when the file name holds more
/// than one run. A path without '#' is returned unchanged.
std::string frame_path(const std::string& pattern, int64_t frame);

/// Checks a pattern against a frame list: several frames need a '#' run (else they would
/// overwrite each other); throws InputError naming `option`.
void check_frame_pattern(const std::string& pattern, const std::vector<int64_t>& frames, const std::string& option);

/// The frames of a job's `--frames` list `spec`: "" is the one frame `single`, whose output
/// `pattern` (option `option`, e.g. "-o") must hold no '#'; a list is parsed and checked
/// against `pattern` (check_frame_pattern). Throws InputError.
std::vector<int64_t> job_frames(const std::string& spec, int64_t single, const std::string& pattern,
                                const std::string& option);

}  // namespace shaft
