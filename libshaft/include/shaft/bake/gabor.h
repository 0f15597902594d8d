// 3D sparse-convolution Gabor noise (Lagae, Lefebvre, Drettakis & Dutré 2009), the paper's
// alternative density model and its future-work direction field (docs/model.md, "Gabor model").
//
// N(p) = Σ_i w_i · g(p − x_i), g(x) = K·exp(−π a² |x|²)·cos(2π F0 ω_i·x + φ_i),
// with impulses x_i a Poisson process of rate λ per unit volume, laid out per cell of side
// r = sqrt(−ln t / π) / a (the kernel is below t·K beyond r), weights w_i uniform in
// [−1, 1], and, for the isotropic mode, ω_i uniform on the sphere and φ_i uniform.
// Campbell's theorem gives the variance σ_N² = λ·E[w²]·K²/(4√2 a³) (random phase), which
// normalises the noise so that a recipe's contrast means the same at any frequency.
// The kernel is truncated at r (contributions beyond are zero), which keeps 99.26 % of that
// variance at t = 0.05 (truncated_variance()); 3×3×3 cells are searched.
// Gabor noise costs microseconds per lookup: bake it, never evaluate it per march step.
// Cost (bench/bench_gabor.cpp, default parameters): ~4 µs per scattered lookup, ~2.5 µs in
// bake order, where each thread keeps the impulses around the last cell it visited (the
// values are identical either way). evaluate() is safe to call from any number of threads.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace shaft {

/// Parameters of the noise; the allowed ranges are checked by GaborNoise's constructor.
struct GaborParams {
  double frequency = 2.0;          ///< F0, cycles per world unit, ≥ 0
  double bandwidth = 1.0;          ///< a, 1/world unit, > 0: envelope exp(−π a² |x|²)
  double impulses_per_cell = 16.0; ///< mean Poisson count per cell of side r, in (0, 1e6]
  bool isotropic = true;           ///< random ω per impulse; else the fixed orientation
  std::array<double, 3> orientation{0.0, 0.0, 1.0};  ///< ω0 (anisotropic mode), non-zero
  double truncation = 0.05;        ///< t in (0, 1): the kernel is cut where it falls below t·K
  uint64_t seed = 0;               ///< with the salt, the only source of randomness
};

class GaborNoise {
 public:
  /// `salt` decorrelates several noises built from one parameter set (e.g. the three
  /// components of a Gabor direction field). Throws InputError for invalid parameters.
  explicit GaborNoise(const GaborParams& params, uint64_t salt = 0);

  /// N(p), p in world units. Deterministic: a pure function of (p, params, salt). Any
  /// finite p works (cells are floor(p / r), 64-bit); a non-finite p gives NaN.
  double evaluate(double x, double y, double z) const;
  /// Campbell's theoretical variance σ_N² of N (random phase, K = 1), untruncated kernel:
  /// the normalisation docs/model.md prescribes.
  double variance() const { return variance_; }
  /// The variance of the truncated kernel actually evaluated: variance() times
  /// P(χ²₃ ≤ −4 ln t) = erf(√(−2 ln t)) − √(−8 ln t / π)·t², 0.99256 at t = 0.05 (0.74 % lost).
  double truncated_variance() const { return truncated_variance_; }
  /// √variance().
  double sigma() const { return sigma_; }
  /// Side r of the impulse cells, world units.
  double cell_size() const { return cell_size_; }
  /// λ, impulses per unit volume.
  double impulse_rate() const { return rate_; }
  const GaborParams& params() const { return params_; }

 public:
  struct Neighbourhood;  ///< per-thread store of the impulses around one cell (gabor.cpp)

 private:
  struct CellDraws {
    uint64_t count;        ///< Poisson number of impulses
    uint64_t impulse_key;  ///< hash from which impulse n's draws follow
  };
  /// Poisson count of a cell from a uniform u in [0, 1), by inversion of count_cdf_.
  uint64_t poisson_count(double u) const;
  CellDraws cell_draws(const int64_t cell[3]) const;
  /// Σ w g(p − x_i) over the impulses of one cell; o = p − the cell's corner, cell units.
  double cell_sum(const int64_t cell[3], const double o[3]) const;
  /// The same from stored draws: neighbour c (0..26, x slowest) of nb's home cell.
  double cached_cell_sum(const Neighbourhood& nb, int c, const double o[3]) const;
  /// Draws the impulses of the 27 cells around `home` into nb.
  void build(Neighbourhood& nb, const int64_t home[3]) const;

  GaborParams params_;
  uint64_t salt_;
  double cell_size_;
  double inv_cell_size_;
  double rate_;
  double variance_;
  double truncated_variance_;
  double sigma_;
  std::array<double, 3> omega0_;  ///< normalised orientation
  uint64_t key_;                  ///< hash of (seed, salt)
  double log_t_;                  ///< ln t = −π a² r²: the envelope is exp(ln t · |d/r|²)
  double phase_per_cell_;         ///< F0 · r: cycles per cell length
  uint32_t count_min_;            ///< smallest Poisson count tabulated (0 unless λ is large)
  std::vector<double> count_cdf_; ///< Poisson CDF from count_min_ on, for inversion
  std::vector<uint32_t> count_guide_;  ///< first CDF entry above b/size, per bucket b
  uint64_t instance_id_;          ///< never reused: keys the per-thread neighbourhood store
};

}  // namespace shaft
