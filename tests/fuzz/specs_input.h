// The parsers fuzz_specs drives and its oracles, shared with the gtest that replays its
// corpus (Keys.FuzzSpecsCorpusParsesOrFailsCleanly). Input layout: see fuzz_specs.cpp.
#pragma once

#include <cmath>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "shaft/core/frames.h"
#include "shaft/core/params.h"
#include "shaft/render/region.h"
#include "shaft/render/scene.h"

namespace shaft_fuzz {

/// An oracle of fuzz_specs failed: what was accepted.
struct SpecsViolation : std::logic_error {
  using std::logic_error::logic_error;
};

inline void require(bool ok, const char* what) {
  if (!ok) throw SpecsViolation(std::string("accepted ") + what);
}

inline bool finite(const shaft::dvec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

inline void frames(const std::string& text) {
  const std::vector<int64_t> list = shaft::parse_frames(text);
  require(!list.empty() && int64_t(list.size()) <= shaft::kMaxFrames, "an empty or oversized frame list");
  std::set<int64_t> seen;
  for (int64_t f : list) {
    require(f >= 0 && f <= shaft::kMaxFrame, "a frame out of range");
    require(seen.insert(f).second, "a frame listed twice");
  }
  // The same text as a file-name pattern: its '#' run replaced, or refused.
  const std::string pattern = "/tmp/x/" + text;
  shaft::check_frame_pattern(pattern, list, "-o");
  const std::string p = shaft::frame_path(pattern, list.back());
  require(!shaft::has_frame_pattern(pattern) || p != pattern, "a frame pattern left unreplaced");
}

inline void region(const std::string& text, bool tile, int w, int h) {
  const shaft::PixelRegion r = tile ? shaft::parse_tile(text, w, h) : shaft::parse_region(text, w, h);
  require(r.x0 >= 0 && r.y0 >= 0 && r.x0 < r.x1 && r.y0 < r.y1 && r.x1 <= w && r.y1 <= h, "a region outside the frame");
}

inline void keys(const std::string& text) {
  shaft::Json doc = shaft::parse_json_text(text, "fuzz.json");
  shaft::Scene s = shaft::parse_scene(std::move(doc), "/tmp/fuzz/scene.json", "/tmp/fuzz");
  for (int64_t frame : {int64_t(0), int64_t(1), int64_t(7), int64_t(48), int64_t(999999999)}) {
    shaft::Scene t = s;
    try {
      shaft::apply_keys(t, frame);
    } catch (const shaft::InputError&) {
      continue;
    }
    const shaft::Camera& c = t.camera;
    require(finite(c.from) && finite(c.to) && c.fov_deg > 0 && c.fov_deg < 180, "a keyed camera that is not finite");
    const shaft::dvec3 fwd = glm::normalize(c.to - c.from), right = glm::normalize(glm::cross(fwd, c.up));
    require(finite(fwd) && finite(right) && std::fabs(glm::length(right) - 1) < 1e-6, "a degenerate keyed camera");
    for (const auto& l : t.lights) {
      require(finite(l.position) && finite(l.color) && std::isfinite(l.intensity) && l.intensity >= 0,
              "a keyed light that is not finite");
      require(std::fabs(glm::length(l.direction) - 1.0) < 1e-9, "a keyed light direction that is not a unit vector");
    }
  }
}


/// Runs one input (first byte: the parser); InputError is a clean refusal and is swallowed,
/// SpecsViolation (an oracle) is thrown.
inline void run_specs(const std::string& bytes) {
  if (bytes.empty()) return;
  const char mode = bytes[0];
  const std::string text = bytes.substr(1);
  try {
    if (mode == 'f') {
      frames(text);
    } else if (mode == 'r' || mode == 't') {
      if (text.size() < 2) return;
      const int w = 1 + uint8_t(text[0]), h = 1 + uint8_t(text[1]);
      region(text.substr(2), mode == 't', w, h);
    } else {
      keys(text);
    }
  } catch (const shaft::InputError&) {
  }
}

}  // namespace shaft_fuzz
