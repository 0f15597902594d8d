// The input layout of fuzz_scene, shared with the gtest that replays its corpus: the scene
// text, optionally followed by NUL-separated "key=value" overrides (as `--set` passes them).
#pragma once

#include <string>
#include <vector>

namespace shaft_fuzz {

/// The `--set` overrides after the first NUL of `bytes` (none without a NUL).
inline std::vector<std::string> scene_overrides(const std::string& bytes) {
  std::vector<std::string> out;
  for (size_t at = bytes.find('\0'); at != std::string::npos && at < bytes.size();) {
    const size_t next = bytes.find('\0', at + 1);
    out.push_back(bytes.substr(at + 1, next == std::string::npos ? std::string::npos : next - at - 1));
    at = next;
  }
  return out;
}

}  // namespace shaft_fuzz
