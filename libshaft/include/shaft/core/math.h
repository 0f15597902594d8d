// The small numerics every stage shares: π, the double vector type, the orthonormal frames
// built around a direction, and how a vector is written into a message.
#pragma once

#include <cmath>
#include <sstream>
#include <string>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

namespace shaft {

using dvec3 = glm::dvec3;

/// π and π/2 as the nearest doubles.
inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kHalfPi = 0.5 * kPi;
/// One degree in radians.
inline constexpr double kDegree = kPi / 180.0;

/// An orthonormal frame (u, v, w) completing the unit vector w: u = normalize(h × w) with
/// h the x axis (the y axis when w is within ~26° of x), v = w × u.
inline void orthonormal_frame(const dvec3& w, dvec3& u, dvec3& v) {
  const dvec3 helper = std::fabs(w.x) < 0.9 ? dvec3(1, 0, 0) : dvec3(0, 1, 0);
  u = glm::normalize(glm::cross(helper, w));
  v = glm::cross(w, u);
}

/// A unit vector perpendicular to the unit vector f: normalize(h × f) with h the z axis (the
/// x axis when f is within ~26° of z). The shadow maps' up vector (visibility.cpp).
inline dvec3 perpendicular(const dvec3& f) {
  const dvec3 a = std::fabs(f.z) < 0.9 ? dvec3(0, 0, 1) : dvec3(1, 0, 0);
  return glm::normalize(glm::cross(a, f));
}

/// "(x, y, z)" with 6 significant digits, for messages.
inline std::string vec_text(double x, double y, double z) {
  std::ostringstream os;
  os.precision(6);
  os << "(" << x << ", " << y << ", " << z << ")";
  return os.str();
}
inline std::string vec_text(const dvec3& v) { return vec_text(v.x, v.y, v.z); }

}  // namespace shaft
