// The camera's frame as the renderer shoots rays through it (pinhole and thin lens), shared
// by the render and the check that the camera sees the volume.
#pragma once

#include <cmath>

#include <glm/geometric.hpp>

#include "shaft/core/math.h"
#include "shaft/render/sampler.h"
#include "shaft/render/scene.h"

namespace shaft {

struct CameraFrame {
  dvec3 origin, fwd, right, up;
  double tan_half, aspect;
  double aperture, focus;  ///< thin lens: radius, distance to the plane in focus (world units)
  int width, height;

  explicit CameraFrame(const Camera& c)
      : origin(c.from), aperture(c.aperture), width(c.width), height(c.height) {
    fwd = glm::normalize(c.to - c.from);
    right = glm::normalize(glm::cross(fwd, c.up));
    up = glm::cross(right, fwd);
    tan_half = std::tan(c.fov_deg * kPi / 360.0);
    aspect = double(c.width) * c.pixel_aspect / double(c.height);
    focus = c.focus_distance > 0 ? c.focus_distance : glm::length(c.to - c.from);
  }
  // The thin lens's ray through image position (x, y) from lens point (lu, lv) ∈ [0, 1)²:
  // the pinhole ray meets the plane in focus (distance `focus` along fwd) at P; the ray
  // leaves the lens disc of radius `aperture` at the point lens_disc maps (lu, lv) to
  // (uniform in area), toward P.
  void lens_ray(double x, double y, double lu, double lv, dvec3& o, dvec3& d) const {
    d = ray(x, y);
    o = origin;
    if (!(aperture > 0)) return;
    const dvec3 p = origin + d * (focus / glm::dot(d, fwd));
    double dx, dy;
    lens_disc(lu, lv, dx, dy);
    o = origin + (aperture * dx) * right + (aperture * dy) * up;
    d = glm::normalize(p - o);
  }
  // Direction through image position (x, y) in pixels from the top-left corner.
  dvec3 ray(double x, double y) const {
    const double u = (2.0 * x / width - 1.0) * tan_half * aspect;
    const double v = (1.0 - 2.0 * y / height) * tan_half;
    return glm::normalize(fwd + u * right + v * up);
  }
};

}  // namespace shaft
