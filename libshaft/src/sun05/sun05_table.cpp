// Sun05 tables: built once per process (or per Phong exponent), in parallel, from the
// singularity-free quadrature forms of sun05_quad.cpp (docs/sun05.md, "Table design").
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>

#include "shaft/core/error.h"
#include "sun05_table.h"

namespace shaft::sun05 {

using namespace detail;

namespace {

constexpr int kRowNodes = 1024;   // γ = π s⁴ nodes of each H row (Catmull–Rom in s)
constexpr int kPieceOrder = 12;   // Gauss–Legendre nodes per γ piece
constexpr int kLobeOrder = 24;    // Gauss–Legendre nodes per φ piece of C_n
constexpr double kBuildRel = 1e-9; // quadrature tolerance of table entries (stored as float)

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// h(γ) = H(T sin γ, (π − γ)/2) from a row sampled at γ_k = π (k/(M−1))⁴, Catmull–Rom in s.
double row_interp(const std::vector<double>& row, double gamma) {
  const int m = int(row.size());
  const double fs = std::sqrt(std::sqrt(std::max(0.0, gamma) / kPi)) * (m - 1);
  const int k = std::min(std::max(int(fs), 0), m - 2);
  const double t = fs - k;
  const double p1 = row[k], p2 = row[k + 1];
  const double p0 = k > 0 ? row[k - 1] : 2 * p1 - p2;
  const double p3 = k + 2 < m ? row[k + 2] : 2 * p2 - p1;
  return p1 + 0.5 * t * (p2 - p0 + t * (2 * p0 - 5 * p1 + 4 * p2 - p3 + t * (3 * (p1 - p2) + p3 - p0)));
}

struct Node {
  double gamma, weight;  // weight includes C_n(γ, μ) and the piece's Jacobian
};

/// Quadrature nodes in γ for one angle column: pieces between the break points, a
/// smoothstep map γ = a + L(3σ² − 2σ³) on pieces that end at a kink of C_n (there C_n
/// behaves like |γ − γ_k|^{3/2}, which the map turns into a smooth function of σ).
std::vector<Node> column_nodes(double n, double mu) {
  const std::vector<double> pts = gamma_breaks(n, mu);
  const double theta = std::acos(std::clamp(mu, -1.0, 1.0));
  const double g1 = std::abs(kHalfPi - theta), g2 = kPi - g1;
  auto is_kink = [&](double g) { return std::abs(g - g1) < 1e-12 || std::abs(g - g2) < 1e-12; };
  const GaussRule& rule = gauss_rule(kPieceOrder);
  std::vector<Node> out;
  for (size_t i = 0; i + 1 < pts.size(); ++i) {
    const double a = pts[i], L = pts[i + 1] - pts[i];
    const bool smooth = is_kink(pts[i]) || is_kink(pts[i + 1]);
    for (int k = 0; k < kPieceOrder; ++k) {
      const double s = 0.5 * (1 + rule.x[k]);
      double g, jac;
      if (smooth) {
        g = a + L * s * s * (3 - 2 * s);
        jac = L * 6 * s * (1 - s);
      } else {
        g = a + L * s;
        jac = L;
      }
      const double c = C_lobe(n, g, mu, kLobeOrder);
      if (c > 0) out.push_back({g, 0.5 * rule.w[k] * jac * c});
    }
  }
  return out;
}

std::shared_ptr<SurfaceTable> build_surface(double n, const Tables& tb) {
  const auto t0 = std::chrono::steady_clock::now();
  auto st = std::make_shared<SurfaceTable>();
  st->n = n;
  st->cos_axis = (n == 1);
  const int nt = int(tb.T_nodes.size()), na = tb.res.surface_angle | 1;  // odd: μ = 0 a node
  st->e.init(nt, na, compress(std::sqrt(kTableTMax)), st->cos_axis ? 2.0 : std::pow(2.0, 0.25));
  std::vector<double> mu(na);
  for (int j = 0; j < na; ++j) {
    const double y = st->e.y_node(j);
    const double z = y - 1;
    mu[j] = st->cos_axis ? std::clamp(z * std::abs(z), -1.0, 1.0) : std::max(-1.0, 1 - y * y * y * y);
    if (st->cos_axis && j == na / 2) mu[j] = 0.0;
  }
  std::vector<std::vector<Node>> cols(na);
  tbb::parallel_for(0, na, [&](int j) { cols[j] = column_nodes(n, mu[j]); });
  // Two rows in double for the asymptote: the last (T_max) and the one nearest T_max/2.
  int i_half = 0;
  for (int i = 0; i < nt; ++i)
    if (std::abs(tb.T_nodes[i] - 0.5 * kTableTMax) < std::abs(tb.T_nodes[i_half] - 0.5 * kTableTMax)) i_half = i;
  std::vector<double> last(na), half(na);
  tbb::parallel_for(0, nt, [&](int i) {
    const std::vector<double>& row = tb.h_rows[i];
    for (int j = 0; j < na; ++j) {
      double sum = 0;
      for (const Node& nd : cols[j]) sum += nd.weight * row_interp(row, nd.gamma);
      st->e.at(i, j) = float((1 + tb.T_nodes[i]) * sum);
      if (i == nt - 1) last[j] = sum;
      if (i == i_half) half[j] = sum;
    }
  });
  // Beyond T_max: e^{T}Gn ≈ (a ln T + b + k/T)/T, a = C_n(0, μ) = 2π max(μ, 0)ⁿ (the light's
  // neighbourhood, cut off at γ ~ 1/T, gives the logarithm); b and k from the two rows.
  st->b.resize(na);
  st->k.resize(na);
  const double T1 = kTableTMax, T2 = tb.T_nodes[i_half];
  for (int j = 0; j < na; ++j) {
    const double a = mu[j] > 0 ? 2 * kPi * std::pow(mu[j], n) : 0.0;
    const double g1 = T1 * last[j] - a * std::log(T1), g2 = T2 * half[j] - a * std::log(T2);
    st->k[j] = (g1 - g2) / (1 / T1 - 1 / T2);
    st->b[j] = g1 - st->k[j] / T1;
  }
  st->build_seconds = seconds_since(t0);
  return st;
}

// H rows h_i(γ) = H(T_i sin γ, (π − γ)/2) on γ = π s⁴ for every T node: the input of
// every surface table (G0 and each Gn), and most of the build's time.
void build_h_rows(Tables& tb) {
  const int nt = int(tb.T_nodes.size());
  tb.h_rows.assign(nt, std::vector<double>(kRowNodes));
  tbb::parallel_for(tbb::blocked_range<int>(0, nt * kRowNodes, 256), [&](const tbb::blocked_range<int>& r) {
    for (int idx = r.begin(); idx != r.end(); ++idx) {
      const int i = idx / kRowNodes, k = idx % kRowNodes;
      const double s = double(k) / (kRowNodes - 1);
      const double g = kPi * s * s * s * s;
      tb.h_rows[i][k] = H_exact(tb.T_nodes[i] * std::sin(g), 0.5 * (kPi - g), kBuildRel);
    }
  });
}

void check_resolution(const TableResolution& r) {
  auto bad = [](int v) { return v < 8 || v > 8192; };
  if (bad(r.airlight_u) || bad(r.airlight_v) || bad(r.surface_t) || bad(r.surface_angle))
    throw InputError("sun05: table resolution must be between 8 and 8192 nodes per axis");
}

}  // namespace


// ---- single entries (shared by the build and the cache's spot check) -------------------

double table_rho_entry(int k) {
  const double w = double(k) / (kRhoNodes - 1);
  if (k == 0 || k == kRhoNodes - 1) return 1.0;
  const double z = (w / (1 - w)) * (w / (1 - w));
  // φ(z) = H(z·η, η)/η as η → 0, here by its own quadrature on x = s/(1 − s)
  auto f = [&](double s) {
    const double r = 1 - s;
    if (!(r > 0)) return 0.0;
    const double x = s / r;
    return std::exp(-z * x) / (r * r * (1 + x) * (1 + x));
  };
  std::vector<double> pts{0.0, 0.5, 1.0};
  for (double c : {0.1, 1.0, 10.0, 100.0}) pts.push_back((c / z) / (1 + c / z));
  return (1 + z) * integrate(f, pts, kBuildRel);
}

namespace {
double table_u(const Tables& tb, int i) {
  const double s = expand(tb.F.x_node(i));
  return i == tb.res.airlight_u - 1 ? kTableUMax : s * s;
}
}  // namespace

float table_F_entry(const Tables& tb, int i, int j) {
  const double u = table_u(tb, i), v = tb.F.y_node(j);
  return j == 0 ? 1.0f : float(F_quad(u, v, kBuildRel) / (v * e1(u * v)));
}

float table_H_entry(const Tables& tb, int i, int j) {
  // R̃ − 1 = 0 in the limits η → 0 (H → η ρ(z)/(1 + z)) and u = 0 (H = η)
  if (j == 0 || i == 0) return 0.0f;
  const double u = table_u(tb, i), eta = tb.H.y_node(j);
  const double se = std::sin(eta);
  return float(H_exact(u, eta, kBuildRel) * (1 / eta + u / (se * se)) / tb.rho_lookup(u / eta) - 1);
}

std::shared_ptr<const SurfaceTable> Tables::gn(double n) const {
  if (n == 1) return g0;
  std::lock_guard<std::mutex> lock(gn_mutex);
  for (const auto& t : gn_cache)
    if (t->n == n) return t;
  const auto t0 = std::chrono::steady_clock::now();
  std::shared_ptr<SurfaceTable> st = load_surface(cache_dir, res, n);
  if (!st) {
    // Tables loaded from the cache come without the H rows: build them on the first Gn miss.
    if (h_rows.empty()) build_h_rows(const_cast<Tables&>(*this));
    st = build_surface(n, *this);
    store_surface(cache_dir, res, *st);
  }
  st->build_seconds = seconds_since(t0);
  gn_cache.push_back(st);
  return gn_cache.back();
}

std::shared_ptr<Tables> build_tables(const TableResolution& res) {
  check_resolution(res);
  const auto t0 = std::chrono::steady_clock::now();
  auto tb = std::make_shared<Tables>();
  tb->res = res;

  // F table: Φ = F / (v·e1(u v)) on (p(u), v).
  tb->F.init(res.airlight_u, res.airlight_v, compress(std::sqrt(kTableUMax)), kHalfPi);
  // Corner function ρ(z) = (1 + z)·φ(z), φ(z) = ∫₀^∞ e^{−zx}/(1 + x)² dx = H at η → 0
  // in units of η; w = √z/(1 + √z) uniform, ρ(0) = ρ(∞) = 1.
  tb->rho.resize(kRhoNodes);
  tbb::parallel_for(0, kRhoNodes, [&](int k) { tb->rho[k] = table_rho_entry(k); });

  // H table: R̃ = H·(1/η + u/sin²η)/ρ(u/η) on (p(u), η).
  tb->H.init(res.airlight_u, res.airlight_v, compress(std::sqrt(kTableUMax)), kHalfPi);
  tbb::parallel_for(0, res.airlight_u, [&](int i) {
    for (int j = 0; j < res.airlight_v; ++j) {
      tb->F.at(i, j) = table_F_entry(*tb, i, j);
      tb->H.at(i, j) = table_H_entry(*tb, i, j);
    }
  });

  // Surface tables: the H rows on the T nodes, shared by G0 and every later Gn table, then
  // one γ quadrature per angle column.
  const int nt = res.surface_t;
  tb->T_nodes.resize(nt);
  const double x_max = compress(std::sqrt(kTableTMax));
  for (int i = 0; i < nt; ++i) {
    const double s = expand(i * x_max / (nt - 1));
    tb->T_nodes[i] = i == nt - 1 ? kTableTMax : s * s;
  }
  build_h_rows(*tb);
  tb->g0 = build_surface(1.0, *tb);
  tb->build_seconds = seconds_since(t0);
  return tb;
}

std::shared_ptr<const Tables> obtain_tables(const TableResolution& res, const std::string& dir, TableCacheResult* info) {
  check_resolution(res);
  const auto t0 = std::chrono::steady_clock::now();
  TableCacheResult r;
  r.file = dir.empty() ? "" : tables_cache_path(dir, res);
  std::shared_ptr<Tables> tb = load_tables(dir, res, r.rejected);
  if (tb) {
    r.loaded = true;
    r.rejected.clear();
  } else {
    tb = build_tables(res);
    r.stored = store_tables(dir, *tb);
  }
  tb->cache_dir = dir;
  tb->build_seconds = r.seconds = seconds_since(t0);
  if (info) *info = r;
  return tb;
}

namespace {
TableCacheResult default_info;
}  // namespace

std::shared_ptr<const Tables> default_tables() {
  static const std::shared_ptr<const Tables> tables = obtain_tables(TableResolution{}, table_cache_dir(), &default_info);
  return tables;
}

const TableCacheResult& default_table_info() {
  default_tables();
  return default_info;
}

std::shared_ptr<const Tables> shared_tables(const TableResolution& res) {
  if (res == TableResolution{}) return default_tables();
  static std::mutex mutex;
  static std::vector<std::shared_ptr<const Tables>> all;
  std::lock_guard<std::mutex> lock(mutex);
  for (const auto& t : all)
    if (t->res == res) return t;
  all.push_back(obtain_tables(res, table_cache_dir()));
  return all.back();
}

double default_table_build_seconds() { return default_tables()->build_seconds; }

TableCacheResult load_or_build_tables(const std::string& dir, const TableResolution& res,
                                      const std::vector<double>& exponents) {
  for (double n : exponents)
    if (!(n >= 1 && n <= 1000)) throw InputError("sun05: Phong exponent n must be in [1, 1000], got " + std::to_string(n));
  TableCacheResult r;
  const auto t0 = std::chrono::steady_clock::now();
  const auto tb = obtain_tables(res, dir, &r);
  std::vector<std::shared_ptr<const SurfaceTable>> gns;
  for (double n : exponents) gns.push_back(tb->gn(n));
  r.seconds = seconds_since(t0);
  r.digest = table_digest(*tb, gns);
  return r;
}

}  // namespace shaft::sun05
