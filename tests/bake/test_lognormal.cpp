// Paper Eq. 2: the log-normal CDF, checked against an independent quadrature of the
// log-normal density and against its limits.
#include <gtest/gtest.h>

#include <cmath>

#include "shaft/bake/lognormal.h"

namespace {

// Independent evaluation: Simpson's rule on the normal density in z = (ln x − μ)/σ from
// z = −12 (where the tail is below 1e-32) to the target.
double cdf_by_quadrature(double x, double mu, double sigma) {
  const double z = (std::log(x) - mu) / sigma;
  const double a = -12.0;
  if (z <= a) return 0.0;
  const int n = 20000;
  const double h = (z - a) / n;
  double s = 0;
  for (int i = 0; i <= n; ++i) {
    const double t = a + i * h;
    const double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
    s += w * std::exp(-0.5 * t * t);
  }
  return s * h / 3.0 / std::sqrt(2.0 * M_PI);
}

TEST(LogNormal, MatchesQuadratureOfTheDensity) {
  for (double mu : {0.0, 0.5, 2.0}) {
    for (double sigma : {0.1, 0.5, 2.0}) {
      for (double x : {0.01, 0.5, 1.0, 1.6487, 3.0, 7.389, 10.0}) {
        const double ref = cdf_by_quadrature(x, mu, sigma);
        // Simpson with h ≤ 1e-3 on a smooth integrand: error far below 1e-10.
        EXPECT_NEAR(shaft::lognormal_cdf(x, mu, sigma), ref, 1e-10) << "x=" << x << " mu=" << mu << " s=" << sigma;
      }
    }
  }
}

TEST(LogNormal, MedianIsExpMu) {
  for (double mu : {-1.0, 0.0, 0.5, 2.0}) EXPECT_NEAR(shaft::lognormal_cdf(std::exp(mu), mu, 0.5), 0.5, 1e-15);
}

TEST(LogNormal, NonPositiveXIsZero) {
  EXPECT_EQ(shaft::lognormal_cdf(0.0, 0.5, 0.5), 0.0);
  EXPECT_EQ(shaft::lognormal_cdf(-3.0, 0.5, 0.5), 0.0);
  EXPECT_EQ(shaft::lognormal_cdf(-0.0, 0.5, 0.0), 0.0);
}

TEST(LogNormal, SigmaToZeroIsAStepAtExpMu) {
  const double mu = 2.0, step = std::exp(mu);
  EXPECT_EQ(shaft::lognormal_cdf(step * 0.999, mu, 0.0), 0.0);
  EXPECT_EQ(shaft::lognormal_cdf(step * 1.001, mu, 0.0), 1.0);
  // Tiny σ approaches the step without NaN, on both sides.
  for (double s : {1e-6, 1e-12, 1e-300}) {
    EXPECT_EQ(shaft::lognormal_cdf(step * 0.9, mu, s), 0.0);
    EXPECT_EQ(shaft::lognormal_cdf(step * 1.1, mu, s), 1.0);
  }
}

TEST(LogNormal, HugeSigmaAndTailsStayInUnitInterval) {
  for (double s : {1e3, 1e6, 1e300}) {
    for (double x : {1e-300, 1e-5, 1.0, 1e5, 1e300}) {
      const double d = shaft::lognormal_cdf(x, 0.5, s);
      EXPECT_TRUE(d >= 0.0 && d <= 1.0) << d;
      // |ln x − μ| ≤ 12 and σ ≥ 1e3 give |z| ≤ 0.0125, so |Φ − ½| ≤ 0.0125/√(2π) < 0.005.
      if (std::fabs(std::log(x)) <= 12) {
        EXPECT_NEAR(d, 0.5, 0.005) << "x=" << x << " σ=" << s;
      }
    }
  }
  EXPECT_EQ(shaft::lognormal_cdf(INFINITY, 0.5, 0.5), 1.0);
}

TEST(LogNormal, MonotoneInX) {
  double prev = 0;
  for (int i = 1; i <= 1000; ++i) {
    const double d = shaft::lognormal_cdf(i * 0.01, 0.5, 0.5);
    EXPECT_GE(d, prev);
    prev = d;
  }
}

TEST(LogNormal, FloatFastPathMatchesTheDoubleModel) {
  double worst = 0;
  for (double sigma : {1e-300, 1e-6, 0.1, 0.5, 3.0, 1e6}) {
    for (double mu : {-50.0, 0.0, 0.5, 2.0, 50.0}) {
      for (int i = -10; i <= 20000; ++i) {
        const double x = i * 5e-4;
        const float fast = shaft::lognormal_cdf_float(x, mu, 1.0 / sigma);
        ASSERT_FALSE(std::isnan(fast));
        worst = std::max(worst, std::fabs(double(fast) - double(float(shaft::lognormal_cdf(x, mu, sigma)))));
      }
    }
  }
  // float erfc is good to ~2 ulp of its result (≤ 2·6e-8 near 1) plus the rounding of its
  // argument: 3e-7 bounds both.
  EXPECT_LT(worst, 3e-7);
}

TEST(LogNormal, InvalidSigmaIsNaN) {
  EXPECT_TRUE(std::isnan(shaft::lognormal_cdf(1.0, 0.5, -1.0)));
  EXPECT_TRUE(std::isnan(shaft::lognormal_cdf(NAN, 0.5, 0.5)));
}

}  // namespace
