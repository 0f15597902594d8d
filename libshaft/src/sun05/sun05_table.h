// Sun05 tables: layout and inline lookups (docs/sun05.md, "Table design").
//
//   F table   Φ(u, v) = F(u, v) / (v·e1(u·v))           axes p(u), v           (F API)
//   H table   R̃(u, η) = H(u, η)·(1/η + u/sin²η)/ρ(u/η) axes p(u), η           (airlight)
//   surface   Ê(T, θ) = (1 + T)·e^{T}·Gn(T, θ)          axes x(T), μ or (1−μ)^¼ (G0, Gn)
// with p(u) = √u/(1 + √u/4), x(T) = √T/(1 + √T/4) (√ near 0, compressive for large values).
// ρ(z) = (1 + z)·∫₀^∞ e^{−zx}/(1 + x)² dx is the corner function: as u, η → 0 together, H
// depends on z = u/η only (H → η ρ(z)/(1 + z)); dividing it out leaves R̃ smooth, and ρ
// itself is a fine 1D table on w = √z/(1 + √z). For G0 the angle axis is y = sign(μ)·√|μ| (odd node
// count, so the horizon μ = 0 is a node: G0 has a |μ| ln|μ| term and, for large T, a kink
// there). All stored functions are O(1) and smooth; beyond the tables the asymptotic forms of
// sun05_math.h take over.
#pragma once

#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "shaft/sun05/sun05.h"
#include "sun05_math.h"

namespace shaft::sun05 {

namespace detail {
inline constexpr double kAxisScale = 4.0;   // p = s/(1 + s/4) for s = √u or √T
inline constexpr int kRhoNodes = 4097;      // nodes of the corner function ρ on w ∈ [0, 1]
inline double compress(double s) { return s / (1 + s * (1 / kAxisScale)); }
inline double expand(double p) { return p / (1 - p * (1 / kAxisScale)); }

/// A bilinear table over [0, x_max] × [0, y_max], row-major in x.
struct Grid {
  int nx = 0, ny = 0;
  double x_max = 0, y_max = 0, inv_dx = 0, inv_dy = 0;
  std::vector<float> v;
  void init(int nx_, int ny_, double x_max_, double y_max_) {
    nx = nx_;
    ny = ny_;
    x_max = x_max_;
    y_max = y_max_;
    inv_dx = (nx - 1) / x_max;
    inv_dy = (ny - 1) / y_max;
    v.assign(size_t(nx) * ny, 0.0f);
  }
  double x_node(int i) const { return i * x_max / (nx - 1); }
  double y_node(int j) const { return j * y_max / (ny - 1); }
  float& at(int i, int j) { return v[size_t(i) * ny + j]; }
  /// Bilinear at (x, y), both clamped into the table (callers keep them inside).
  double lookup(double x, double y) const {
    const double fx = std::max(0.0, x * inv_dx);
    const int i = std::min(int(fx), nx - 2);
    return along_y(row(i), std::min(fx - i, 1.0), y);
  }
  /// The first value of row i (x node i).
  const float* row(int i) const { return &v[size_t(i) * ny]; }
  /// Between rows r0 and r0 + ny with weight wx toward the second, bilinear at y.
  double along_y(const float* r0, double wx, double y) const {
    const double fy = std::max(0.0, y * inv_dy);
    const int j = std::min(int(fy), ny - 2);
    const double wy = std::min(fy - j, 1.0);
    const float* a0 = r0 + j;
    const float* a1 = a0 + ny;
    const double a = a0[0] + wy * (a0[1] - a0[0]);
    const double b = a1[0] + wy * (a1[1] - a1[0]);
    return a + wx * (b - a);
  }
};
}  // namespace detail

struct SurfaceTable {
  double n = 1;
  bool cos_axis = true;      ///< angle axis sign(μ)√|μ| + 1 ∈ [0, 2]; else (1 − μ)^¼ ∈ [0, 2^¼]
  detail::Grid e;            ///< (1 + T)·e^{T}·Gn over (x(T), angle)
  std::vector<double> b, k;  ///< asymptote e^{T}Gn ≈ (a ln T + b + k/T)/T beyond T_max, per node
  double build_seconds = 0;

  double angle_coord(double mu) const {
    if (cos_axis) return 1 + (mu >= 0 ? std::sqrt(mu) : -std::sqrt(-mu));
    return std::sqrt(std::sqrt(std::max(0.0, 1 - mu)));
  }
  /// e^{T}·Gn(T, acos μ).
  double scaled(double T, double mu) const {
    mu = std::min(1.0, std::max(-1.0, mu));
    T = std::max(T, 0.0);
    const double y = angle_coord(mu);
    if (T < detail::kTableTMax) return e.lookup(detail::compress(std::sqrt(T)), y) / (1 + T);
    const double fy = y * e.inv_dy;
    const int j = std::min(int(fy), e.ny - 2);
    const double wy = std::min(fy - j, 1.0);
    const double bb = b[j] + wy * (b[j + 1] - b[j]);
    const double kk = k[j] + wy * (k[j + 1] - k[j]);
    const double a = mu > 0 ? 2 * detail::kPi * (n == 1 ? mu : std::pow(mu, n)) : 0.0;
    return std::max(0.0, (a * std::log(T) + bb + kk / T) / T);
  }
};

struct Tables {
  TableResolution res;
  detail::Grid F;  ///< Φ(p(u), v)
  detail::Grid H;  ///< R̃(p(u), η) − 1 (R̃ ≈ 1: storing the deviation keeps float precision)
  std::vector<double> rho;  ///< ρ(z) on w = √z/(1 + √z) ∈ [0, 1]

  double rho_lookup(double z) const {
    const double r = std::sqrt(z), w = r / (1 + r);
    const double f = w * (detail::kRhoNodes - 1);
    const int k = std::min(int(f), detail::kRhoNodes - 2);
    return rho[k] + (f - k) * (rho[k + 1] - rho[k]);
  }
  std::shared_ptr<const SurfaceTable> g0;
  double build_seconds = 0;

  /// H(u, η) from the table (u < kTableUMax) or its asymptote.
  double H_lookup(double u, double eta) const {
    if (!(eta > 0)) return 0.0;
    if (!(u > 0)) return std::min(eta, detail::kHalfPi);  // H(0, η) = η
    if (u >= detail::kTableUMax) return detail::H_asymptotic(u, eta);
    eta = std::min(eta, detail::kHalfPi);
    const double z = u / eta;
    const double R = (1 + H.lookup(detail::compress(std::sqrt(u)), eta)) * rho_lookup(z);
    if (eta < 1e-100) return R * eta / (1 + z);  // sin η = η; avoids 0/0 below
    const double s = std::sin(eta), s2 = s * s;
    return R * eta * s2 / (s2 + u * eta);
  }
  /// F(u, v) from the table or its asymptote.
  double F_lookup(double u, double v) const {
    if (!(v > 0)) return 0.0;
    if (u >= detail::kTableUMax) return detail::F_asymptotic(u, v);
    return F.lookup(detail::compress(std::sqrt(u)), v) * v * detail::e1(u * v);
  }

  /// The Gn table for exponent n, built on first request (locked cache).
  std::shared_ptr<const SurfaceTable> gn(double n) const;

  // State for building Gn tables later: e^{T}-free H rows on the γ grid of each T node.
  // Empty when the tables came from the cache: built on the first Gn table that misses it.
  std::vector<double> T_nodes;
  mutable std::vector<std::vector<double>> h_rows;
  std::string cache_dir;  ///< where Gn tables are looked up and stored ("" = no cache)
  mutable std::mutex gn_mutex;
  mutable std::vector<std::shared_ptr<const SurfaceTable>> gn_cache;
};

/// Builds every table of `res` (in parallel); Gn tables come later through Tables::gn.
std::shared_ptr<Tables> build_tables(const TableResolution& res);
/// The tables of `res` from the cache in `dir` ("" = none), else built and stored there.
std::shared_ptr<const Tables> obtain_tables(const TableResolution& res, const std::string& dir,
                                            TableCacheResult* info = nullptr);
/// The process-wide tables of the default resolution, built on first call.
std::shared_ptr<const Tables> default_tables();
/// The process-wide tables of `res` (through the cache), one set per resolution.
std::shared_ptr<const Tables> shared_tables(const TableResolution& res);

// Single table entries, as the build computes them (the cache's spot check recomputes a few).
double table_rho_entry(int k);
float table_F_entry(const Tables& tb, int i, int j);  // needs tb.F's axes
float table_H_entry(const Tables& tb, int i, int j);  // needs tb.H's axes and tb.rho

// The cache files (sun05_cache.cpp). Loads return null on any mismatch (`why` says which).
std::string tables_cache_path(const std::string& dir, const TableResolution& res);
std::string surface_cache_path(const std::string& dir, const TableResolution& res, double n);
std::shared_ptr<Tables> load_tables(const std::string& dir, const TableResolution& res, std::string& why);
bool store_tables(const std::string& dir, const Tables& tb);
std::shared_ptr<SurfaceTable> load_surface(const std::string& dir, const TableResolution& res, double n);
bool store_surface(const std::string& dir, const TableResolution& res, const SurfaceTable& st);
/// Checksum of the tables' stored values (F, H, ρ, G0 and the given Gn tables).
uint64_t table_digest(const Tables& tb, const std::vector<std::shared_ptr<const SurfaceTable>>& gn);

}  // namespace shaft::sun05
