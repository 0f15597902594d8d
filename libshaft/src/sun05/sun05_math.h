// Internal numerics of the Sun05 module: quadrature rules and the singularity-free forms of
// the integrals (derivations in docs/sun05.md). Not part of the public surface.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "shaft/core/math.h"

namespace shaft::sun05::detail {

using ::shaft::kHalfPi;
using ::shaft::kPi;

// ---- quadrature --------------------------------------------------------------------------

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n; exact for degree 2n − 1).
struct GaussRule {
  std::vector<double> x, w;
};
GaussRule gauss_legendre(int n);
/// Process-wide cached rules for n ≤ 64.
const GaussRule& gauss_rule(int n);

/// One Gauss–Kronrod (7, 15) step on [a, b]; *err = |K15 − G7| (a conservative estimate).
template <class Fn>
double gk15(const Fn& f, double a, double b, double* err) {
  static constexpr double xk[8] = {0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                                   0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                                   0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                                   0.207784955007898467600689403773245, 0.0};
  static constexpr double wk[8] = {0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                                   0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                                   0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                                   0.204432940075298892414161999234649, 0.209482141084727828012999174891714};
  static constexpr double wg[4] = {0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                                   0.381830050505118944950369775488975, 0.417959183673469387755102040816327};
  const double c = 0.5 * (a + b), h = 0.5 * (b - a);
  const double fc = f(c);
  double k = wk[7] * fc, g = wg[3] * fc;
  for (int i = 0; i < 7; ++i) {
    const double fs = f(c - h * xk[i]) + f(c + h * xk[i]);
    k += wk[i] * fs;
    if (i % 2 == 1) g += wg[i / 2] * fs;
  }
  *err = std::abs((k - g) * h);
  return k * h;
}

/// Bisection until |K15 − G7| is below `tol` (halved per level) or below `floor` (the
/// roundoff level of the whole integral: a finer split could not improve the result).
template <class Fn>
double adapt(const Fn& f, double a, double b, double r, double err, double tol, double floor, int depth) {
  if (!(err > tol) || !(err > floor) || depth >= 40 || !(b - a > 1e-15 * (std::abs(a) + std::abs(b)))) return r;
  const double m = 0.5 * (a + b);
  double ea = 0, eb = 0;
  const double ra = gk15(f, a, m, &ea), rb = gk15(f, m, b, &eb);
  return adapt(f, a, m, ra, ea, 0.5 * tol, floor, depth + 1) + adapt(f, m, b, rb, eb, 0.5 * tol, floor, depth + 1);
}

/// ∫ f over [pts.front(), pts.back()], split at every point of `pts` (sorted here), to a
/// relative tolerance `rel` of the total (absolute floor `abs_floor`), by bisecting each
/// piece until its Kronrod–Gauss difference is below its share of the tolerance.
template <class Fn>
double integrate(const Fn& f, std::vector<double> pts, double rel, double abs_floor = 0.0) {
  std::sort(pts.begin(), pts.end());
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  const size_t m = pts.size();
  if (m < 2) return 0.0;
  double res[64], err[64];
  double* r = res;
  double* e = err;
  std::vector<double> big;
  if (m - 1 > 64) {
    big.resize(2 * (m - 1));
    r = big.data();
    e = big.data() + (m - 1);
  }
  double estimate = 0;
  for (size_t i = 0; i + 1 < m; ++i) {
    r[i] = gk15(f, pts[i], pts[i + 1], &e[i]);
    estimate += std::abs(r[i]);
  }
  const double tol = std::max(rel * estimate, abs_floor);
  const double span = pts.back() - pts.front();
  const double floor = 1e-15 * estimate;
  double sum = 0;
  for (size_t i = 0; i + 1 < m; ++i)
    sum += adapt(f, pts[i], pts[i + 1], r[i], e[i], tol * (pts[i + 1] - pts[i]) / span, floor, 0);
  return sum;
}

// ---- the special functions ----------------------------------------------------------------

/// e1(z) = (1 − e^{−z})/z, = 1 at z = 0 (expm1 keeps it exact for small z).
inline double e1(double z) { return z < 1e-300 ? 1.0 : -std::expm1(-z) / z; }

/// H(u, η) = ∫_v^{π/2} exp(−u·(tan ξ − tan v)) dξ with v = π/2 − η: the complement of F,
/// with the factor e^{−u tan v} taken out, so that
///   F(u, π/2) − F(u, v) = e^{−u tan v}·H(u, π/2 − v).
/// Bounded by η, finite everywhere, H(0, η) = η, H(u, 0) = 0. By adaptive quadrature.
double H_exact(double u, double eta, double rel = 1e-12);
/// H for u ≥ kTableUMax by its large-u expansion (Watson's lemma), relative error < 1e-8.
double H_asymptotic(double u, double eta);

/// F(u, v) by adaptive quadrature (relative tolerance ~1e-12).
double F_quad(double u, double v, double rel = 1e-12);
/// F for large u (u ≥ kTableUMax) by its expansion: (1/u)[P1(z) − 2 P3(z)/u² + 24 P5(z)/u⁴],
/// z = u tan v, P_k the regularised lower incomplete gamma of integer order k.
double F_asymptotic(double u, double v);

/// C_n(γ, μ) = ∫₀^{2π} max(0, cos γ·μ + sin γ·√(1−μ²)·cos φ)ⁿ dφ: the azimuthal integral of
/// the clipped lobe around an axis at angle acos μ from the light, on the cone at angle γ
/// around the light. Closed form for n = 1; Gauss–Legendre (`order` nodes per piece) or
/// adaptive (order = 0) otherwise.
double C_lobe(double n, double gamma, double mu, int order);

/// Break points of the γ integral of e^{T}·Gn: kinks of C_n (|π/2 − θ|, π − |π/2 − θ|),
/// the lobe's width (n > 1), and a geometric grading toward γ = 0.
std::vector<double> gamma_breaks(double n, double mu);

/// e^{T}·Gn(T, θ) = ∫₀^π H(T sin γ, (π − γ)/2)·C_n(γ, cos θ) dγ by adaptive quadrature.
double surface_scaled_quad(double n, double T, double mu);

/// The airlight integral in ray form, ∫₀^{T_vp} e^{−(t + τ(t) − T_eff)}/τ(t)² dt, with
/// τ² = (t − c)² + h² (c = T_sv cos γ, h the closest approach, T_eff = √(c² + h²)).
/// `order` > 0: one Gauss–Legendre rule (for short segments); 0: adaptive.
double airlight_ray_integral(double c, double h, double T_vp, int order);

/// Large-u / large-T limits of the tables.
inline constexpr double kTableUMax = 100.0;
inline constexpr double kTableTMax = 10000.0;

}  // namespace shaft::sun05::detail
