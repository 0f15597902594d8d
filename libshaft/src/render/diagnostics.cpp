#include "shaft/render/diagnostics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <glm/geometric.hpp>

#include "shaft/core/math.h"
#include "shaft/core/progress.h"
#include "shaft/render/lights.h"

namespace shaft {
namespace {

constexpr int kRays = 2048;

// The i-th of n directions spread evenly (spherical Fibonacci) over the cap of half-angle
// `half` around the unit axis a.
dvec3 cap_direction(const dvec3& a, double half, int i, int n) {
  const double cos_max = std::cos(half);
  const double z = 1.0 - (1.0 - cos_max) * (i + 0.5) / n;
  const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
  const double phi = 2.0 * kPi * std::fmod(i * 0.6180339887498949, 1.0);
  // The frame's (u, v) taken as (−u, −v): the directions of this bundle since it was
  // introduced, bit for bit (negation is exact).
  dvec3 u, v;
  orthonormal_frame(a, u, v);
  return z * a - r * (std::cos(phi) * u + std::sin(phi) * v);
}

}  // namespace

LightReach light_reach(const Light& light, const Medium& medium, const ModelParams& model) {
  const MediumInfo& mi = medium.info();
  const dvec3 centre = 0.5 * (mi.world_min + mi.world_max);
  const double radius = 0.5 * glm::length(mi.world_max - mi.world_min) + mi.voxel_size;
  const LightModel lm(light, 0.5 * mi.voxel_size);
  auto sampler = medium.make_sampler(std::numeric_limits<float>::max());
  const bool clipped = !mi.clipped_to.empty();
  const double step = 0.5 * mi.voxel_size;
  // Coloured media: the most extinguished channel (the one that goes dark first).
  const dvec3 sigma_rgb = model.density_scale + model.absorption;
  const double sigma_t = std::max({sigma_rgb.x, sigma_rgb.y, sigma_rgb.z});

  LightReach out;
  std::vector<double> depths;
  std::vector<Span> spans;
  const auto trace = [&](const dvec3& o, const dvec3& d, double t_max) {
    ++out.rays;
    sampler->spans(o, d, 0.0, t_max, spans);
    double sum = 0;
    bool hit = false, unread = false;
    for (const Span& s : spans) {
      for (double t = s.t0 + 0.5 * step; t < s.t1; t += step) {
        bool active = false;
        const float v = sampler->density(o + t * d, false, active);
        if (active && v > 0.f) {
          hit = true;
          sum += double(v) * step;
        } else if (active && clipped) {
          unread = unread || sampler->unread(o + t * d);
        }
      }
    }
    if (unread) {  // dust the clipped load did not read: its depth is unknown
      ++out.rays_unread;
    } else if (hit) {
      ++out.rays_in_dust;
      depths.push_back(sigma_t * sum);
    }
  };

  if (light.type == LightType::kDirectional) {
    // Parallel rays over the disc that covers the volume, starting outside it.
    const dvec3 d = light.direction;
    dvec3 u, v;  // used as (−u, −v), as in cap_direction
    orthonormal_frame(d, u, v);
    const int side = int(std::sqrt(double(kRays)));
    for (int j = 0; j < side; ++j)
      for (int i = 0; i < side; ++i) {
        const double a = (2.0 * (i + 0.5) / side - 1.0) * radius, b = (2.0 * (j + 0.5) / side - 1.0) * radius;
        trace(centre - radius * d - a * u - b * v, d, 2.0 * radius);
      }
  } else {
    const dvec3 to_centre = centre - light.position;
    const double dist = glm::length(to_centre);
    const bool outside = dist > radius;
    // The cap of directions toward the volume's bounding sphere (the whole sphere from inside).
    const dvec3 cap_axis = outside ? to_centre / dist : dvec3(0, 0, 1);
    const double cap_half = outside ? std::asin(std::min(1.0, radius / dist)) : kPi;
    const double t_max = dist + radius;
    const bool spot = light.type == LightType::kSpot;
    const double cone = light.cone_angle_deg * kPi / 180.0;
    if (spot && cone < cap_half) {
      for (int i = 0; i < kRays; ++i) trace(light.position, cap_direction(light.direction, cone, i, kRays), t_max);
    } else {
      for (int i = 0; i < kRays; ++i) {
        const dvec3 d = cap_direction(cap_axis, cap_half, i, kRays);
        if (spot && !(lm.profile(light.position + d) > 0)) continue;
        trace(light.position, d, t_max);
      }
    }
  }
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + long(depths.size() / 2), depths.end());
    out.median_optical_depth = depths[depths.size() / 2];
  }
  return out;
}

std::vector<std::string> render_warnings(const Scene& scene, const Medium& medium) {
  std::vector<std::string> out;
  const bool physical = scene.model.kind == ModelKind::kPhysical;
  const MediumInfo& mi = medium.info();
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& l = scene.lights[i];
    const std::string key = "lights[" + std::to_string(i) + "]";
    if (!(l.intensity > 0) || !(l.color.x > 0 || l.color.y > 0 || l.color.z > 0)) {
      const char* what = l.intensity > 0 ? "color" : "intensity";
      out.push_back("warning: " + scene.file + ": " + key + "." + what + " is 0: this light adds nothing; raise " +
                    key + "." + what);
      continue;
    }
    if (l.type == LightType::kAmbient) continue;  // reaches everything, unshadowed
    const LightReach reach = light_reach(l, medium, scene.model);
    if (reach.rays_in_dust == 0 && reach.rays_unread == 0) {
      out.push_back(format_text(
                    "warning: %s: %s reaches no active voxel of the dust (%d rays from it, none met "
                    "the volume at (%g, %g, %g) .. (%g, %g, %g)); aim %s.%s at the volume%s",
                    scene.file.c_str(), key.c_str(), reach.rays, mi.world_min.x, mi.world_min.y, mi.world_min.z,
                    mi.world_max.x, mi.world_max.y, mi.world_max.z, key.c_str(),
                    l.type == LightType::kPoint ? "position" : "direction",
                    l.type == LightType::kSpot ? " or widen its cone_angle" : ""));
    } else if (physical && reach.median_optical_depth > kThickOpticalDepth) {
      // Scaling σ_s (all channels alike) by 2/τ brings the median depth of the most
      // extinguished channel (light_reach's) to 2 when σ_a is small beside it.
      const double f = 2.0 / reach.median_optical_depth;
      const dvec3 ds = scene.model.density_scale;
      const auto rgb = [](const dvec3& v) {
        char b[96];
        if (v.x == v.y && v.y == v.z) std::snprintf(b, sizeof b, "%g", v.x);
        else std::snprintf(b, sizeof b, "[%g, %g, %g]", v.x, v.y, v.z);
        return std::string(b);
      };
      const dvec3 st = ds + scene.model.absorption;
      const bool grey = st.x == st.y && st.y == st.z;
      out.push_back(format_text(
                    "warning: %s: the medium is optically thick toward %s: optical depth %.3g across "
                    "the dust along its rays (median%s; transmittance e^-%.3g = %.2g), so little light gets in; lower "
                    "model.density_scale (now %s) to about %s for an optical depth of 2",
                    scene.file.c_str(), key.c_str(), reach.median_optical_depth, grey ? "" : ", the densest channel",
                    reach.median_optical_depth, std::exp(-reach.median_optical_depth), rgb(ds).c_str(),
                    rgb(ds * f).c_str()));
    }
  }
  return out;
}

}  // namespace shaft
