#include <algorithm>
#include <cmath>
#include <limits>

#include "camera_frame.h"
#include "shaft/core/error.h"
#include "shaft/render/render.h"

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

}  // namespace shaft
