// Sun, Ramamoorthi, Narasimhan & Nayar 2005, "A Practical Analytic Single Scattering Model
// for Real Time Rendering" (SIGGRAPH 2005): the special functions F, G0, Gn and the airlight
// and surface radiance built on them (docs/model.md, "Sun et al. 2005 special functions").
//
// Medium: homogeneous, extinction β (1/world unit), isotropic phase 1/(4π), single
// scattering, isotropic point light of intensity I0. Optical lengths are dimensionless:
//   T_sv = β·D_sv  viewer → light        T_vp = β·D_vp  viewer → end of the view ray
//   T_sp = β·D_sp  surface point → light γ = angle between view ray and direction to light
//
// Formulas (Sun et al. 2005, Eq. 4–6, 9–12; derivations in docs/sun05.md):
//   F(u, v)  = ∫₀ᵛ exp(−u·tan ξ) dξ,                               u ≥ 0, v ∈ [0, π/2]
//   L_a      = A0·[F(A1, v1) − F(A1, γ/2)]                            (airlight, Eq. 5)
//     A0 = β²·I0·exp(−T_sv·cos γ)/(2π·T_sv·sin γ),  A1 = T_sv·sin γ,
//     v1 = π/4 + ½·atan2(T_vp − T_sv·cos γ, T_sv·sin γ)
//   G0(T, θs) = ∫_{hemisphere} e^{−T cos γ'}/sin γ' · [F(T sin γ', π/2) − F(T sin γ', γ'/2)]
//               · cos θ' dω'   (θ' from the normal, γ' from the light; θs ∈ [0, π])
//   Gn(T, θr) = same, with max(cos θ', 0)ⁿ, θ' measured from the mirror direction r and the
//               lobe integrated over its own hemisphere (Sun's approximation: the surface
//               normal's horizon is not applied to the specular lobe)
//   L_p,diffuse  = I0·k_d·[e^{−T_sp}·max(cos θs, 0)/D_sp² + β²·G0(T_sp, θs)/(2π·T_sp)]  (Eq. 9)
//   L_p,specular = I0·k_s·[e^{−T_sp}·max(cos θr, 0)ⁿ/D_sp² + β²·Gn(T_sp, θr)/(2π·T_sp)]
// with θs the angle between the normal and the direction to the light and θr the angle
// between the mirror direction of the view ray and the direction to the light.
//
// Where the model diverges physically (see docs/sun05.md):
//   * D_sp → 0 (the light touches the surface): the direct term grows as 1/D_sp², the
//     scattered term as β/D_sp (β²/T_sp). SurfaceRadiance exposes both so callers clamp.
//   * The light on the view ray (γ = 0 with T_vp ≥ T_sv) or at the viewer (T_sv = 0): the
//     airlight integral ∫ dt/τ² diverges. airlight() floors the closest-approach optical
//     distance at kMinOpticalDistance, so it returns a large finite value, never Inf.
//   * In the paper's model T_sp is not β·D_sp, so β²/T_sp diverges as T_sp → 0 on its own;
//     G0 and Gn themselves stay finite there (G0(0, 0) = π(π/2 + 1)).
//
// Evaluation: every function returns a finite, non-negative double for every argument in
// its domain (and for slightly-out-of-domain arguments, which are clamped into it). NaN
// arguments give NaN. Table-mode errors are measured in bench/bench_sun05.cpp and asserted in
// tests/sun05/test_sun05.cpp.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace shaft::sun05 {

/// `table`: bilinear lookups in process-wide tables (~18 ns for G0; max relative error
///          1.7e-4 for G0, 7e-5 for F, 2.4e-5 for the airlight, see docs/sun05.md).
/// `exact`: adaptive Gauss–Kronrod quadrature in double (µs for F and the airlight, ms for
///          G0 and Gn; relative error ≤ 1e-7).
enum class Mode { table, exact };

/// Floor of the optical closest-approach distance T_sv·sin γ and of T_sv in airlight():
/// below it the airlight integral diverges (light on the view ray, or at the viewer).
inline constexpr double kMinOpticalDistance = 1e-12;

/// Table sizes (nodes per axis). The defaults meet the documented error bounds; other sizes
/// are for benchmarks that trade memory and build time against error.
struct TableResolution {
  int airlight_u = 384;   ///< nodes along the u axis of the F(u, v) and H(u, η) tables
  int airlight_v = 384;   ///< nodes along their v (F) and η = π/2 − v (H) axes
  int surface_t = 512;    ///< nodes along the T_sp axis of the G0 / Gn tables
  int surface_angle = 257;///< nodes along the angle axis of the G0 / Gn tables (made odd)
  bool operator==(const TableResolution& o) const {
    return airlight_u == o.airlight_u && airlight_v == o.airlight_v &&
           surface_t == o.surface_t && surface_angle == o.surface_angle;
  }
};

/// The two pieces of Sun's surface radiance (Eq. 9), in the units of I0 / world unit².
/// `direct` diverges as 1/D_sp² and `scattered` as β²/T_sp: callers that clamp apply their
/// clamp to each piece (docs/model.md, "Stability at the extremes").
struct SurfaceRadiance {
  double direct = 0;     ///< I0·k·e^{−T_sp}·max(cos θ, 0)ⁿ / D_sp²
  double scattered = 0;  ///< I0·k·β²·G(T_sp, θ) / (2π·T_sp); 0 when β = 0
  double G = 0;          ///< the bare G0(T_sp, θs) or Gn(T_sp, θr) that `scattered` used
  double total() const { return direct + scattered; }
};

struct Tables;        // opaque: the precomputed tables (libshaft/src/sun05_table.cpp)
struct SurfaceTable;  // opaque: one G0 or Gn table
class Evaluator;

/// Eq. 9 at one optical distance T_sp for many surface orientations: what depends on T_sp
/// alone (e^{−T_sp}, the G0 table's row and weight along T) is computed once, by
/// Evaluator::surface_row; each radiance() is then one interpolation along the angle.
/// radiance(I0, k_d, β, D_sp, cos θs) returns exactly the bits of
/// surface_radiance(I0, k_d, β, T_sp, D_sp, cos θs), in every mode (tested).
class SurfaceRow {
 public:
  SurfaceRadiance radiance(double I0, double k_d, double beta, double D_sp, double cos_theta_s) const;

 private:
  friend class Evaluator;
  const Evaluator* ev_ = nullptr;
  const SurfaceTable* table_ = nullptr;
  double T_ = 0, exp_T_ = 1, one_plus_T_ = 1, wx_ = 0;
  const float* r0_ = nullptr;  // the table row below T (null: the full evaluation per call)
};

/// Cheap to copy and thread-safe: all methods are const and share immutable tables.
/// Table mode takes the process-wide tables of the default resolution, built once (in
/// parallel with TBB) on first use; Gn tables are built once per exponent n. Exponents
/// listed at construction are looked up without locking; others go through a locked cache.
class Evaluator {
 public:
  explicit Evaluator(Mode mode = Mode::table, const std::vector<double>& specular_exponents = {});
  /// Table mode with its own tables of the given size (benchmarks, error studies).
  Evaluator(const TableResolution& resolution, const std::vector<double>& specular_exponents = {});

  Mode mode() const { return mode_; }

  /// F(u, v) = ∫₀ᵛ exp(−u tan ξ) dξ (Eq. 6). u ≥ 0 (dimensionless), v ∈ [0, π/2] (radians).
  double F(double u, double v) const;

  /// G0(T_sp, θs) (Eq. 10), T_sp ≥ 0 optical, θs ∈ [0, π] radians. Positive for all θs.
  double G0(double T_sp, double theta_s) const;
  /// The same with cos θs ∈ [−1, 1] (what a renderer has: dot(normal, to_light)); the
  /// table's angle axis is a function of cos θs, so this skips the cos of G0().
  double G0_cos(double T_sp, double cos_theta_s) const;

  /// e^{T_sp}·G0(T_sp, θs): the same without the extinction factor, which underflows for
  /// T_sp > ~745 (combine it with other exponents yourself). ~ (2π cos⁺θs ln T + b(θs))/T
  /// for large T (docs/sun05.md, "Asymptotic forms").
  double G0_scaled_cos(double T_sp, double cos_theta_s) const;

  /// Gn(T_sp, θr) for the Phong exponent n ∈ [1, 1000] (G1 = G0), θr ∈ [0, π] radians.
  /// Throws InputError for n outside [1, 1000] or NaN n.
  double Gn(double n, double T_sp, double theta_r) const;
  /// The same with cos θr, and e^{T_sp}·Gn (see G0_scaled_cos).
  double Gn_cos(double n, double T_sp, double cos_theta_r) const;
  double Gn_scaled_cos(double n, double T_sp, double cos_theta_r) const;

  /// Single-scattered airlight L_a along a view ray (Eq. 5), in the units of β²·I0:
  /// β (1/world unit), I0 (intensity), T_sv, T_vp ≥ 0 optical, γ ∈ [0, π] radians.
  double airlight(double beta, double I0, double T_sv, double T_vp, double gamma) const;

  /// Diffuse surface radiance (Eq. 9) at a point at world distance D_sp from the light, with
  /// optical distance T_sp to it: k_d is the diffuse coefficient, cos θs = dot(n, to_light).
  SurfaceRadiance surface_radiance(double I0, double k_d, double beta, double T_sp,
                                   double D_sp, double cos_theta_s) const;
  /// Sun's specular term with Phong exponent n: cos θr = dot(mirror(view), to_light).
  SurfaceRadiance specular_radiance(double I0, double k_s, double n, double beta, double T_sp,
                                    double D_sp, double cos_theta_r) const;
  /// The T_sp-only part of surface_radiance, for many angles at one T_sp (see SurfaceRow).
  SurfaceRow surface_row(double T_sp) const;

  /// The tables in use (null in exact mode), for diagnostics.
  const Tables* tables() const { return tables_.get(); }

 private:
  struct SpecularEntry {
    double n;
    std::shared_ptr<const SurfaceTable> table;
  };
  Mode mode_;
  std::shared_ptr<const Tables> tables_;
  std::vector<SpecularEntry> specular_;
  const SurfaceTable* specular_table(double n) const;
};

// ---- the exact mode as free functions (adaptive quadrature, relative error ≤ 1e-7) --------
double F_exact(double u, double v);
double G0_exact(double T_sp, double theta_s);
double Gn_exact(double n, double T_sp, double theta_r);
double airlight_exact(double beta, double I0, double T_sv, double T_vp, double gamma);
/// e^{T}·Gn(T, θ) by quadrature (n = 1 gives G0), with cos θ; finite for any T ≥ 0.
double Gn_scaled_exact(double n, double T_sp, double cos_theta);

/// Seconds the process spent getting its default tables: loading them from the cache, or
/// building them on a miss (on first call it gets them).
double default_table_build_seconds();

// ---- the table cache (docs/sun05.md, "Table cache") -------------------------------------
// Table mode's tables (each resolution, and each Gn exponent) are built once per machine and
// stored in table_cache_dir(); every later process loads them (milliseconds instead of
// seconds). Files are versioned by the Sun05 sources and compiler, checksummed, spot-checked
// against the quadrature and written by rename, so concurrent processes never see a partial,
// corrupt or stale table: such a file is rebuilt and replaced.

/// $SHAFT_CACHE_DIR/sun05 (SHAFT_CACHE_DIR empty, "0" or "off": no cache), else
/// $XDG_CACHE_HOME/shaft/sun05, else $HOME/.cache/shaft/sun05, else "" (no cache).
std::string table_cache_dir();

struct TableCacheResult {
  bool loaded = false;   ///< the tables came from the cache file
  bool stored = false;   ///< they were built and written to it
  std::string file;      ///< the cache file of the F/H/G0 tables ("" without a cache)
  std::string rejected;  ///< why an existing file was not used (missing, stale, corrupt, …)
  double seconds = 0;    ///< spent loading or building
  uint64_t digest = 0;   ///< checksum of every table's values (equal for loaded and built)
};
/// How this process got its default tables (on first call it gets them); no digest.
const TableCacheResult& default_table_info();
/// Gets the tables of `res` and the Gn tables of `exponents` through the cache in `dir`
/// (the directory itself; "" = build without a cache). Tests, benchmarks and the farm's
/// warm-up use it; Evaluator does the same through table_cache_dir().
TableCacheResult load_or_build_tables(const std::string& dir, const TableResolution& res = {},
                                      const std::vector<double>& exponents = {});

}  // namespace shaft::sun05
