// libFuzzer target: the scene parser (JSON syntax, presets, `--set` overrides, every key's
// validation). parse_scene only resolves paths lexically; it opens no file, so any input
// must end in a Scene or an InputError: never a crash, hang or other exception.
// Input layout: the scene text, optionally followed by NUL-separated "key=value" overrides
// (as `--set` passes them), so the override parser is driven too.
// Beyond "no crash", an accepted scene must be one the renderer can use: a finite camera
// frame, unit light directions, finite geometry, and a resolved form that parses back.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "shaft/core/params.h"
#include "shaft/render/scene.h"
#include "scene_input.h"

namespace {

void require(bool ok, const char* what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz_scene: accepted a scene with %s\n", what);
  std::abort();
}

bool finite(const shaft::dvec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

void check_usable(const shaft::Scene& s) {
  const shaft::Camera& c = s.camera;
  require(finite(c.from) && finite(c.to) && finite(c.up), "a non-finite camera vector");
  // The frame render.cpp builds: both axes must come out as unit vectors (normalising an
  // overflowed vector gives 0 or NaN).
  const shaft::dvec3 fwd = glm::normalize(c.to - c.from), right = glm::normalize(glm::cross(fwd, c.up));
  require(finite(fwd) && finite(right) && std::fabs(glm::length(fwd) - 1) < 1e-6 &&
              std::fabs(glm::length(right) - 1) < 1e-6,
          "a degenerate camera frame");
  require(c.width >= 1 && c.height >= 1, "an empty image");
  for (const auto& l : s.lights) {
    require(finite(l.position) && finite(l.color) && std::isfinite(l.intensity), "a non-finite light");
    require(std::fabs(glm::length(l.direction) - 1.0) < 1e-9, "a light direction that is not a unit vector");
  }
  for (const auto& g : s.geometry) {
    require(finite(g.corner) && finite(g.edge_u) && finite(g.edge_v) && finite(g.box_min) && finite(g.box_max) &&
                finite(g.translate) && finite(g.scale) && finite(g.rotate_deg),
            "non-finite geometry");
    if (g.kind == shaft::GeometryKind::kQuad)
      require(glm::length(glm::cross(g.edge_u, g.edge_v)) > 0, "a degenerate quad");
  }
  require(std::isfinite(s.volume.scale) && s.volume.scale > 0 && finite(s.volume.translate), "a bad volume placement");
  require(s.render.step_voxels > 0 && std::isfinite(s.render.step_voxels), "a bad march step");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const size_t nul = bytes.find('\0');
  shaft::SceneOptions options;
  options.overrides = shaft_fuzz::scene_overrides(bytes);
  shaft::Scene scene;
  try {
    shaft::Json doc = shaft::parse_json_text(bytes.substr(0, nul), "fuzz.json");
    scene = shaft::parse_scene(std::move(doc), "/tmp/fuzz/scene.json", "/tmp/fuzz", options);
  } catch (const shaft::InputError&) {
    return 0;
  }
  check_usable(scene);
  // The resolved scene (what the EXR header stores for replay) parses back to itself.
  try {
    const shaft::Scene again = shaft::parse_scene(scene.resolved, "/tmp/fuzz/scene.json", "/tmp/fuzz");
    require(again.resolved.dump() == scene.resolved.dump(), "a resolved form that does not parse back to itself");
  } catch (const shaft::InputError& e) {
    std::fprintf(stderr, "fuzz_scene: the resolved scene is refused: %s\n", e.what());
    std::abort();
  }
  return 0;
}
