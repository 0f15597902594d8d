#include "shaft/bake/lognormal.h"

#include <cmath>
#include <limits>

namespace shaft {

double normal_cdf(double z) { return 0.5 * std::erfc(-z * M_SQRT1_2); }

double lognormal_cdf(double x, double mu, double sigma) {
  if (std::isnan(x) || std::isnan(mu) || std::isnan(sigma) || sigma < 0.0)
    return std::numeric_limits<double>::quiet_NaN();
  if (x <= 0.0) return 0.0;
  const double t = std::log(x) - mu;  // finite for any positive finite x; +inf for x = inf
  if (sigma == 0.0) return t > 0.0 ? 1.0 : (t < 0.0 ? 0.0 : 0.5);
  return normal_cdf(t / sigma);  // t/σ may overflow to ±inf: erfc handles that exactly
}

float lognormal_cdf_float(double x, double mu, double inv_sigma) {
  if (!(x > 0.0)) return 0.0f;
  const double z = (std::log(x) - mu) * inv_sigma;  // ±inf only for x = inf or extreme μ/σ
  return 0.5f * std::erfc(float(-z * M_SQRT1_2));    // erfcf(±inf) = 0 or 2: exact limits
}

}  // namespace shaft
