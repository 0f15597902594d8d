// The paper's particle density, Eq. 2 (§4): the log-normal cumulative distribution.
#pragma once

namespace shaft {

/// Standard normal CDF Φ(z), evaluated as ½·erfc(−z/√2) (accurate in both tails).
double normal_cdf(double z);

/// d̄ = Φ((ln x − μ) / σ) for x > 0 and 0 for x ≤ 0 (paper Eq. 2, docs/model.md).
/// σ = 0 is the limit: a step at x = e^μ (value ½ exactly at the step). σ < 0 or NaN
/// inputs are the caller's error and return NaN (validated by the recipe parser).
double lognormal_cdf(double x, double mu, double sigma);

/// The bake's fast path: the same d̄, with Φ evaluated in single precision (the grid
/// stores float). `inv_sigma` = 1/σ (σ > 0, so finite). Absolute error against
/// lognormal_cdf() rounded to float: below 3e-7 (tested).
float lognormal_cdf_float(double x, double mu, double inv_sigma);

}  // namespace shaft
