#include "shaft/render/lights.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>

#include "shaft/core/math.h"

namespace shaft {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Intersection of [a, b] with the set where q(t) = qa t² + qb t + qc ≥ 0.
// Pushes up to two intervals.
int quadratic_nonneg(double qa, double qb, double qc, double a, double b, double out[4]) {
  int n = 0;
  auto push = [&](double lo, double hi) {
    lo = std::max(lo, a);
    hi = std::min(hi, b);
    if (hi > lo) {
      out[2 * n] = lo;
      out[2 * n + 1] = hi;
      ++n;
    }
  };
  const double scale = std::max({std::fabs(qa), std::fabs(qb), std::fabs(qc), 1e-300});
  if (std::fabs(qa) < 1e-12 * scale) {  // linear
    if (std::fabs(qb) < 1e-300) {
      if (qc >= 0) push(a, b);
    } else if (qb > 0) {
      push(-qc / qb, kInf);
    } else {
      push(-kInf, -qc / qb);
    }
    return n;
  }
  const double disc = qb * qb - 4 * qa * qc;
  if (disc < 0) {
    if (qa > 0) push(a, b);
    return n;
  }
  // Stable roots (no cancellation).
  const double s = std::sqrt(disc);
  const double q = -0.5 * (qb + (qb >= 0 ? s : -s));
  double r0 = q / qa, r1 = std::fabs(q) > 0 ? qc / q : r0;
  if (r0 > r1) std::swap(r0, r1);
  if (qa > 0) {
    push(-kInf, r0);
    push(r1, kInf);
  } else {
    push(r0, r1);
  }
  return n;
}

}  // namespace

LightModel::LightModel(const Light& light, double r_min)
    : light_(light), power_(light.color * light.intensity), r_min_(r_min) {
  cos_outer_ = std::cos(light.cone_angle_deg * kDegree);
  cos_inner_ = std::cos((light.cone_angle_deg - light.soft_edge_deg) * kDegree);
}

dvec3 LightModel::to_light(const dvec3& p, double& distance) const {
  if (at_infinity()) {
    distance = kInf;
    return -light_.direction;
  }
  const dvec3 v = light_.position - p;
  const double d = glm::length(v);
  distance = std::max(d, r_min_);
  // At the light itself any direction will do; pick the spot axis's reverse.
  return d > 0 ? v / d : -light_.direction;
}

double LightModel::profile(const dvec3& p) const {
  if (light_.type != LightType::kSpot) return 1.0;
  const dvec3 v = p - light_.position;
  const double d = glm::length(v);
  if (!(d > 0)) return 1.0;
  const double c = glm::dot(v, light_.direction) / d;
  if (c <= cos_outer_) return 0.0;
  const double w = light_.axis_cosine ? c : 1.0;
  if (c >= cos_inner_) return w;
  const double x = (c - cos_outer_) / (cos_inner_ - cos_outer_);
  return w * x * x * (3 - 2 * x);
}

dvec3 LightModel::arriving(const dvec3& p) const {
  const double prof = profile(p);
  if (prof <= 0) return dvec3(0);
  if (at_infinity()) return power_;
  const double r = std::max(glm::length(light_.position - p), r_min_);
  return power_ * (prof / (r * r));
}

bool LightModel::clip(const dvec3& o, const dvec3& d, double dilate, double& t0, double& t1) const {
  if (light_.type != LightType::kSpot) return t1 > t0;
  // The cone dilated by `dilate` lies inside the cone of the same angle whose apex is
  // moved back along the axis by dilate / sin(angle). The single-nappe cone is convex
  // (angle < 90°), so its intersection with the ray is one interval.
  const double alpha = light_.cone_angle_deg * kDegree;
  const dvec3 axis = light_.direction;
  const dvec3 apex = light_.position - axis * (dilate / std::sin(alpha));
  const double c2 = std::cos(alpha) * std::cos(alpha);
  const dvec3 v = o - apex;
  const double dd = glm::dot(d, axis), vd = glm::dot(v, axis);
  double iv[4];
  const int n = quadratic_nonneg(dd * dd - c2, 2 * (dd * vd - c2 * glm::dot(d, v)), vd * vd - c2 * glm::dot(v, v),
                                 t0, t1, iv);
  // Keep the forward nappe: (p − apex)·axis ≥ 0, i.e. vd + t·dd ≥ 0.
  double lo = kInf, hi = -kInf;
  for (int i = 0; i < n; ++i) {
    double a = iv[2 * i], b = iv[2 * i + 1];
    if (dd > 0) a = std::max(a, -vd / dd);
    else if (dd < 0) b = std::min(b, -vd / dd);
    else if (vd < 0) continue;
    if (b > a) {
      lo = std::min(lo, a);
      hi = std::max(hi, b);
    }
  }
  if (!(hi > lo)) return false;
  t0 = lo;
  t1 = hi;
  return true;
}

}  // namespace shaft
