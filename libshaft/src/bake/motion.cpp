// The flow that carries the dust (docs/bake.md, "Motion").
#include "shaft/bake/motion.h"

#include <algorithm>
#include <cmath>

#include "shaft/core/hash.h"
#include "shaft/core/math.h"

namespace shaft {
namespace {

// Channel words of the turbulence potential's three components (hash.h: distinct words
// decorrelate). Kept local: adding them to hash.h's Channel would not change any draw.
constexpr uint64_t kTurbulence[3] = {0x7475726228782929ull, 0x7475726228792929ull, 0x74757262287a2929ull};
// RMS of |curl N| for N = three independent unit-gradient noises of this file, measured
// over 2^20 points (tests/bake/test_motion.cpp checks the flow's RMS speed against the
// recipe's `turbulence`).
constexpr double kUnitCurlRms = 1.2181;

inline double fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }
inline double dfade(double t) { return 30.0 * t * t * (t - 1.0) * (t - 1.0); }

}  // namespace

double GradientNoise::eval(double x, double y, double z, Vec3d& grad) const {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int32_t ix = int32_t(fx), iy = int32_t(fy), iz = int32_t(fz);
  const double p[3] = {x - fx, y - fy, z - fz};
  const double s[3] = {fade(p[0]), fade(p[1]), fade(p[2])};
  const double ds[3] = {dfade(p[0]), dfade(p[1]), dfade(p[2])};
  double value = 0.0;
  grad = {0.0, 0.0, 0.0};
  for (int c = 0; c < 8; ++c) {
    const int cx = (c >> 2) & 1, cy = (c >> 1) & 1, cz = c & 1;
    // A unit gradient uniform on the sphere (hat-box theorem) from the corner's hash.
    const uint64_t h = hash_coord(ix + cx, iy + cy, iz + cz, key_);
    const double gz = 1.0 - 2.0 * unit_double(h);
    const double r = std::sqrt(std::max(0.0, 1.0 - gz * gz));
    const double phi = 2.0 * kPi * unit_double(mix64(h));
    const double g[3] = {r * std::cos(phi), r * std::sin(phi), gz};
    const double d[3] = {p[0] - cx, p[1] - cy, p[2] - cz};
    const double dot = g[0] * d[0] + g[1] * d[1] + g[2] * d[2];
    // Weight Π w_i with w_i = s_i (corner 1) or 1 − s_i (corner 0), and its derivatives.
    const double w[3] = {cx ? s[0] : 1.0 - s[0], cy ? s[1] : 1.0 - s[1], cz ? s[2] : 1.0 - s[2]};
    const double dw[3] = {cx ? ds[0] : -ds[0], cy ? ds[1] : -ds[1], cz ? ds[2] : -ds[2]};
    const double W = w[0] * w[1] * w[2];
    value += W * dot;
    grad[0] += dw[0] * w[1] * w[2] * dot + W * g[0];
    grad[1] += w[0] * dw[1] * w[2] * dot + W * g[1];
    grad[2] += w[0] * w[1] * dw[2] * dot + W * g[2];
  }
  return value;
}

Flow::Flow(const MotionSpec& spec, uint64_t seed) : spec_(spec), seed_(seed) {
  drift_ = {spec.wind[0], spec.wind[1], spec.wind[2] - spec.settle};
  scale_ = spec.turbulence / kUnitCurlRms;
  if (spec.step > 0.0) {
    step_ = spec.step;
  } else if (spec.turbulence > 0.0) {
    step_ = 0.125 * std::min(spec.time_scale, spec.length_scale / spec.turbulence);
  } else {
    step_ = 1e300;
  }
}

Vec3d Flow::curl_at(const Vec3d& q, int64_t key) const {
  Vec3d g[3];
  for (int i = 0; i < 3; ++i) {
    const GradientNoise n(hash_words(kTurbulence[i], seed_, uint64_t(key)));
    n.eval(q[0], q[1], q[2], g[i]);
  }
  // curl ψ for ψ = (N0, N1, N2): (∂y N2 − ∂z N1, ∂z N0 − ∂x N2, ∂x N1 − ∂y N0).
  return {g[2][1] - g[1][2], g[0][2] - g[2][0], g[1][0] - g[0][1]};
}

Vec3d Flow::turbulence(const Vec3d& p, double t) const {
  if (!(spec_.turbulence > 0.0)) return {0.0, 0.0, 0.0};
  // The potential renews over time_scale: ψ = cos(πs/2)·ψ_k + sin(πs/2)·ψ_{k+1}, s the
  // smoothstep of the phase within key k. The weights' squares sum to 1, so the flow's
  // statistics do not pulse; any linear mix of curls is still divergence-free.
  const double tau = t / spec_.time_scale;
  const double kf = std::floor(tau);
  const double f = tau - kf;
  const double s = f * f * (3.0 - 2.0 * f);
  const double w0 = std::cos(0.5 * kPi * s), w1 = std::sin(0.5 * kPi * s);
  const int64_t k = int64_t(kf);
  const double inv_l = 1.0 / spec_.length_scale;
  const Vec3d q{p[0] * inv_l, p[1] * inv_l, p[2] * inv_l};
  const Vec3d a = curl_at(q, k), b = curl_at(q, k + 1);
  return {scale_ * (w0 * a[0] + w1 * b[0]), scale_ * (w0 * a[1] + w1 * b[1]), scale_ * (w0 * a[2] + w1 * b[2])};
}

Vec3d Flow::velocity(const Vec3d& p, double t) const {
  const Vec3d v = turbulence(p, t);
  return {drift_[0] + v[0], drift_[1] + v[1], drift_[2] + v[2]};
}

Vec3d Flow::trace(const Vec3d& p, double from, double to) const {
  const double t = from - to;
  if (uniform()) return {p[0] - drift_[0] * t, p[1] - drift_[1] * t, p[2] - drift_[2] * t};
  if (t == 0.0) return p;
  // dx/ds = v(x, s) from s = from to s = to in n equal steps (RK4).
  const int64_t n = std::max<int64_t>(1, int64_t(std::ceil(std::fabs(t) / step_ - 1e-9)));
  const double h = (to - from) / double(n);
  Vec3d x = p;
  double s = from;
  auto add = [](const Vec3d& a, const Vec3d& b, double c) { return Vec3d{a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2]}; };
  for (int64_t i = 0; i < n; ++i) {
    const Vec3d k1 = velocity(x, s);
    const Vec3d k2 = velocity(add(x, k1, 0.5 * h), s + 0.5 * h);
    const Vec3d k3 = velocity(add(x, k2, 0.5 * h), s + 0.5 * h);
    const Vec3d k4 = velocity(add(x, k3, h), s + h);
    for (int j = 0; j < 3; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    s = from + h * double(i + 1);
  }
  return x;
}

double normal_quantile(double p) {
  // Acklam's coefficients (central region and tails).
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                             1.383577518672690e+02, -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01, -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00, 2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  constexpr double lo = 0.02425, hi = 1.0 - lo;
  double x;
  if (p < lo) {
    const double q = std::sqrt(-2.0 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  } else if (p <= hi) {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  } else {
    const double q = std::sqrt(-2.0 * std::log1p(-p));
    x = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  }
  // One Halley step on e = Φ(x) − p.
  const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - p;
  const double u = e * std::sqrt(2.0 * kPi) * std::exp(0.5 * x * x);
  return x - u / (1.0 + 0.5 * x * u);
}

}  // namespace shaft
