// Gabor noise (gabor.h): Campbell's mean and variance, the anisotropic spectrum, determinism,
// cell indexing at negative and large coordinates, and parameter validation.
#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <cstdio>
#include <complex>
#include <string>
#include <vector>

#include "shaft/bake/gabor.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace {

using shaft::GaborNoise;
using shaft::GaborParams;

struct Moments {
  double n = 0, mean = 0, var = 0, m4 = 0;
};

// Points of a jittered lattice of spacing 2.5 r (jitter ±0.2 r), centred on `centre`: any
// two are more than 2r apart, so no impulse reaches both (the kernel's support has radius
// r) and, the impulses being a Poisson process, the samples are independent.
std::vector<std::array<double, 3>> independent_points(double r, int side, std::array<double, 3> centre,
                                                      uint64_t salt) {
  std::vector<std::array<double, 3>> p;
  p.reserve(size_t(side) * side * side);
  const double h = 2.5 * r;
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j)
      for (int k = 0; k < side; ++k) {
        const uint64_t id = shaft::hash_words(salt, uint64_t(i), uint64_t(j), uint64_t(k));
        std::array<double, 3> q{};
        const int ijk[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          const double jitter = 0.4 * r * (shaft::unit_double(shaft::hash_words(id, uint64_t(a))) - 0.5);
          q[a] = centre[a] + h * (ijk[a] - 0.5 * side) + jitter;
        }
        p.push_back(q);
      }
  return p;
}

Moments sample_moments(const GaborNoise& g, const std::vector<std::array<double, 3>>& pts) {
  std::vector<double> v(pts.size());
  tbb::parallel_for(size_t(0), pts.size(), [&](size_t i) { v[i] = g.evaluate(pts[i][0], pts[i][1], pts[i][2]); });
  Moments m;
  m.n = double(v.size());
  for (double x : v) m.mean += x;
  m.mean /= m.n;
  for (double x : v) {
    const double d = (x - m.mean) * (x - m.mean);
    m.var += d;
    m.m4 += d * d;
  }
  m.var /= m.n - 1;
  m.m4 /= m.n;
  return m;
}

// Mean within 5 standard errors of 0, variance within 5 standard errors of the truncated
// Campbell value; the standard error of s² is √((m4 − s⁴)/N), from the sample itself.
// (Theory for the default parameters: excess kurtosis 2.7·(a r)³/m = 0.16, so the relative
// error of s² is √(2.16/N): 0.46 % at N = 103 823, a tolerance of 2.3 %.)
void expect_campbell(const GaborParams& gp, int side, std::array<double, 3> centre) {
  const GaborNoise g(gp);
  const Moments m = sample_moments(g, independent_points(g.cell_size(), side, centre, gp.seed + 17));
  const double se_mean = std::sqrt(m.var / m.n);
  const double se_var = std::sqrt((m.m4 - m.var * m.var) / m.n);
  EXPECT_NEAR(m.mean, 0.0, 5.0 * se_mean) << "F0=" << gp.frequency << " a=" << gp.bandwidth;
  EXPECT_NEAR(m.var, g.truncated_variance(), 5.0 * se_var)
      << "F0=" << gp.frequency << " a=" << gp.bandwidth << " Campbell (untruncated) " << g.variance();
  std::printf("[stats] N=%.0f mean %.5f (5se %.5f) var %.5f truncated Campbell %.5f (5se %.5f) untruncated %.5f\n",
              m.n, m.mean, 5 * se_mean, m.var, g.truncated_variance(), 5 * se_var, g.variance());
  // The tolerance is a few per cent: a wrong factor (E[w²], the ½ of the random phase, 2^1.5)
  // would miss by far more.
  EXPECT_LT(5.0 * se_var / g.truncated_variance(), 0.05);
}

TEST(GaborNoise, MeanAndVarianceMatchCampbellIsotropic) {
  GaborParams gp;  // F0 = 2, a = 1, 16 impulses per cell; the lattice straddles the origin
  expect_campbell(gp, 47, {0.0, 0.0, 0.0});
}

TEST(GaborNoise, MeanAndVarianceMatchCampbellAnisotropicFarFromOrigin) {
  GaborParams gp;
  gp.frequency = 4.0;
  gp.bandwidth = 2.5;
  gp.impulses_per_cell = 8.0;
  gp.isotropic = false;
  gp.orientation = {1.0, -1.0, 0.5};
  gp.truncation = 0.02;
  gp.seed = 5;
  // Negative coordinates, ~4·10⁶ cells from the origin.
  expect_campbell(gp, 30, {-1.5e6, 2.0e5, -7.0e5});
}

// Independent check of the two variance formulas: Simpson's rule on the radial integral
// λ·E[w²]·½·∫ 4πρ² exp(−2π a² ρ²) dρ, up to r (truncated) and up to 8/a (the whole kernel).
double campbell_by_quadrature(const GaborNoise& g, double upper) {
  const double a = g.params().bandwidth;
  const int n = 20000;
  const double h = upper / n;
  double s = 0;
  for (int i = 0; i <= n; ++i) {
    const double rho = i * h;
    const double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
    s += w * 4.0 * M_PI * rho * rho * std::exp(-2.0 * M_PI * a * a * rho * rho);
  }
  return g.impulse_rate() * (1.0 / 3.0) * 0.5 * s * h / 3.0;
}

TEST(GaborNoise, CampbellVarianceAndTruncationLossMatchQuadrature) {
  for (double a : {0.5, 1.0, 3.0}) {
    for (double t : {0.01, 0.05, 0.2}) {
      GaborParams gp;
      gp.bandwidth = a;
      gp.truncation = t;
      const GaborNoise g(gp);
      EXPECT_NEAR(g.variance(), campbell_by_quadrature(g, 8.0 / a), 1e-9 * g.variance());
      EXPECT_NEAR(g.truncated_variance(), campbell_by_quadrature(g, g.cell_size()), 1e-9 * g.variance());
      EXPECT_NEAR(g.sigma() * g.sigma(), g.variance(), 1e-12 * g.variance());
      EXPECT_NEAR(g.cell_size(), std::sqrt(-std::log(t) / M_PI) / a, 1e-12);
    }
  }
  // At the default t = 0.05 the truncation keeps 99.256 % of the variance (loses 0.744 %).
  const GaborNoise g(GaborParams{});
  EXPECT_NEAR(g.truncated_variance() / g.variance(), 0.992558, 5e-6);
}

// Mean periodogram (Hann window) along n_lines lines of direction u, n samples h apart.
std::vector<double> line_spectrum(const GaborNoise& g, std::array<double, 3> u, int n_lines, int n, double h) {
  std::vector<double> power(static_cast<size_t>(n / 2 + 1), 0.0);
  std::vector<std::complex<double>> twiddle(static_cast<size_t>(n));
  for (int j = 0; j < n; ++j) twiddle[size_t(j)] = std::polar(1.0, -2.0 * M_PI * j / n);
  std::vector<double> x(static_cast<size_t>(n));
  for (int l = 0; l < n_lines; ++l) {
    double o[3];
    for (int a = 0; a < 3; ++a) o[a] = 400.0 * shaft::unit_double(shaft::hash_words(99, uint64_t(l), uint64_t(a)));
    for (int j = 0; j < n; ++j) {
      const double hann = 0.5 - 0.5 * std::cos(2.0 * M_PI * j / n);
      x[size_t(j)] = hann * g.evaluate(o[0] + j * h * u[0], o[1] + j * h * u[1], o[2] + j * h * u[2]);
    }
    for (int k = 0; k <= n / 2; ++k) {
      std::complex<double> s = 0;
      for (int j = 0; j < n; ++j) s += x[size_t(j)] * twiddle[size_t((j * k) % n)];
      power[size_t(k)] += std::norm(s);
    }
  }
  return power;
}

struct SpectrumSummary {
  double peak, centroid, band_fraction;
};

SpectrumSummary summarise(const std::vector<double>& p, double df, double f0) {
  SpectrumSummary s{0, 0, 0};
  double total = 0, moment = 0, band = 0, best = -1;
  for (size_t k = 1; k < p.size(); ++k) {  // skip DC: the lines' own means
    const double f = double(k) * df;
    total += p[k];
    moment += f * p[k];
    if (std::abs(f - f0) <= 0.5) band += p[k];
    if (p[k] > best) {
      best = p[k];
      s.peak = f;
    }
  }
  s.centroid = moment / total;
  s.band_fraction = band / total;
  return s;
}

// The anisotropic kernel's spectrum is a pair of Gaussians at ±F0 ω0 of standard deviation
// a/(2√π) = 0.28 a per axis; along ω0 the line spectrum peaks at F0, across ω0 at 0.
TEST(GaborNoise, AnisotropicSpectrumPeaksAtF0AlongOrientation) {
  GaborParams gp;
  gp.isotropic = false;
  gp.frequency = 2.0;
  gp.bandwidth = 1.0;
  gp.orientation = {1.0, 2.0, 2.0};  // ω0 = (1, 2, 2)/3
  const GaborNoise g(gp);
  const int n = 256;
  const double h = 1.0 / 16.0;  // Nyquist 8 cycles per unit, resolution 1/16
  const double df = 1.0 / (n * h);
  const SpectrumSummary along = summarise(line_spectrum(g, {1.0 / 3, 2.0 / 3, 2.0 / 3}, 48, n, h), df, 2.0);
  const SpectrumSummary across = summarise(line_spectrum(g, {2.0 / 3, -2.0 / 3, 1.0 / 3}, 48, n, h), df, 2.0);
  std::printf("[stats] along peak %.4f centroid %.4f band %.4f; across peak %.4f centroid %.4f band %.5f\n",
              along.peak, along.centroid, along.band_fraction, across.peak, across.centroid, across.band_fraction);
  // Along: 92 % of a Gaussian of sd 0.28 lies within ±0.5 of F0; the centroid is F0.
  EXPECT_NEAR(along.peak, 2.0, 0.3);
  EXPECT_NEAR(along.centroid, 2.0, 0.1);
  EXPECT_GT(along.band_fraction, 0.8);
  // Across: a half-Gaussian at 0 (centroid 0.28·√(2/π) = 0.22); nothing near F0.
  EXPECT_LT(across.peak, 0.6);
  EXPECT_LT(across.centroid, 0.5);
  EXPECT_LT(across.band_fraction, 0.02);
}

TEST(GaborNoise, DeterministicOnAnyThreadCount) {
  GaborParams gp;
  const GaborNoise a(gp), b(gp);
  const auto pts = independent_points(a.cell_size(), 12, {3.0, -4.0, 5.0}, 1);
  std::vector<double> parallel(pts.size());
  tbb::parallel_for(size_t(0), pts.size(),
                    [&](size_t i) { parallel[i] = b.evaluate(pts[i][0], pts[i][1], pts[i][2]); });
  for (size_t i = 0; i < pts.size(); ++i) {
    const double serial = a.evaluate(pts[i][0], pts[i][1], pts[i][2]);
    ASSERT_EQ(serial, parallel[i]) << i;  // bitwise
    ASSERT_EQ(serial, a.evaluate(pts[i][0], pts[i][1], pts[i][2]));
  }
}

// Coherent lookups (a bake) go through the per-thread impulse store, scattered ones are
// evaluated directly: the two paths must agree to the bit.
TEST(GaborNoise, StoredNeighbourhoodGivesTheSameBitsAsDirectEvaluation) {
  for (bool iso : {true, false}) {
    GaborParams gp;
    gp.isotropic = iso;
    gp.orientation = {0.3, -0.2, 1.0};
    const GaborNoise coherent(gp), scattered(gp);
    std::vector<std::array<double, 3>> row;
    for (int n = 0; n < 600; ++n) row.push_back({-1.7 + 0.0013 * n, 0.4 - 0.004 * n, -2.0 + 0.011 * n});
    std::vector<double> a;
    for (const auto& p : row) a.push_back(coherent.evaluate(p[0], p[1], p[2]));
    for (size_t n = 0; n < row.size(); ++n) {
      // A far lookup in between: the next one is not adjacent to the previous, so it is direct.
      (void)scattered.evaluate(1e4 + 37.0 * double(n), 0.0, 0.0);
      ASSERT_EQ(a[n], scattered.evaluate(row[n][0], row[n][1], row[n][2])) << "iso " << iso << " point " << n;
    }
  }
}

// Pearson correlation of two noises over independent points: for uncorrelated fields its
// standard deviation is 1/√N (N = 8000: 0.011), so |ρ| < 5/√N.
double correlation(const GaborNoise& f, const GaborNoise& g, const std::vector<std::array<double, 3>>& pts) {
  double sf = 0, sg = 0, sfg = 0, sff = 0, sgg = 0;
  for (const auto& p : pts) {
    const double a = f.evaluate(p[0], p[1], p[2]), b = g.evaluate(p[0], p[1], p[2]);
    sf += a, sg += b, sfg += a * b, sff += a * a, sgg += b * b;
  }
  const double n = double(pts.size());
  return (sfg - sf * sg / n) / std::sqrt((sff - sf * sf / n) * (sgg - sg * sg / n));
}

TEST(GaborNoise, SeedAndSaltDecorrelate) {
  GaborParams gp;
  GaborParams other = gp;
  other.seed = 1;
  const GaborNoise base(gp), reseeded(other), salted(gp, 7);
  const auto pts = independent_points(base.cell_size(), 20, {0.0, 0.0, 0.0}, 3);
  const double tol = 5.0 / std::sqrt(double(pts.size()));
  int equal = 0;
  for (const auto& p : pts) equal += base.evaluate(p[0], p[1], p[2]) == reseeded.evaluate(p[0], p[1], p[2]);
  EXPECT_EQ(equal, 0);
  const double rho_seed = correlation(base, reseeded, pts), rho_salt = correlation(base, salted, pts);
  std::printf("[stats] N=%zu corr(seed) %.4f corr(salt) %.4f tol %.4f\n", pts.size(), rho_seed, rho_salt, tol);
  EXPECT_LT(std::abs(rho_seed), tol);
  EXPECT_LT(std::abs(rho_salt), tol);
  // Control: a field is perfectly correlated with itself, so the statistic can fail.
  EXPECT_GT(correlation(base, GaborNoise(gp), pts), 0.999999);
}

// Across a cell face the field is continuous (the jump is ~ |∇N|·2ε ≈ 1e-5 here; truncation
// steps are measure-zero events). Cell indexing by truncation toward zero instead of floor
// would duplicate cell 0 and break this at x = 0; a bad 64-bit cell hash would at large x.
TEST(GaborNoise, ContinuousAcrossCellFacesAtNegativeAndLargeCoordinates) {
  const GaborNoise g(GaborParams{});
  const double r = g.cell_size();
  for (double face_cell : {0.0, -1.0, -3.0e6, 4.0e9}) {
    int jumps = 0;
    for (int s = 0; s < 200; ++s) {
      const double v = 50.0 * shaft::unit_double(shaft::hash_words(5, uint64_t(s))) - 25.0;
      const double w = 50.0 * shaft::unit_double(shaft::hash_words(6, uint64_t(s))) - 25.0;
      const double eps = 1e-6;
      const double x0 = (face_cell - eps) * r, x1 = (face_cell + eps) * r;
      jumps += std::abs(g.evaluate(x0, v, w) - g.evaluate(x1, v, w)) > 1e-3;
      jumps += std::abs(g.evaluate(v, x0, w) - g.evaluate(v, x1, w)) > 1e-3;
      jumps += std::abs(g.evaluate(v, w, x0) - g.evaluate(v, w, x1)) > 1e-3;
    }
    EXPECT_EQ(jumps, 0) << "face at cell " << face_cell;
  }
  EXPECT_TRUE(std::isnan(g.evaluate(NAN, 0.0, 0.0)));
  EXPECT_TRUE(std::isnan(g.evaluate(0.0, INFINITY, 0.0)));
}

void expect_input_error(const GaborParams& gp, const std::string& name) {
  try {
    GaborNoise g(gp);
    ADD_FAILURE() << "no InputError for " << name;
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
  }
}

TEST(GaborNoise, InvalidParametersThrowInputError) {
  const GaborParams ok;
  EXPECT_NO_THROW(GaborNoise{ok});
  auto with = [&](auto edit) {
    GaborParams p = ok;
    edit(p);
    return p;
  };
  for (double v : {-1e-9, -2.0, double(NAN), double(INFINITY)})
    expect_input_error(with([&](GaborParams& p) { p.frequency = v; }), "frequency");
  for (double v : {0.0, -1.0, double(NAN), double(INFINITY)})
    expect_input_error(with([&](GaborParams& p) { p.bandwidth = v; }), "bandwidth");
  for (double v : {0.0, -3.0, double(NAN), 1e7})
    expect_input_error(with([&](GaborParams& p) { p.impulses_per_cell = v; }), "impulses_per_cell");
  for (double v : {0.0, 1.0, -0.5, 1.5, double(NAN)})
    expect_input_error(with([&](GaborParams& p) { p.truncation = v; }), "truncation");
  expect_input_error(with([](GaborParams& p) { p.orientation = {0.0, 0.0, 0.0}; }), "orientation");
  expect_input_error(with([](GaborParams& p) { p.orientation = {NAN, 0.0, 1.0}; }), "orientation");
  EXPECT_NO_THROW(GaborNoise{with([](GaborParams& p) { p.frequency = 0.0; })});
}

}  // namespace
