// Sun05 quadrature forms: the integrals of docs/sun05.md, "Singularity-free forms", evaluated
// by adaptive Gauss–Kronrod. These are the exact mode and the source of every table entry.
#include <array>
#include <cmath>
#include <mutex>

#include "sun05_math.h"

namespace shaft::sun05::detail {

GaussRule gauss_legendre(int n) {
  GaussRule r;
  r.x.resize(n);
  r.w.resize(n);
  for (int i = 0; i < n; ++i) {
    double x = std::cos(kPi * (i + 0.75) / (n + 0.5));  // Tricomi's initial guess
    double dp = 1;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = x;  // Bonnet's recursion for P_n(x) and P_{n−1}(x)
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      if (n == 1) p0 = 1;
      dp = n * (x * p1 - p0) / (x * x - 1);
      const double dx = p1 / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    r.x[i] = x;
    r.w[i] = 2 / ((1 - x * x) * dp * dp);
  }
  return r;
}

const GaussRule& gauss_rule(int n) {
  static std::array<GaussRule, 65> rules;
  static std::array<std::once_flag, 65> once;
  n = std::clamp(n, 1, 64);
  std::call_once(once[n], [n] { rules[n] = gauss_legendre(n); });
  return rules[n];
}

namespace {

constexpr double kRel = 1e-12;  // inner tolerance: well below the outer 1e-10

// Regularised lower incomplete gamma P_k(z) of integer order k (k odd ≤ 7 here): the series
// e^{−z} Σ_{j≥k} z^j/j! for small z (no cancellation), the complement for larger z.
double p_gamma(int k, double z) {
  if (!(z < 1e300)) return 1.0;
  if (z < 2.0 * k) {
    double term = std::exp(-z), sum = 0;
    for (int j = 1; j <= k; ++j) term *= z / j;
    for (int j = k; j < k + 60 && term > 1e-18 * sum; ++j) {
      sum += term;
      term *= z / (j + 1);
    }
    return std::min(1.0, sum);
  }
  double term = std::exp(-z), sum = 0;
  for (int j = 0; j < k; ++j) {
    sum += term;
    term *= z / (j + 1);
  }
  return std::max(0.0, 1.0 - sum);
}

}  // namespace

double H_exact(double u, double eta, double rel) {
  if (!(eta > 0)) return 0.0;
  eta = std::min(eta, kHalfPi);
  // H(u, η) = η − O(u ln(1/u)): below u = 1e-200 the correction is far below rounding.
  if (!(u > 1e-200)) return eta;
  const double w = std::cos(eta) / std::sin(eta);  // w = tan v
  if (u >= 1) {
    // x = tan ξ − tan v = y/u: H = (1/u) ∫₀^∞ e^{−y} / (1 + (w + y/u)²) dy; e^{−50} is
    // negligible against the integral, which exceeds ~0.3/(u(1+w²)).
    auto f = [&](double y) { const double t = w + y / u; return std::exp(-y) / (1 + t * t); };
    return integrate(f, {0.0, 1.0, 5.0, 15.0, 50.0}, rel) / u;
  }
  // u < 1: the same x-form, on x = L s/(1 − s), L = 1 + w, s ∈ [0, 1): the algebraic 1/x²
  // tail and the exponential cut-off at x ~ 1/u both become smooth in s (no trigonometry).
  const double L = 1 + w;
  auto f = [&](double s) {
    const double r = 1 - s;
    if (!(r > 0)) return 0.0;
    const double x = L * s / r, t = w + x;
    return std::exp(-u * x) * L / (r * r * (1 + t * t));
  };
  std::vector<double> pts{0.0, 1.0, 0.5};
  for (double k : {0.1, 1.0, 10.0, 100.0}) {
    const double x = k / u;  // where u x = k
    pts.push_back(x / (L + x));
  }
  return integrate(f, pts, rel);
}

double H_asymptotic(double u, double eta) {
  if (!(eta > 0)) return 0.0;
  // Watson's lemma on H = ∫₀^∞ e^{−ux} g(x) dx, g = 1/(1 + (w + x)²), w = cot η:
  // H ~ Σ g^{(k)}(0)/u^{k+1}; with s = sin η, c = cos η the derivatives are
  // g = s², g' = −2 s c s², g'' = (6c² − 2s²) s⁴, g''' = 24 s c (s² − c²) s⁴,
  // g'''' = 24 (s⁴ − 10 c² s² + 5 c⁴) s⁴. The next term is below 2e-8 relative at u = 100.
  const double s = std::sin(eta), c = std::cos(eta), s2 = s * s;
  const double r = 1 / u;
  const double series = 1 + r * (-2 * s * c + r * ((6 * c * c - 2 * s2) * s2 +
                        r * (24 * s * c * (s2 - c * c) * s2 +
                        r * 24 * (s2 * s2 - 10 * c * c * s2 + 5 * c * c * c * c) * s2)));
  return s2 * r * series;
}

double F_quad(double u, double v, double rel) {
  if (!(v > 0)) return 0.0;
  v = std::min(v, kHalfPi);
  if (!(u > 1e-200)) return v;  // F = v − O(u ln(1/u)), far below rounding
  if (u >= 1) {
    // y = u tan ξ: F = (1/u) ∫₀^{u tan v} e^{−y}/(1 + (y/u)²) dy, cut at y = 50.
    const double top = std::min(u * std::tan(v), 50.0);
    auto f = [&](double y) { const double t = y / u; return std::exp(-y) / (1 + t * t); };
    std::vector<double> pts{0.0, top};
    for (double p : {1.0, 5.0, 15.0})
      if (p < top) pts.push_back(p);
    return integrate(f, pts, rel) / u;
  }
  auto f = [&](double x) { return std::exp(-u * std::tan(x)); };
  std::vector<double> pts{0.0, v};
  for (double k : {0.1, 1.0, 10.0, 100.0}) {
    const double x = std::atan(k / u);  // where u tan ξ = k
    if (x < v) pts.push_back(x);
  }
  return integrate(f, pts, rel);
}

double F_asymptotic(double u, double v) {
  if (!(v > 0)) return 0.0;
  const double z = v >= kHalfPi ? INFINITY : u * std::tan(v);
  const double r2 = 1 / (u * u);
  return (p_gamma(1, z) - r2 * (2 * p_gamma(3, z) - r2 * (24 * p_gamma(5, z) -
          r2 * 720 * p_gamma(7, z)))) / u;
}

double C_lobe(double n, double gamma, double mu, int order) {
  mu = std::clamp(mu, -1.0, 1.0);
  const double a = std::cos(gamma) * mu;
  const double b = std::sin(gamma) * std::sqrt(std::max(0.0, (1 - mu) * (1 + mu)));
  if (!(b > 1e-300)) return a > 0 ? 2 * kPi * std::pow(a, n) : 0.0;
  if (a <= -b) return 0.0;
  const double phi0 = a >= b ? kPi : std::acos(-a / b);  // horizon of the lobe on the cone
  if (n == 1) {
    if (a >= b) return 2 * kPi * a;
    return std::max(0.0, 2 * (a * phi0 + std::sqrt((b - a) * (b + a))));
  }
  auto g = [&](double p) { return std::pow(std::max(0.0, a + b * std::cos(p)), n); };
  // The lobe peaks at φ = 0 with width σ ≈ √((a + b)/(n b)); split there.
  const double sigma = std::sqrt((a + b) / (n * b));
  std::vector<double> pts{0.0, phi0};
  for (double k : {1.5, 4.0})
    if (k * sigma < phi0) pts.push_back(k * sigma);
  if (order <= 0) return 2 * integrate(g, pts, kRel);
  std::sort(pts.begin(), pts.end());
  const GaussRule& rule = gauss_rule(order);
  double sum = 0;
  for (size_t i = 0; i + 1 < pts.size(); ++i) {
    const double c = 0.5 * (pts[i] + pts[i + 1]), h = 0.5 * (pts[i + 1] - pts[i]);
    for (int k = 0; k < order; ++k) sum += rule.w[k] * h * g(c + h * rule.x[k]);
  }
  return 2 * sum;
}

std::vector<double> gamma_breaks(double n, double mu) {
  const double theta = std::acos(std::clamp(mu, -1.0, 1.0));
  const double g1 = std::abs(kHalfPi - theta);
  std::vector<double> pts{0.0, kPi, g1, kPi - g1};
  for (int m = 1; m <= 26; ++m) pts.push_back(std::ldexp(kPi, -m));
  if (n > 1) {
    for (double k : {-3.0, -1.0, 1.0, 3.0}) {
      const double g = theta + k / std::sqrt(n);
      if (g > 0 && g < kPi) pts.push_back(g);
    }
  }
  std::sort(pts.begin(), pts.end());
  std::vector<double> out;
  for (double p : pts)
    if (out.empty() || p - out.back() > 1e-12) out.push_back(p);
  if (out.back() < kPi) out.back() = kPi;
  return out;
}

double surface_scaled_quad(double n, double T, double mu) {
  T = std::max(T, 0.0);
  auto f = [&](double g) {
    const double c = C_lobe(n, g, mu, 0);
    return c > 0 ? c * H_exact(T * std::sin(g), 0.5 * (kPi - g)) : 0.0;
  };
  std::vector<double> pts = gamma_breaks(n, mu);
  if (T > 1) {
    for (double k : {0.1, 1.0, 10.0}) {
      const double g = k / T;  // the near-light feature of H(T sin γ, ·) sits at γ ~ 1/T
      if (g < kPi) pts.push_back(g);
    }
  }
  return integrate(f, pts, 1e-10);
}

double airlight_ray_integral(double c, double h, double T_vp, int order) {
  const double T_eff = std::hypot(c, h);
  const double T_end = std::min(T_vp, T_eff + 30.0);  // beyond: below e^{−60} of the peak
  if (!(T_end > 0)) return 0.0;
  const double gap = c > 0 ? h * h / (T_eff + c) : T_eff - c;  // T_eff − c without cancellation
  auto f = [&](double t) {
    const double d = t - c;
    const double tau2 = d * d + h * h, tau = std::sqrt(tau2);
    // exponent t + τ − T_eff ≥ 0 (triangle inequality), formed without cancellation
    const double ex = t <= T_eff ? 2 * t * gap / (tau + T_eff - t) : (t - T_eff) + tau;
    return std::exp(-ex) / tau2;
  };
  if (order > 0) {
    const GaussRule& rule = gauss_rule(order);
    const double m = 0.5 * T_end;
    double sum = 0;
    for (int k = 0; k < order; ++k) sum += rule.w[k] * f(m + m * rule.x[k]);
    return sum * m;
  }
  std::vector<double> pts{0.0, T_end};
  for (double k : {-100.0, -10.0, -1.0, 0.0, 1.0, 10.0, 100.0}) {
    const double t = c + k * h;
    if (t > 0 && t < T_end) pts.push_back(t);
  }
  return integrate(f, pts, 1e-11);
}

}  // namespace shaft::sun05::detail
