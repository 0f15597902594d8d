// The dust's domain as a shape with a distance, shared by the bake (which voxels are active,
// and the soft boundary `domain.falloff` it bakes into d̄) and the renderer (which weights
// the paper model's constant I_o by the same ramp: docs/model.md "Edges only where the dust
// ends"). The bake records the shape on its grids as `shaft:boundary` (to_json).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "shaft/core/params.h"

namespace shaft {

struct DomainShape {
  enum class Kind { kBox, kSphere, kCone };
  Kind kind = Kind::kBox;
  std::array<double, 3> min{-1, -1, -1}, max{1, 1, 1};  ///< box, world units
  std::array<double, 3> center{0, 0, 0};                ///< sphere
  double radius = 1;
  std::array<double, 3> apex{0, 0, 2}, axis{0, 0, -1};  ///< cone (axis normalised)
  double half_angle_deg = 20, length = 4;
  double margin = 0;  ///< cone: the dilation, world units
  double cos_a = std::cos(20 * M_PI / 180), sin_a = std::sin(20 * M_PI / 180);  ///< of half_angle_deg (set_half_angle)

  /// Sets the cone's half angle (and its cosine and sine, used per point).
  void set_half_angle(double deg) {
    half_angle_deg = deg;
    cos_a = std::cos(deg * M_PI / 180.0);
    sin_a = std::sin(deg * M_PI / 180.0);
  }

  /// Signed distance-like measure, world units: ≤ 0 inside (exact for box and sphere; for
  /// the cone, the distance to its lateral surface, capped by the two end planes).
  double outside(double x, double y, double z) const {
    switch (kind) {
      case Kind::kBox: {
        const double dx = std::max(min[0] - x, x - max[0]);
        const double dy = std::max(min[1] - y, y - max[1]);
        const double dz = std::max(min[2] - z, z - max[2]);
        return std::max({dx, dy, dz});
      }
      case Kind::kSphere: {
        const double dx = x - center[0], dy = y - center[1], dz = z - center[2];
        return std::sqrt(dx * dx + dy * dy + dz * dz) - radius;
      }
      case Kind::kCone: {
        const double vx = x - apex[0], vy = y - apex[1], vz = z - apex[2];
        const double t = vx * axis[0] + vy * axis[1] + vz * axis[2];
        const double rho2 = std::max(0.0, vx * vx + vy * vy + vz * vz - t * t);
        const double lateral = std::sqrt(rho2) * cos_a - t * sin_a;
        const double caps = std::max(-t, t - length);
        return std::max(lateral, caps) - margin;
      }
    }
    return 1.0;
  }

  /// The soft boundary's weight at a point: smoothstep of the depth inside the surface over
  /// `falloff` (1 deeper than that, 0 on and outside the surface); 1 everywhere inside when
  /// falloff is 0.
  double ramp(double x, double y, double z, double falloff) const {
    const double depth = -outside(x, y, z);
    if (!(falloff > 0)) return depth >= 0 ? 1.0 : 0.0;
    const double t = std::clamp(depth / falloff, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
  }

  Json to_json(double falloff) const {
    Json j = {{"falloff", falloff}};
    switch (kind) {
      case Kind::kBox:
        j["shape"] = "box";
        j["min"] = min;
        j["max"] = max;
        break;
      case Kind::kSphere:
        j["shape"] = "sphere";
        j["center"] = center;
        j["radius"] = radius;
        break;
      case Kind::kCone:
        j["shape"] = "cone";
        j["apex"] = apex;
        j["axis"] = axis;
        j["half_angle"] = half_angle_deg;
        j["length"] = length;
        j["margin"] = margin;
        break;
    }
    return j;
  }

  /// Reads to_json's document; throws nlohmann's exceptions on a malformed one.
  static DomainShape from_json(const Json& j, double& falloff) {
    DomainShape s;
    falloff = j.at("falloff").get<double>();
    const std::string shape = j.at("shape").get<std::string>();
    if (shape == "box") {
      s.kind = Kind::kBox;
      s.min = j.at("min").get<std::array<double, 3>>();
      s.max = j.at("max").get<std::array<double, 3>>();
    } else if (shape == "sphere") {
      s.kind = Kind::kSphere;
      s.center = j.at("center").get<std::array<double, 3>>();
      s.radius = j.at("radius").get<double>();
    } else if (shape == "cone") {
      s.kind = Kind::kCone;
      s.apex = j.at("apex").get<std::array<double, 3>>();
      s.axis = j.at("axis").get<std::array<double, 3>>();
      s.set_half_angle(j.at("half_angle").get<double>());
      s.length = j.at("length").get<double>();
      s.margin = j.at("margin").get<double>();
    } else {
      throw std::invalid_argument("unknown shape \"" + shape + "\"");
    }
    return s;
  }
};

}  // namespace shaft
