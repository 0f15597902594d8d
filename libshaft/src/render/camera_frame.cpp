#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "camera_frame.h"
#include "shaft/core/error.h"
#include "shaft/render/render.h"
#include "shaft/render/scene.h"

namespace shaft {
namespace {

bool ray_box(const dvec3& o, const dvec3& d, const dvec3& lo, const dvec3& hi) {
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    if (std::fabs(d[i]) < 1e-300) {
      if (o[i] < lo[i] || o[i] > hi[i]) return false;
      continue;
    }
    double a = (lo[i] - o[i]) / d[i], b = (hi[i] - o[i]) / d[i];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  return t1 >= t0;
}

}  // namespace

void check_camera_sees_volume(const Scene& scene, const MediumInfo& info) {
  const CameraFrame cam(scene.camera);
  const dvec3 lo = info.world_min, hi = info.world_max;
  const bool inside = glm::all(glm::greaterThanEqual(cam.origin, lo)) && glm::all(glm::lessThanEqual(cam.origin, hi));
  if (inside) return;
  // A grid of rays, dense enough (128 × 128) to catch a volume covering a few pixels.
  const int n = 128;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i)
      if (ray_box(cam.origin, cam.ray(double(i) / n * cam.width, double(j) / n * cam.height), lo, hi)) return;
  throw InputError(scene.file + ": the camera (from " + vec_text(scene.camera.from) + " toward " +
                   vec_text(scene.camera.to) + ") sees none of the volume " + info.path + " (world bounds " +
                   vec_text(lo) + " .. " + vec_text(hi) + "); refusing to render a black frame");
}

// The camera's matrices as Blender and compositors read them (scene.h).
std::array<double, 16> world_to_camera(const Camera& c) {
  const dvec3 fwd = glm::normalize(c.to - c.from);
  const dvec3 right = glm::normalize(glm::cross(fwd, c.up));
  const dvec3 up = glm::cross(right, fwd);
  const dvec3 axes[3] = {right, up, fwd};
  std::array<double, 16> m{};
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) m[size_t(i * 4 + j)] = axes[j][i];
    m[size_t(12 + j)] = -glm::dot(c.from, axes[j]);
  }
  m[15] = 1;
  return m;
}

std::array<double, 16> world_to_ndc(const Camera& c) {
  // The camera's pinhole as render() traces it: pixel x at u = (2x/w − 1)·tan(fov/2)·aspect.
  const double t = std::tan(c.fov_deg * kPi / 360.0);
  const double aspect = double(c.width) / double(c.height);
  double p[16] = {};
  p[0 * 4 + 0] = 0.5 / (t * aspect);  // X = x/(2 t a) + z/2 → X/z = ½ + u/2
  p[2 * 4 + 0] = 0.5;
  p[1 * 4 + 1] = -0.5 / t;            // Y = −y/(2t) + z/2: y down, as in the image
  p[2 * 4 + 1] = 0.5;
  p[3 * 4 + 2] = 1.0;                 // Z = 1 → 1/z after the division
  p[2 * 4 + 3] = 1.0;                 // W = z
  const std::array<double, 16> w = world_to_camera(c);
  std::array<double, 16> m{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) m[size_t(i * 4 + j)] += w[size_t(i * 4 + k)] * p[k * 4 + j];
  return m;
}

}  // namespace shaft
