// Sun05 evaluator: one interface over the table and exact modes (shaft/sun05.h).
#include "shaft/sun05/sun05.h"

#include <cfloat>
#include <cmath>
#include <limits>
#include <string>

#include "shaft/core/error.h"
#include "sun05_table.h"

namespace shaft::sun05 {

using namespace detail;

namespace {

// Clamps into the domain that let a NaN through.
double clamp_cos(double c) { return c < -1 ? -1.0 : (c > 1 ? 1.0 : c); }
double clamp_angle(double a) { return a < 0 ? 0.0 : (a > kPi ? kPi : a); }
double finite_cap(double x) { return std::min(x, DBL_MAX); }
// NaN in, NaN out (the clamps below would otherwise turn a NaN into a plausible value).
bool any_nan(double a, double b) { return std::isnan(a) || std::isnan(b); }
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void check_exponent(double n) {
  if (!(n >= 1 && n <= 1000))
    throw InputError("sun05: Phong exponent n must be in [1, 1000], got " + std::to_string(n));
}

/// The geometry of a view ray (docs/sun05.md, "Airlight"): closest-approach offset c and
/// distance h (floored), the effective light distance, and the angles η = π/2 − ξ of the
/// segment's ends in Sun's variable ξ.
struct RayGeometry {
  double c, h, T_eff, gap;
  RayGeometry(double T_sv, double gamma) {
    T_sv = std::max(T_sv, kMinOpticalDistance);
    c = T_sv * std::cos(gamma);
    h = std::max(T_sv * std::sin(gamma), kMinOpticalDistance);
    T_eff = std::hypot(c, h);
    gap = c > 0 ? h * h / (T_eff + c) : T_eff - c;
  }
  /// t + τ(t) − T_eff ≥ 0: the extra optical path through the point at t.
  double excess(double t) const {
    const double d = t - c, tau = std::hypot(d, h);
    return t <= T_eff ? 2 * t * gap / (tau + T_eff - t) : (t - T_eff) + tau;
  }
};

double airlight_tabled(const Tables& tb, double beta, double I0, double T_sv, double T_vp,
                       double gamma) {
  const RayGeometry g(T_sv, gamma);
  const double pref = beta * beta * I0 * std::exp(-g.T_eff);
  if (!(pref > 0)) return 0.0;
  // Sun's bracket with the exponents combined (docs/sun05.md):
  // A0·[F(A1, v1) − F(A1, γ/2)] = β²I0 e^{−T_sv}/(2π A1)·[H(A1, η_a) − e^{−Δ} H(A1, η_b)]
  const double eta_a = 0.5 * std::atan2(g.h, -g.c);
  const double Ha = tb.H_lookup(g.h, eta_a);
  double Hb = 0;
  if (T_vp < INFINITY) {
    const double eta_b = 0.5 * std::atan2(g.h, T_vp - g.c);
    Hb = std::exp(-g.excess(T_vp)) * tb.H_lookup(g.h, eta_b);
  }
  // Subtracting loses at most a factor 1/(1 − 0.95) = 20 of the ~1e-6 table accuracy.
  if (Hb < 0.95 * Ha) return finite_cap(pref * (Ha - Hb) / (2 * kPi * g.h));
  // Short segment: the two table values would cancel; integrate it directly instead.
  return finite_cap(pref / (4 * kPi) * airlight_ray_integral(g.c, g.h, T_vp, 0));
}

}  // namespace

Evaluator::Evaluator(Mode mode, const std::vector<double>& specular_exponents) : mode_(mode) {
  for (double n : specular_exponents) check_exponent(n);
  if (mode_ == Mode::exact) return;
  tables_ = default_tables();
  for (double n : specular_exponents) specular_.push_back({n, tables_->gn(n)});
}

Evaluator::Evaluator(const TableResolution& resolution, const std::vector<double>& specular_exponents)
    : mode_(Mode::table) {
  for (double n : specular_exponents) check_exponent(n);
  tables_ = resolution == TableResolution{} ? default_tables() : shared_tables(resolution);
  for (double n : specular_exponents) specular_.push_back({n, tables_->gn(n)});
}

const SurfaceTable* Evaluator::specular_table(double n) const {
  if (n == 1) return tables_->g0.get();
  for (const SpecularEntry& e : specular_)
    if (e.n == n) return e.table.get();
  check_exponent(n);
  return tables_->gn(n).get();  // owned by the tables' cache, which tables_ keeps alive
}

double Evaluator::F(double u, double v) const {
  if (any_nan(u, v)) return kNaN;
  u = std::max(u, 0.0);
  v = std::min(std::max(v, 0.0), kHalfPi);
  return mode_ == Mode::exact ? F_quad(u, v) : tables_->F_lookup(u, v);
}

double Evaluator::G0_scaled_cos(double T_sp, double cos_theta_s) const {
  if (any_nan(T_sp, cos_theta_s)) return kNaN;
  if (mode_ == Mode::exact) return Gn_scaled_exact(1.0, T_sp, cos_theta_s);
  return tables_->g0->scaled(T_sp, cos_theta_s);
}

double Evaluator::G0_cos(double T_sp, double cos_theta_s) const {
  T_sp = std::max(T_sp, 0.0);
  return G0_scaled_cos(T_sp, cos_theta_s) * std::exp(-T_sp);
}

double Evaluator::G0(double T_sp, double theta_s) const {
  return G0_cos(T_sp, std::cos(clamp_angle(theta_s)));
}

double Evaluator::Gn_scaled_cos(double n, double T_sp, double cos_theta_r) const {
  if (any_nan(T_sp, cos_theta_r)) {
    check_exponent(n);
    return kNaN;
  }
  if (mode_ == Mode::exact) {
    check_exponent(n);
    return Gn_scaled_exact(n, T_sp, cos_theta_r);
  }
  return specular_table(n)->scaled(T_sp, cos_theta_r);
}

double Evaluator::Gn_cos(double n, double T_sp, double cos_theta_r) const {
  T_sp = std::max(T_sp, 0.0);
  return Gn_scaled_cos(n, T_sp, cos_theta_r) * std::exp(-T_sp);
}

double Evaluator::Gn(double n, double T_sp, double theta_r) const {
  return Gn_cos(n, T_sp, std::cos(clamp_angle(theta_r)));
}

double Evaluator::airlight(double beta, double I0, double T_sv, double T_vp, double gamma) const {
  if (any_nan(beta, I0) || any_nan(T_sv, T_vp) || std::isnan(gamma)) return kNaN;
  if (mode_ == Mode::exact) return airlight_exact(beta, I0, T_sv, T_vp, gamma);
  T_vp = std::max(T_vp, 0.0);
  if (!(T_vp > 0) || !(beta != 0) || !(I0 > 0)) return 0.0;
  return airlight_tabled(*tables_, beta, I0, std::max(T_sv, 0.0), T_vp, clamp_angle(gamma));
}

namespace {
// Eq. 9's two pieces from G, with e^{−T_sp} given (SurfaceRow computes it once per row).
SurfaceRadiance radiance_with(double I0, double k, double lobe_cos_n, double beta, double T_sp, double D_sp,
                              double G, double exp_neg_T) {
  SurfaceRadiance r;
  r.G = G;
  const double D2 = std::max(D_sp * D_sp, 1e-300);  // D_sp → 0 diverges: capped, never Inf
  r.direct = lobe_cos_n > 0 ? finite_cap(I0 * k * exp_neg_T * lobe_cos_n / D2) : 0.0;
  r.scattered = beta != 0 && G > 0
                    ? finite_cap(I0 * k * beta * beta * G / (2 * kPi * std::max(T_sp, 1e-300)))
                    : 0.0;
  return r;
}
SurfaceRadiance radiance(double I0, double k, double lobe_cos_n, double beta, double T_sp,
                         double D_sp, double G) {
  return radiance_with(I0, k, lobe_cos_n, beta, T_sp, D_sp, G, std::exp(-T_sp));
}
}  // namespace

SurfaceRadiance Evaluator::surface_radiance(double I0, double k_d, double beta, double T_sp,
                                            double D_sp, double cos_theta_s) const {
  T_sp = std::max(T_sp, 0.0);
  cos_theta_s = clamp_cos(cos_theta_s);
  return radiance(I0, k_d, std::max(cos_theta_s, 0.0), beta, T_sp, D_sp, G0_cos(T_sp, cos_theta_s));
}

SurfaceRow Evaluator::surface_row(double T_sp) const {
  SurfaceRow r;
  r.ev_ = this;
  r.T_ = std::max(T_sp, 0.0);
  // The table path of G0_scaled_cos and SurfaceTable::scaled, with T fixed; anything else
  // (exact mode, NaN, T beyond the table) goes through surface_radiance on each call.
  if (mode_ == Mode::exact || std::isnan(T_sp) || !(r.T_ < kTableTMax)) return r;
  r.table_ = tables_->g0.get();
  const Grid& e = r.table_->e;
  const double fx = std::max(0.0, compress(std::sqrt(r.T_)) * e.inv_dx);
  const int i = std::min(int(fx), e.nx - 2);
  r.wx_ = std::min(fx - i, 1.0);
  r.r0_ = e.row(i);
  r.one_plus_T_ = 1 + r.T_;
  r.exp_T_ = std::exp(-r.T_);
  return r;
}

SurfaceRadiance SurfaceRow::radiance(double I0, double k_d, double beta, double D_sp, double cos_theta_s) const {
  if (!r0_ || std::isnan(cos_theta_s)) return ev_->surface_radiance(I0, k_d, beta, T_, D_sp, cos_theta_s);
  cos_theta_s = clamp_cos(cos_theta_s);  // within [−1, 1]: SurfaceTable::scaled's own clamp is a no-op
  const double G = table_->e.along_y(r0_, wx_, table_->angle_coord(cos_theta_s)) / one_plus_T_ * exp_T_;
  return radiance_with(I0, k_d, std::max(cos_theta_s, 0.0), beta, T_, D_sp, G, exp_T_);
}

SurfaceRadiance Evaluator::specular_radiance(double I0, double k_s, double n, double beta,
                                             double T_sp, double D_sp, double cos_theta_r) const {
  T_sp = std::max(T_sp, 0.0);
  cos_theta_r = clamp_cos(cos_theta_r);
  const double lobe = cos_theta_r > 0 ? std::pow(cos_theta_r, n) : 0.0;
  return radiance(I0, k_s, lobe, beta, T_sp, D_sp, Gn_cos(n, T_sp, cos_theta_r));
}

// ---- exact mode ----------------------------------------------------------------------------

double F_exact(double u, double v) {
  return F_quad(std::max(u, 0.0), std::min(std::max(v, 0.0), kHalfPi));
}

double Gn_scaled_exact(double n, double T_sp, double cos_theta) {
  return surface_scaled_quad(n, std::max(T_sp, 0.0), clamp_cos(cos_theta));
}

double G0_exact(double T_sp, double theta_s) {
  T_sp = std::max(T_sp, 0.0);
  return Gn_scaled_exact(1.0, T_sp, std::cos(clamp_angle(theta_s))) * std::exp(-T_sp);
}

double Gn_exact(double n, double T_sp, double theta_r) {
  check_exponent(n);
  T_sp = std::max(T_sp, 0.0);
  return Gn_scaled_exact(n, T_sp, std::cos(clamp_angle(theta_r))) * std::exp(-T_sp);
}

double airlight_exact(double beta, double I0, double T_sv, double T_vp, double gamma) {
  T_vp = std::max(T_vp, 0.0);
  if (!(T_vp > 0) || !(beta != 0) || !(I0 > 0)) return 0.0;
  const RayGeometry g(std::max(T_sv, 0.0), clamp_angle(gamma));
  const double pref = beta * beta * I0 * std::exp(-g.T_eff) / (4 * kPi);
  if (!(pref > 0)) return 0.0;
  return finite_cap(pref * airlight_ray_integral(g.c, g.h, T_vp, 0));
}

}  // namespace shaft::sun05
