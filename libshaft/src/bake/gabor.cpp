// 3D sparse-convolution Gabor noise (Lagae et al. 2009, §3): see gabor.h and docs/model.md.
//
// Everything random is a stateless hash (hash.h):
//   count of cell c     = Poisson⁻¹(unit(cell_hash(c, kGaborCount, key)))
//   impulse i of cell c = hash_words(cell_hash(c, kGaborImpulse, key), i) → position, then
//                         two further mix64 steps → (weight, phase) and (ω) when it is used,
// with key = hash_words(seed, salt). No draw depends on the evaluation order, so a value is
// a pure function of (p, params, salt) on any thread count.
#include "shaft/bake/gabor.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
// Cells beyond ±2^52 cannot hold a fractional position any more; clamping there keeps the
// double → int64 conversion defined for any finite input.
constexpr double kMaxCell = 4503599627370496.0;
// Above this mean an evaluation tests ~27 million impulses: certainly a unit mistake.
constexpr double kMaxImpulsesPerCell = 1e6;
// Identifies each constructed noise for the per-thread impulse store (evaluate).
std::atomic<uint64_t> g_next_instance{1};

std::string number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void validate(const GaborParams& p) {
  if (!(std::isfinite(p.frequency) && p.frequency >= 0.0))
    throw InputError("gabor: frequency must be finite and >= 0 (cycles per world unit), got " +
                     number(p.frequency));
  if (!(std::isfinite(p.bandwidth) && p.bandwidth > 0.0))
    throw InputError("gabor: bandwidth must be finite and > 0 (1/world unit), got " + number(p.bandwidth));
  if (!(p.impulses_per_cell > 0.0 && p.impulses_per_cell <= kMaxImpulsesPerCell))
    throw InputError("gabor: impulses_per_cell must be in (0, 1e6], got " + number(p.impulses_per_cell));
  if (!(p.truncation > 0.0 && p.truncation < 1.0))
    throw InputError("gabor: truncation must be in the open interval (0, 1), got " + number(p.truncation));
  const auto& o = p.orientation;
  const double n2 = o[0] * o[0] + o[1] * o[1] + o[2] * o[2];
  if (!(std::isfinite(n2) && n2 > 0.0))
    throw InputError("gabor: orientation must be a finite non-zero vector, got (" + number(o[0]) + ", " +
                     number(o[1]) + ", " + number(o[2]) + ")");
}

/// Uniform in (0, 1) from a 21- or 32-bit field: bin-centred, so that the mean is exactly 1/2.
/// (Converted through int64_t: x86-64 has no cheap unsigned 64-bit → double conversion.)
inline double unit21(uint64_t v) { return (double(int64_t(v & 0x1FFFFF)) + 0.5) * 0x1.0p-21; }
inline double unit32(uint64_t v) { return (double(int64_t(v & 0xFFFFFFFFu)) + 0.5) * 0x1.0p-32; }

/// cos and sin of 2π·turns. A polynomial instead of libm: the same bits from any compiler
/// and library, and ~10× cheaper than glibc's sincos here (bench/bench_gabor.cpp). The
/// argument is reduced to the nearest quarter turn, |x| ≤ π/4, where the Taylor series to
/// x¹³ is within 1e-11 — far below the noise's own resolution (21-bit positions).
struct CosSin {
  double c, s;
};
inline CosSin cos_sin_turns(double turns) {
  const double q = std::floor(4.0 * turns + 0.5);
  const double x = kTwoPi * (turns - 0.25 * q);
  const double x2 = x * x;
  const double s = x * (1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880 +
                   x2 * (-1.0 / 39916800 + x2 * (1.0 / 6227020800.0)))))));
  const double c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320 +
                   x2 * (-1.0 / 3628800 + x2 * (1.0 / 479001600.0))))));
  // Rotate by q quarter turns without a branch (the quadrant is random: a switch would be
  // mispredicted half the time): (c, s) → (c, s), (−s, c), (−c, −s), (s, −c).
  static constexpr double kSign[2] = {1.0, -1.0};
  const int64_t qi = int64_t(q);  // two's complement: −1 & 3 = 3, a quarter turn back
  const double cs[2] = {c, s};
  return {kSign[((qi + 1) >> 1) & 1] * cs[qi & 1], kSign[(qi >> 1) & 1] * cs[(qi & 1) ^ 1]};
}

/// e^x for x ≤ 0, the envelope's range. Like cos_sin_turns, a polynomial for identical bits
/// everywhere and speed: x = k ln 2 + f with |f| ≤ ln 2 / 2 (Cody–Waite split of ln 2),
/// Taylor to f¹² (relative error < 2e-15), times 2^k built in the exponent field.
inline double exp_nonpositive(double x) {
  if (x < -700.0) return 0.0;  // e^−700 = 1e-304: nothing the noise can resolve
  constexpr double kLog2e = 1.4426950408889634074, kLn2Hi = 0.693147180369123816490,
                   kLn2Lo = 1.90821492927058770002e-10;
  const double k = std::floor(x * kLog2e + 0.5);
  const double f = (x - k * kLn2Hi) - k * kLn2Lo;
  // Horner in f², even and odd halves, for a shorter dependency chain.
  const double f2 = f * f;
  const double even = 1.0 + f2 * (1.0 / 2 + f2 * (1.0 / 24 + f2 * (1.0 / 720 + f2 * (1.0 / 40320 +
                      f2 * (1.0 / 3628800 + f2 * (1.0 / 479001600.0))))));
  const double odd = f * (1.0 + f2 * (1.0 / 6 + f2 * (1.0 / 120 + f2 * (1.0 / 5040 + f2 * (1.0 / 362880 +
                     f2 * (1.0 / 39916800.0))))));
  const double p = even + odd;
  const uint64_t bits = uint64_t(int64_t(k) + 1023) << 52;  // k ≥ −1011 here: a normal number
  double scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

}  // namespace

GaborNoise::GaborNoise(const GaborParams& params, uint64_t salt) : params_(params), salt_(salt) {
  validate(params_);
  const double a = params_.bandwidth;
  const double t = params_.truncation;
  log_t_ = std::log(t);
  // r: exp(−π a² r²) = t (Lagae et al. 2009, §3.3).
  cell_size_ = std::sqrt(-log_t_ / M_PI) / a;
  inv_cell_size_ = 1.0 / cell_size_;
  rate_ = params_.impulses_per_cell / (cell_size_ * cell_size_ * cell_size_);
  // Campbell: σ² = λ E[w²] ∫ g² dx, with E_φ[cos²] = 1/2 and ∫ exp(−2π a² |x|²) d³x =
  // (2a²)^(−3/2), so ∫ g² = 1/(4√2 a³); E[w²] = 1/3 for w uniform in [−1, 1].
  variance_ = rate_ * (1.0 / 3.0) / (4.0 * M_SQRT2 * a * a * a);
  // The truncated kernel keeps the fraction P(|X| ≤ r) of that integral, X ~ N(0, I/(4π a²)):
  // the χ²₃ CDF at 4π a² r² = −4 ln t.
  const double kept = std::erf(std::sqrt(-2.0 * log_t_)) - std::sqrt(-8.0 * log_t_ / M_PI) * t * t;
  truncated_variance_ = variance_ * kept;
  sigma_ = std::sqrt(variance_);
  const auto& o = params_.orientation;
  const double inv_norm = 1.0 / std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
  omega0_ = {o[0] * inv_norm, o[1] * inv_norm, o[2] * inv_norm};
  key_ = hash_words(params_.seed, salt_);
  phase_per_cell_ = params_.frequency * cell_size_;

  // Poisson CDF for inversion, tabulated in log space (no underflow of e^(−m) for large m)
  // over [m − 10√m − 10, m + 12√m + 24]; the omitted tails are below 1e-20.
  const double m = params_.impulses_per_cell;
  const double sd = std::sqrt(m);
  const double lo = std::max(0.0, std::floor(m - 10.0 * sd - 10.0));
  const double hi = std::ceil(m + 12.0 * sd + 24.0);
  count_min_ = uint32_t(lo);
  count_cdf_.clear();
  count_cdf_.reserve(size_t(hi - lo) + 1);
  double cdf = 0.0;
  for (double k = lo; k <= hi; k += 1.0) {
    cdf += std::exp(-m + k * std::log(m) - std::lgamma(k + 1.0));
    count_cdf_.push_back(cdf);
  }
  instance_id_ = g_next_instance.fetch_add(1, std::memory_order_relaxed);
  count_guide_.assign(256, 0);
  size_t j = 0;
  for (size_t b = 0; b < count_guide_.size(); ++b) {
    const double u = double(b) / double(count_guide_.size());
    while (j + 1 < count_cdf_.size() && count_cdf_[j] <= u) ++j;
    count_guide_[b] = uint32_t(j);
  }
}

uint64_t GaborNoise::poisson_count(double u) const {
  // Inversion with a guide table (Chen & Asau 1974): start at the first entry that can hold
  // u's bucket, then walk; on average about one step.
  size_t j = count_guide_[size_t(u * double(count_guide_.size()))];
  const size_t last = count_cdf_.size() - 1;  // u beyond the tabulated CDF: tail < 1e-20
  while (j < last && count_cdf_[j] <= u) ++j;
  return count_min_ + j;
}

namespace {

/// What an impulse carries besides its position.
struct Marks {
  double w;      ///< weight, uniform in (−1, 1)
  double phase;  ///< φ/2π, uniform in (0, 1)
  double om[3];  ///< ω, unit
};

/// Draw 1: the impulse's position in its cell, cell units, 21 bits per axis (r/2M).
inline void impulse_position(uint64_t h_pos, double u[3]) {
  u[0] = unit21(h_pos >> 43);
  u[1] = unit21(h_pos >> 22);
  u[2] = unit21(h_pos >> 1);
}

/// Draws 2 and 3, chained from the position hash: (weight, phase), then ω if isotropic.
inline Marks impulse_marks(uint64_t h_pos, bool isotropic, const std::array<double, 3>& omega0) {
  const uint64_t h_wp = mix64(h_pos);
  Marks m{2.0 * unit32(h_wp >> 32) - 1.0, unit32(h_wp), {omega0[0], omega0[1], omega0[2]}};
  if (isotropic) {
    const uint64_t h_dir = mix64(h_wp);
    m.om[2] = 1.0 - 2.0 * unit32(h_dir >> 32);  // Archimedes: z uniform in (−1, 1)
    const double s = std::sqrt(std::max(0.0, 1.0 - m.om[2] * m.om[2]));
    const CosSin az = cos_sin_turns(unit32(h_dir));
    m.om[0] = s * az.c;
    m.om[1] = s * az.s;
  }
  return m;
}

/// w·g(d) = w·exp(−π a² |d|²)·cos(2π F0 ω·d + φ), d in cell units, where −π a² r² = ln t.
/// The one place the kernel is written: the cached and direct paths give identical bits.
inline double weighted_kernel(const double d[4], const Marks& m, double log_t, double cycles_per_cell) {
  const double turns = cycles_per_cell * (m.om[0] * d[0] + m.om[1] * d[1] + m.om[2] * d[2]) + m.phase;
  return m.w * exp_nonpositive(log_t * d[3]) * cos_sin_turns(turns).c;
}

}  // namespace

/// The impulses of the 27 cells around one home cell, kept per thread and per noise (see
/// evaluate): a bake visits many voxels per cell, and this skips all the hashing for them.
struct GaborNoise::Neighbourhood {
  uint64_t owner = 0;  ///< instance_id_ of the noise it holds, 0 for none
  bool built = false;
  int64_t home[3] = {0, 0, 0};
  bool has_last = false;  ///< the home cell of this noise's previous lookup on this thread
  int64_t last[3] = {0, 0, 0};
  struct Impulse {
    double u[3];
    Marks m;
  };
  std::vector<Impulse> impulses;
  uint32_t begin[28] = {};  ///< impulses of neighbour cell c: [begin[c], begin[c + 1])
};

namespace {
// A few entries per thread, so that interleaved noises (GaborDirections' three) do not evict
// each other; indexed by instance id.
constexpr int kCacheEntries = 4;
thread_local GaborNoise::Neighbourhood t_cache[kCacheEntries];
}  // namespace

GaborNoise::CellDraws GaborNoise::cell_draws(const int64_t cell[3]) const {
  const uint64_t word = hash_words(uint64_t(cell[0]), uint64_t(cell[1]), uint64_t(cell[2]));
  return {poisson_count(unit_double(cell_hash(word, Channel::kGaborCount, key_))),
          cell_hash(word, Channel::kGaborImpulse, key_)};
}

double GaborNoise::cell_sum(const int64_t cell[3], const double o[3]) const {
  const CellDraws cd = cell_draws(cell);
  // Two passes per chunk: positions first, keeping the impulses within the kernel's radius
  // without a branch (about 1 in 5 of those tested), then the kernel only for those.
  constexpr int kChunk = 32;
  double kd[kChunk][4];
  uint64_t kh[kChunk];
  double sum = 0.0;
  for (uint64_t n0 = 0; n0 < cd.count; n0 += kChunk) {
    const int len = int(std::min<uint64_t>(kChunk, cd.count - n0));
    int kept = 0;
    for (int q = 0; q < len; ++q) {
      const uint64_t h_pos = hash_words(cd.impulse_key, n0 + uint64_t(q));
      double u[3];
      impulse_position(h_pos, u);
      for (int a = 0; a < 3; ++a) kd[kept][a] = o[a] - u[a];
      kd[kept][3] = kd[kept][0] * kd[kept][0] + kd[kept][1] * kd[kept][1] + kd[kept][2] * kd[kept][2];
      kh[kept] = h_pos;
      kept += kd[kept][3] < 1.0 ? 1 : 0;  // beyond r the kernel is below t·K: truncated
    }
    for (int q = 0; q < kept; ++q)
      sum += weighted_kernel(kd[q], impulse_marks(kh[q], params_.isotropic, omega0_), log_t_, phase_per_cell_);
  }
  return sum;
}

double GaborNoise::cached_cell_sum(const Neighbourhood& nb, int c, const double o[3]) const {
  // The same arithmetic in the same order as cell_sum, on stored draws.
  constexpr int kChunk = 32;
  double kd[kChunk][4];
  uint32_t ki[kChunk];
  double sum = 0.0;
  for (uint32_t n0 = nb.begin[c]; n0 < nb.begin[c + 1]; n0 += kChunk) {
    const int len = int(std::min<uint32_t>(kChunk, nb.begin[c + 1] - n0));
    int kept = 0;
    for (int q = 0; q < len; ++q) {
      const double* u = nb.impulses[n0 + uint32_t(q)].u;
      for (int a = 0; a < 3; ++a) kd[kept][a] = o[a] - u[a];
      kd[kept][3] = kd[kept][0] * kd[kept][0] + kd[kept][1] * kd[kept][1] + kd[kept][2] * kd[kept][2];
      ki[kept] = n0 + uint32_t(q);
      kept += kd[kept][3] < 1.0 ? 1 : 0;
    }
    for (int q = 0; q < kept; ++q) sum += weighted_kernel(kd[q], nb.impulses[ki[q]].m, log_t_, phase_per_cell_);
  }
  return sum;
}

void GaborNoise::build(Neighbourhood& nb, const int64_t home[3]) const {
  nb.impulses.clear();
  int c = 0;
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j)
      for (int k = -1; k <= 1; ++k, ++c) {
        const int64_t cell[3] = {home[0] + i, home[1] + j, home[2] + k};
        const CellDraws cd = cell_draws(cell);
        nb.begin[c] = uint32_t(nb.impulses.size());
        for (uint64_t n = 0; n < cd.count; ++n) {
          const uint64_t h_pos = hash_words(cd.impulse_key, n);
          Neighbourhood::Impulse imp;
          impulse_position(h_pos, imp.u);
          imp.m = impulse_marks(h_pos, params_.isotropic, omega0_);
          nb.impulses.push_back(imp);
        }
      }
  nb.begin[27] = uint32_t(nb.impulses.size());
  std::copy(home, home + 3, nb.home);
  nb.built = true;
}

double GaborNoise::evaluate(double x, double y, double z) const {
  // Position in cell units; the cell side r is 1 there, and so is the kernel's radius.
  const double g[3] = {x * inv_cell_size_, y * inv_cell_size_, z * inv_cell_size_};
  if (!(std::isfinite(g[0]) && std::isfinite(g[1]) && std::isfinite(g[2])))
    return std::numeric_limits<double>::quiet_NaN();
  int64_t home[3];
  double local[3];   // position inside the home cell, [0, 1)
  double gap[3][3];  // per axis, squared distance from p to the slab of offset −1, 0, +1
  for (int k = 0; k < 3; ++k) {
    const double f = std::floor(g[k]);  // floor, not truncation: negative p too
    local[k] = g[k] - f;
    home[k] = int64_t(std::clamp(f, -kMaxCell, kMaxCell));
    gap[k][0] = local[k] * local[k];
    gap[k][1] = 0.0;
    gap[k][2] = (1.0 - local[k]) * (1.0 - local[k]);
  }
  // Cache policy: use this thread's stored neighbourhood when p's home cell is the one held;
  // on a miss, build it only if the previous lookup was in this or an adjacent cell
  // (coherent access, as in a bake), else evaluate directly (random access would pay for
  // building and never reuse it). Both paths give identical bits.
  Neighbourhood& nb = t_cache[instance_id_ % kCacheEntries];
  if (nb.owner != instance_id_) {
    nb.owner = instance_id_;
    nb.built = false;
    nb.has_last = false;
  }
  bool cached = nb.built && nb.home[0] == home[0] && nb.home[1] == home[1] && nb.home[2] == home[2];
  if (!cached && nb.has_last && std::abs(nb.last[0] - home[0]) <= 1 && std::abs(nb.last[1] - home[1]) <= 1 &&
      std::abs(nb.last[2] - home[2]) <= 1) {
    build(nb, home);
    cached = true;
  }
  std::copy(home, home + 3, nb.last);
  nb.has_last = true;
  // The 3×3×3 neighbourhood, less the cells entirely beyond r (on average 20.6 remain).
  double sum = 0.0;
  int c = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double gij = gap[0][i] + gap[1][j];
      for (int k = 0; k < 3; ++k, ++c) {
        if (gij + gap[2][k] >= 1.0) continue;
        const double o[3] = {local[0] - (i - 1), local[1] - (j - 1), local[2] - (k - 1)};
        if (cached) {
          sum += cached_cell_sum(nb, c, o);
        } else {
          const int64_t cell[3] = {home[0] + (i - 1), home[1] + (j - 1), home[2] + (k - 1)};
          sum += cell_sum(cell, o);
        }
      }
    }
  }
  return sum;
}

}  // namespace shaft
