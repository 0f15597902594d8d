// Sun et al. 2005 special functions (shaft/sun05.h): closed forms, both modes against an
// independent brute-force quadrature written here, limits, asymptotes, monotonicity and the
// absence of NaN/Inf/negative values at the extremes. Tolerances are justified where stated;
// the measured errors they bound are printed by bench/bench_sun05 and listed in docs/sun05.md.
#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <functional>
#include <vector>

#include "shaft/core/error.h"
#include "shaft/core/math.h"
#include "shaft/sun05/sun05.h"

namespace {

using shaft::sun05::Evaluator;
using shaft::sun05::Mode;
using shaft::kPi;

// ---- independent brute force -----------------------------------------------------------
// Composite Simpson on [a, b] after the map x = a + (b − a)(1 − cos πs)/2, which clusters
// nodes at both ends (it turns the |x − a|^{3/2} kinks of the clipped cosine and the
// exponential boundary layers of the ray integrals into smooth functions of s).
double simpson_clustered(const std::function<double(double)>& f, double a, double b, int n) {
  if (!(b > a)) return 0.0;
  double sum = 0;
  for (int i = 0; i <= n; ++i) {
    const double s = double(i) / n;
    const double x = a + (b - a) * 0.5 * (1 - std::cos(kPi * s));
    const double jac = (b - a) * 0.5 * kPi * std::sin(kPi * s);
    const double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
    sum += w * f(x) * jac;
  }
  return sum / (3.0 * n);
}

// ∫ over ψ ∈ [a, b] of a ray integrand, split where h·tan(ψ/2 + π/4) = 10⁻³ … 10²: the
// exponent's growth toward ψ = π/2 makes a layer of width ~h there, with log-scale tails.
double ray_psi(const std::function<double(double)>& f, double a, double b, double h, int n) {
  std::vector<double> cuts{a, b};
  for (double k : {1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0}) {
    const double p = 2 * std::atan(k / h) - kPi / 2;
    if (p > a && p < b) cuts.push_back(p);
  }
  std::sort(cuts.begin(), cuts.end());
  double sum = 0;
  for (size_t i = 0; i + 1 < cuts.size(); ++i) sum += simpson_clustered(f, cuts[i], cuts[i + 1], n);
  return sum;
}

// Airlight straight from its definition, L = β²I0/(4π) ∫₀^{T_vp} e^{−t} e^{−τ}/τ² dt (optical
// units, τ the optical distance from the ray point to the light), on the angle ψ seen from
// the light: t = c + h tan ψ, τ = h / cos ψ, dt/τ² = dψ/h (h = closest approach).
double airlight_brute(double beta, double I0, double T, double T_vp, double gamma) {
  const double c = T * std::cos(gamma), h = T * std::sin(gamma);
  const double psi_a = std::atan2(-c, h), psi_b = std::atan2(T_vp - c, h);
  auto f = [&](double psi) {  // t + τ − T, with tan ψ + sec ψ = tan(ψ/2 + π/4)
    return std::exp(-(c + h * std::tan(0.5 * psi + kPi / 4) - T));
  };
  return beta * beta * I0 / (4 * kPi) * std::exp(-T) / h * ray_psi(f, psi_a, psi_b, h, 2000);
}

// e^{T}·Gn(T, θ) from its definition: the hemisphere (around the normal or mirror axis)
// integral of max(cos θ', 0)ⁿ times the infinite-ray airlight arriving from each direction,
// in light-centred coordinates (γ from the light, φ around it; dω = sin γ dγ dφ):
//   Gn = (2πT/(β²I0)) ∫ L_a∞(ω) cos⁺ⁿθ' dω = ½ ∫dγ ∫dφ cos⁺ⁿθ' ∫_{γ−π/2}^{π/2} e^{−(t+τ)} dψ.
double surface_scaled_brute(double n, double T, double theta) {
  const double mu = std::cos(theta), st = std::sin(theta);
  auto lobe = [&](double g) {  // ∫₀^{2π} max(0, cos θ')ⁿ dφ with the horizon φ0 split off
    const double a = std::cos(g) * mu, b = std::sin(g) * st;
    if (a <= -b) return 0.0;
    const double phi0 = (a >= b || b <= 0) ? kPi : std::acos(-a / b);
    auto f = [&](double p) { return std::pow(std::max(0.0, a + b * std::cos(p)), n); };
    return 2 * simpson_clustered(f, 0.0, phi0, n > 4 ? 400 : 120);
  };
  auto ray = [&](double g) {  // ∫ e^{−(t + τ − T)} dψ along the infinite ray in direction γ
    const double c = T * std::cos(g), h = T * std::sin(g);
    auto f = [&](double psi) { return std::exp(-(c + h * std::tan(0.5 * psi + kPi / 4) - T)); };
    return ray_psi(f, g - kPi / 2, kPi / 2, h, 300);
  };
  std::vector<double> cuts{0.0, kPi, std::abs(kPi / 2 - theta), kPi - std::abs(kPi / 2 - theta)};
  if (T > 1) cuts.push_back(std::min(1.0, 1 / T));
  for (double k : {1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0}) cuts.push_back(k);
  if (n > 1)
    for (double k : {-3.0, -1.0, 1.0, 3.0}) cuts.push_back(std::clamp(theta + k / std::sqrt(n), 0.0, kPi));
  std::sort(cuts.begin(), cuts.end());
  double sum = 0;
  for (size_t i = 0; i + 1 < cuts.size(); ++i)
    sum += simpson_clustered([&](double g) { const double l = lobe(g); return l > 0 ? l * ray(g) : 0.0; },
                             cuts[i], cuts[i + 1], 100);
  return 0.5 * sum;
}

double rel_err(double a, double ref) { return std::abs(a - ref) / std::abs(ref); }

const Evaluator& table() {
  static const Evaluator e(Mode::table, {8.0, 50.0});
  return e;
}
const Evaluator& exact() {
  static const Evaluator e(Mode::exact);
  return e;
}

// ---- closed forms -------------------------------------------------------------------------

TEST(Sun05, ClosedFormsOfF) {
  for (const Evaluator* e : {&exact(), &table()}) {
    for (double v : {0.0, 1e-9, 0.3, 1.0, kPi / 2}) EXPECT_NEAR(e->F(0, v), v, 1e-15 + 1e-12 * v);
    for (double u : {0.0, 1e-6, 1.0, 50.0, 1e6}) EXPECT_EQ(e->F(u, 0), 0.0);
  }
  // F(u, π/2) = ∫₀^∞ e^{−ut}/(1+t²) dt is the auxiliary function g(u) = Ci(u) sin u − si(u)
  // cos u; at u = 1 it is 0.62144962423 (A&S 5.2.7 tables). Exact mode: 1e-10.
  EXPECT_NEAR(exact().F(1.0, kPi / 2), 0.6214496242358, 1e-10);
}

TEST(Sun05, DerivativeOfFInV) {
  // ∂F/∂v = e^{−u tan v}. Five-point differences with h = 1e-3: truncation h⁴F⁽⁵⁾/30 is
  // below 1e-7 relative here, and the 1e-12 quadrature error of F, amplified by 1.5/h,
  // adds < 2e-9 absolute; 2e-8 + 1e-6·want bounds both (want spans 1e-4..1 here).
  for (double u : {0.0, 0.01, 0.5, 3.0, 40.0}) {
    for (double v : {0.1, 0.7, 1.2, 1.5}) {
      const double h = 1e-3;
      auto F = [&](double x) { return exact().F(u, x); };
      const double d = (-F(v + 2 * h) + 8 * F(v + h) - 8 * F(v - h) + F(v - 2 * h)) / (12 * h);
      const double want = std::exp(-u * std::tan(v));
      EXPECT_NEAR(d, want, 2e-8 + 1e-6 * want) << "u=" << u << " v=" << v;
    }
  }
}

TEST(Sun05, ClosedFormsOfG0AndG2AtZeroDepth) {
  // G0(0, θ) = ∫ (π − γ)/(2 sin γ)·cos⁺θ' dω: π(π/2 + 1), π, π(π/2 − 1) at θ = 0, π/2, π.
  // G2(0, 0) = π ∫₀^{π/2} (π − γ) cos²γ dγ = π(3π²/16 + 1/4).
  const double g00 = kPi * (kPi / 2 + 1), g0h = kPi, g0p = kPi * (kPi / 2 - 1);
  const double g20 = kPi * (3 * kPi * kPi / 16 + 0.25);
  // exact: quadrature tolerance 1e-10; table: nodes on θ = 0, π/2, π and T = 0, so only the
  // float storage (6e-8) and the quadrature of the build (1e-9) remain: 2e-7.
  for (auto [e, tol] : {std::pair{&exact(), 1e-9}, std::pair{&table(), 2e-7}}) {
    EXPECT_NEAR(e->G0(0, 0), g00, tol * g00);
    EXPECT_NEAR(e->G0(0, kPi / 2), g0h, tol * g0h);
    EXPECT_NEAR(e->G0(0, kPi), g0p, tol * g0p);
  }
  EXPECT_NEAR(exact().Gn(2, 0, 0), g20, 1e-9 * g20);
  EXPECT_NEAR(exact().Gn(1, 0.7, 1.1), exact().G0(0.7, 1.1), 1e-12);  // G1 = G0
}

// ---- both modes against the brute force ------------------------------------------------------

TEST(Sun05, G0MatchesBruteForceOverTheDomain) {
  // Brute force accuracy: clustered Simpson in γ, φ, ψ, checked against the closed forms at
  // T = 0 to 1e-8. Measured: exact < 1e-7 (near T = 1e-6 this is the brute force's limit),
  // table ≤ 1.7e-4 (largest near T → 0, θ > π/2, where e^T G0 has a π T ln T term across
  // the first √T cells). Asserted: 1e-7 and 1e-3.
  double worst_exact = 0, worst_table = 0;
  for (double T : {0.0, 1e-6, 1e-3, 0.05, 0.3, 1.0, 3.0, 10.0, 50.0}) {
    for (double th : {0.0, 0.5, 1.2, kPi / 2, 1.9, 2.6, kPi}) {
      const double ref = surface_scaled_brute(1, T, th);
      const double ex = exact().G0_scaled_cos(T, std::cos(th));
      const double tb = table().G0_scaled_cos(T, std::cos(th));
      worst_exact = std::max(worst_exact, rel_err(ex, ref));
      worst_table = std::max(worst_table, rel_err(tb, ref));
      EXPECT_LT(rel_err(ex, ref), 1e-7) << "T=" << T << " θ=" << th;
      EXPECT_LT(rel_err(tb, ref), 1e-3) << "T=" << T << " θ=" << th;
      if (T <= 50) {  // e^{−T} does not underflow: the unscaled value is consistent
        EXPECT_NEAR(table().G0(T, th), tb * std::exp(-T), 1e-12 * tb * std::exp(-T) + 1e-300);
      }
    }
  }
  RecordProperty("worst_exact", std::to_string(worst_exact));
  RecordProperty("worst_table", std::to_string(worst_table));
}

TEST(Sun05, GnMatchesBruteForce) {
  // Phong lobes n = 8 and 50; the brute force resolves the lobe with 400 φ nodes and splits
  // γ at θ ± {1, 3}/√n. Asserted: exact 1e-6, table 2e-3 (measured ≤ 4.7e-4).
  for (double n : {8.0, 50.0}) {
    for (double T : {0.0, 0.3, 3.0, 30.0}) {
      for (double th : {0.0, 0.2, 0.8, kPi / 2, 2.5}) {
        const double ref = surface_scaled_brute(n, T, th);
        if (ref < 1e-300) continue;
        EXPECT_LT(rel_err(exact().Gn_scaled_cos(n, T, std::cos(th)), ref), 1e-6)
            << "n=" << n << " T=" << T << " θ=" << th;
        EXPECT_LT(rel_err(table().Gn_scaled_cos(n, T, std::cos(th)), ref), 2e-3)
            << "n=" << n << " T=" << T << " θ=" << th;
      }
    }
  }
}

TEST(Sun05, AirlightMatchesBruteForceOverTheDomain) {
  // T_sv from 1e-6 to 50, γ from 1e-4 to π − 1e-4, segments ending before, at and beyond
  // the closest approach and infinite rays. Brute force: 4000-interval clustered Simpson in
  // ψ (checked to 1e-8 by doubling). Asserted: exact 1e-7, table 1e-3.
  for (double T : {1e-6, 1e-3, 0.1, 1.0, 5.0, 20.0, 50.0}) {
    for (double g : {1e-4, 0.01, 0.5, 1.5, 2.5, kPi - 0.01, kPi - 1e-4}) {
      for (double f : {1e-3, 0.5, 1.0, 2.0, 1e6}) {
        const double T_vp = f * T;
        const double ref = airlight_brute(0.7, 2.0, T, T_vp, g);
        if (!(ref > 1e-300)) continue;
        EXPECT_LT(rel_err(exact().airlight(0.7, 2.0, T, T_vp, g), ref), 1e-7)
            << "T=" << T << " γ=" << g << " T_vp=" << T_vp;
        EXPECT_LT(rel_err(table().airlight(0.7, 2.0, T, T_vp, g), ref), 1e-3)
            << "T=" << T << " γ=" << g << " T_vp=" << T_vp;
      }
    }
  }
}

TEST(Sun05, AirlightEqualsSunsFormulaWhereItIsWellConditioned) {
  // For γ ≤ π/2 and moderate T the paper's A0·[F(A1, v1) − F(A1, γ/2)] can be evaluated as
  // written; the exact-mode F and the ray-form airlight must agree (1e-9: two quadratures).
  for (double T : {0.2, 1.0, 3.0}) {
    for (double g : {0.3, 1.0, 1.5}) {
      for (double T_vp : {0.5, 2.0, 8.0}) {
        const double A0 = 1.0 * std::exp(-T * std::cos(g)) / (2 * kPi * T * std::sin(g));
        const double A1 = T * std::sin(g);
        const double v1 = kPi / 4 + 0.5 * std::atan2(T_vp - T * std::cos(g), T * std::sin(g));
        const double sun = A0 * (exact().F(A1, v1) - exact().F(A1, g / 2));
        EXPECT_NEAR(exact().airlight(1, 1, T, T_vp, g), sun, 1e-9 * sun);
        EXPECT_NEAR(table().airlight(1, 1, T, T_vp, g), sun, 1e-3 * sun);
      }
    }
  }
}

TEST(Sun05, FTableMatchesExactOverTheDomain) {
  // u on a √ grid across and beyond the table (u_max = 100), v over [0, π/2]. Measured ≤ 5e-5;
  // asserted 2e-4 (the float storage and bilinear interpolation of a smooth O(1) ratio).
  for (double u : {1e-8, 1e-4, 0.01, 0.3, 1.0, 4.0, 20.0, 80.0, 99.9, 100.0, 300.0, 1e4, 1e6}) {
    for (double v : {1e-6, 0.01, 0.2, 0.6, 1.0, 1.4, 1.55, 1.5707, kPi / 2}) {
      const double ref = exact().F(u, v);
      EXPECT_LT(rel_err(table().F(u, v), ref), 2e-4) << "u=" << u << " v=" << v;
    }
  }
}

// ---- limits and asymptotes ------------------------------------------------------------------

TEST(Sun05, AirlightWithoutExtinctionIsTheArctanFormula) {
  // β → 0 with fixed geometry: L_a → β I0/(4π h)·[atan((D_vp − D cos γ)/h) + atan(D cos γ/h)],
  // h = D sin γ (world units). The neglected extinction is O(β·(D + D_vp)) ≤ 1.2e-6 relative.
  const double D = 2.0, I0 = 3.0;
  for (double beta : {1e-7, 1e-9}) {
    for (double g : {0.2, 1.0, 2.0, 3.0}) {
      for (double D_vp : {0.5, 2.0, 10.0}) {
        const double h = D * std::sin(g);
        const double want = beta * I0 / (4 * kPi * h) *
                            (std::atan((D_vp - D * std::cos(g)) / h) + std::atan(D * std::cos(g) / h));
        const double tol = 2e-6 * want;
        EXPECT_NEAR(exact().airlight(beta, I0, beta * D, beta * D_vp, g), want, tol);
        EXPECT_NEAR(table().airlight(beta, I0, beta * D, beta * D_vp, g), want, tol);
      }
    }
  }
}

TEST(Sun05, LargeArgumentsFollowTheAsymptotes) {
  // F(u, π/2) = 1/u − 2/u³ + O(u⁻⁵) and F(u, v) → (1 − e^{−u tan v})/u.
  for (double u : {1e3, 1e5, 1e6}) {
    EXPECT_NEAR(table().F(u, kPi / 2) * u, 1 - 2 / (u * u), 1e-9);
    EXPECT_NEAR(table().F(u, 1e-5) * u, -std::expm1(-u * std::tan(1e-5)), 1e-6);
  }
  // Beyond the surface table (T_max = 1e4) e^{T}G0 ≈ (2π cos⁺θ ln T + b(θ) + k(θ)/T)/T with
  // b, k fitted to two table rows; measured against exact mode ≤ 1.6e-5 up to T = 1e6, so
  // 1e-4 leaves room for the float storage of the rows it was fitted to.
  for (double T : {2e4, 1e5}) {
    for (double th : {0.0, 0.7, kPi / 2, 2.0, kPi}) {
      const double ref = exact().G0_scaled_cos(T, std::cos(th));
      EXPECT_LT(rel_err(table().G0_scaled_cos(T, std::cos(th)), ref), 1e-4) << "T=" << T << " θ=" << th;
      EXPECT_EQ(table().G0(T, th), 0.0);  // e^{−T} underflows: an exact, non-negative 0
    }
  }
  // Airlight far from the light decays like e^{−T}: it is tiny but exactly consistent.
  const double T = 200, ref = exact().airlight(1, 1, T, 2 * T, 1.0);
  EXPECT_GT(ref, 0.0);
  EXPECT_LT(rel_err(table().airlight(1, 1, T, 2 * T, 1.0), ref), 1e-3);
}

TEST(Sun05, NothingIsNaNInfOrNegativeAtTheExtremes) {
  auto ok = [](double x) { return std::isfinite(x) && x >= 0; };
  const std::vector<double> Ts{0.0, 1e-300, 1e-12, 1e-6, 1.0, 745.0, 1e4, 1e6, 1e300};
  const std::vector<double> ths{0.0, 1e-12, kPi / 2, kPi - 1e-12, kPi};
  for (const Evaluator* e : {&table(), &exact()}) {
    for (double u : {0.0, 1e-300, 1e-6, 1.0, 100.0, 1e6, 1e300})
      for (double v : {0.0, 1e-300, 1e-8, 1.0, kPi / 2 - 1e-15, kPi / 2})
        EXPECT_TRUE(ok(e->F(u, v))) << "u=" << u << " v=" << v;
    for (double T : Ts) {
      for (double th : ths) {
        EXPECT_TRUE(ok(e->G0(T, th))) << "T=" << T << " θ=" << th;
        EXPECT_TRUE(ok(e->G0_scaled_cos(T, std::cos(th)))) << "T=" << T << " θ=" << th;
        EXPECT_TRUE(ok(e->Gn(8, T, th))) << "T=" << T << " θ=" << th;
        const auto r = e->surface_radiance(1e6, 1, 1, T, 0.0, std::cos(th));
        EXPECT_TRUE(ok(r.direct) && ok(r.scattered) && ok(r.total())) << "T=" << T;
      }
    }
    for (double T : {0.0, 1e-12, 1.0, 1e3})
      for (double T_vp : {0.0, 1e-12, 0.5, 1.0, 2.0, double(INFINITY)})
        for (double g : {0.0, 1e-12, kPi / 2, kPi - 1e-12, kPi})
          EXPECT_TRUE(ok(e->airlight(1, 1, T, T_vp * std::max(T, 1.0), g)))
              << "T=" << T << " T_vp=" << T_vp << " γ=" << g;
  }
  // G0 stays positive with the light behind the surface: e^{T}G0(T, π) > 0 for every T.
  for (double T : Ts) EXPECT_GT(table().G0_scaled_cos(T, -1.0), 0.0) << T;
}

TEST(Sun05, NaNArgumentsGiveNaN) {
  // The clamps into the domain must not turn a NaN into a plausible number.
  const double nan = std::nan("");
  for (const Evaluator* e : {&table(), &exact()}) {
    EXPECT_TRUE(std::isnan(e->F(nan, 1.0)));
    EXPECT_TRUE(std::isnan(e->F(1.0, nan)));
    EXPECT_TRUE(std::isnan(e->G0(nan, 1.0)));
    EXPECT_TRUE(std::isnan(e->G0_cos(1.0, nan)));
    EXPECT_TRUE(std::isnan(e->G0(1.0, nan)));
    EXPECT_TRUE(std::isnan(e->Gn(8, 1.0, nan)));
    EXPECT_TRUE(std::isnan(e->airlight(1, 1, nan, 1, 1)));
    EXPECT_TRUE(std::isnan(e->airlight(1, 1, 1, 1, nan)));
  }
}

TEST(Sun05, FIsMonotone) {
  // F decreases in u and increases in v. Exact mode strictly. Table mode up to twice its
  // interpolation error (≤ 1e-5 relative, FTableMatchesExactOverTheDomain): where F has
  // saturated in v (e^{−u tan v} < 1e-5) the bilinear error exceeds the true increase.
  for (const Evaluator* e : {&exact(), &table()}) {
    const double slack = e->mode() == Mode::table ? 2e-5 : 0.0;
    for (double v : {0.05, 0.5, 1.2, kPi / 2}) {
      double prev = e->F(0, v);
      for (double u = 1e-4; u < 2e3; u *= 1.37) {
        const double f = e->F(u, v);
        EXPECT_LT(f, prev * (1 + slack)) << "u=" << u << " v=" << v;
        prev = f;
      }
    }
    for (double u : {0.0, 0.01, 1.0, 30.0, 150.0}) {
      double prev = 0;
      for (double v = 1e-3; v <= kPi / 2; v += 0.0137) {
        const double f = e->F(u, v);
        EXPECT_GE(f, prev * (1 - slack)) << "u=" << u << " v=" << v;
        prev = f;
      }
    }
  }
}

// ---- the renderer's interface -----------------------------------------------------------------

TEST(Sun05, SurfaceRadianceHasTheTwoPiecesOfEq9) {
  const double I0 = 5, kd = 0.6, beta = 0.2, D = 3, T = beta * D, c = std::cos(0.4);
  const auto r = table().surface_radiance(I0, kd, beta, T, D, c);
  EXPECT_DOUBLE_EQ(r.direct, I0 * kd * std::exp(-T) * c / (D * D));
  EXPECT_DOUBLE_EQ(r.G, table().G0_cos(T, c));
  EXPECT_DOUBLE_EQ(r.scattered, I0 * kd * beta * beta * r.G / (2 * kPi * T));
  EXPECT_DOUBLE_EQ(r.total(), r.direct + r.scattered);
  // Light behind the surface: no direct term, a positive scattered term.
  const auto back = table().surface_radiance(I0, kd, beta, T, D, -0.5);
  EXPECT_EQ(back.direct, 0.0);
  EXPECT_GT(back.scattered, 0.0);
  // Specular: Phong lobe around the mirror direction.
  const auto s = table().specular_radiance(I0, kd, 8, beta, T, D, c);
  EXPECT_DOUBLE_EQ(s.direct, I0 * kd * std::exp(-T) * std::pow(c, 8) / (D * D));
  EXPECT_NEAR(s.G, exact().Gn_cos(8, T, c), 2e-3 * s.G);
}

// SurfaceRow does the T_sp-only work once; its radiance must be surface_radiance's, bit for
// bit, on and between table nodes, at the table's ends and beyond, and for NaN and clamped
// arguments, in the default, fine and exact modes (exact at fewer points: quadrature).
TEST(Sun05, SurfaceRowIsSurfaceRadianceBitForBit) {
  shaft::sun05::TableResolution fine;
  fine.surface_t = 1024;
  fine.surface_angle = 513;
  const Evaluator fine_ev(fine);
  const double nan = std::nan("");
  std::vector<double> Ts{0, 1e-300, 1e-12, 1e-4, 0.013, 0.5, 1, 2.7, 40, 9999.99, 10000, 10001, 3e5, -1, nan};
  std::vector<double> cs{-2, -1, -0.999, -0.3, -1e-9, 0, 1e-9, 0.2, 0.5, 0.77, 0.999999, 1, 1.5, nan};
  for (int k = 0; k < 40; ++k) cs.push_back(-1 + 2 * std::fmod(0.6180339887 * (k + 1), 1.0));
  auto same = [](double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; };
  for (const Evaluator* ev : {&table(), &fine_ev, &exact()}) {
    for (double T : Ts) {
      const shaft::sun05::SurfaceRow row = ev->surface_row(T);
      for (size_t i = 0; i < cs.size(); i += ev == &exact() ? 7 : 1) {
        for (double D : {0.0, 1e-3, 2.5}) {
          const double beta = 0.35, c = cs[i];
          const auto a = row.radiance(1.3, 0.6, beta, D, c);
          const auto b = ev->surface_radiance(1.3, 0.6, beta, T, D, c);
          ASSERT_TRUE(same(a.direct, b.direct) && same(a.scattered, b.scattered) && same(a.G, b.G))
              << "T " << T << " cos " << c << " D " << D << ": " << a.direct << " " << a.scattered << " " << a.G
              << " vs " << b.direct << " " << b.scattered << " " << b.G;
        }
      }
    }
  }
}

TEST(Sun05, InvalidExponentsAreInputErrors) {
  EXPECT_THROW(Evaluator(Mode::table, {0.5}), shaft::InputError);
  EXPECT_THROW(table().Gn(2000, 1, 0), shaft::InputError);
  EXPECT_THROW(exact().Gn(std::nan(""), 1, 0), shaft::InputError);
}

TEST(Sun05, TableEvaluatorIsThreadSafeAndDeterministic) {
  // Many threads, one evaluator (including a Gn table built on first use): same bits.
  const int n = 4000;
  std::vector<double> serial(n), parallel(n);
  auto value = [](int i) {
    const double T = 0.01 * i, c = std::cos(0.001 * i);
    return table().G0_cos(T, c) + table().Gn_cos(3, T, c) + table().airlight(0.3, 1, T, 2 * T, 0.0007 * i);
  };
  tbb::parallel_for(0, n, [&](int i) { parallel[i] = value(i); });
  for (int i = 0; i < n; ++i) serial[i] = value(i);
  for (int i = 0; i < n; ++i) ASSERT_EQ(serial[i], parallel[i]) << i;
}

}  // namespace
