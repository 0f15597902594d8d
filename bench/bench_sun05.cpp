// Sun05 special functions: cost per evaluation in both modes, table build times, and the
// table mode's maximum relative error against the exact mode for several table sizes.
//
//   bench_sun05            figures on stdout (medians of repeated runs)
//   bench_sun05 --quick    build times and costs only (no error study)
//   bench_sun05 DIR        also writes DIR/sun05_error_{G0,F,airlight}.csv, the error maps
//                          that docs/plot_sun05_error.py turns into docs/img/sun05_error.png
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "shaft/core/hash.h"
#include "shaft/sun05/sun05.h"

namespace {

using shaft::sun05::Evaluator;
using shaft::sun05::Mode;
using shaft::sun05::TableResolution;
using Clock = std::chrono::steady_clock;
constexpr double kPi = 3.14159265358979323846;

double seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Deterministic inputs (a stateless hash of the index, shaft/core/hash.h), spread over the domain
// the renderer uses: T in [0, 20] (√-distributed toward 0), angles over [0, π].
struct Inputs {
  std::vector<double> a, b, c;
};
Inputs make_inputs(size_t n) {
  Inputs in;
  for (size_t i = 0; i < n; ++i) {
    const double r0 = shaft::unit_double(shaft::hash_words(i, 1));
    const double r1 = shaft::unit_double(shaft::hash_words(i, 2));
    const double r2 = shaft::unit_double(shaft::hash_words(i, 3));
    in.a.push_back(20 * r0 * r0);
    in.b.push_back(kPi * r1);
    in.c.push_back(r2);
  }
  return in;
}

/// Median ns per call of `f(i)` over `n` inputs, `reps` repetitions (f inlined: a template).
template <class Fn>
double ns_per_call(size_t n, int reps, const Fn& f) {
  std::vector<double> t;
  volatile double sink = 0;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = Clock::now();
    double s = 0;
    for (size_t i = 0; i < n; ++i) s += f(i);
    t.push_back(seconds(t0) * 1e9 / n);
    sink = sink + s;
  }
  return median(t);
}

struct Grid {
  std::vector<double> T, theta;
};

Grid surface_grid() {
  Grid g;
  g.T.push_back(0);
  for (double lt = -6; lt <= 5.001; lt += 0.2) g.T.push_back(std::pow(10.0, lt));
  for (int j = 0; j <= 60; ++j) g.theta.push_back(kPi * j / 60);
  return g;
}

double rel(double a, double ref) { return ref > 0 ? std::abs(a - ref) / ref : std::abs(a); }

void timings(const Evaluator& tb, const Evaluator& ex) {
  const Inputs in = make_inputs(1 << 20);
  const size_t n = in.a.size();
  std::printf("\n== cost per evaluation (median of 7 runs; table: 2^20 inputs, exact: 300) ==\n");
  std::printf("%-28s %12s %12s\n", "function", "table ns", "exact ns");
  auto row = [&](const char* name, auto f) {
    const double t_tb = ns_per_call(n, 7, [&](size_t i) { return f(tb, i); });
    const double t_ex = ns_per_call(300, 7, [&](size_t i) { return f(ex, i * 3491 % n); });
    std::printf("%-28s %12.1f %12.0f\n", name, t_tb, t_ex);
  };
  const double t_exp = ns_per_call(n, 7, [&](size_t i) { return std::exp(-in.a[i]); });
  std::printf("%-28s %12.1f %12s\n", "baseline: exp(-T) alone", t_exp, "");
  row("F(u, v)", [&](const Evaluator& e, size_t i) { return e.F(5 * in.a[i], 0.5 * in.b[i]); });
  row("G0_cos(T, cos θ)", [&](const Evaluator& e, size_t i) { return e.G0_cos(in.a[i], 2 * in.c[i] - 1); });
  row("G0_scaled_cos(T, cos θ)", [&](const Evaluator& e, size_t i) { return e.G0_scaled_cos(in.a[i], 2 * in.c[i] - 1); });
  row("G0(T, θ)", [&](const Evaluator& e, size_t i) { return e.G0(in.a[i], in.b[i]); });
  row("Gn_cos(8, T, cos θ)", [&](const Evaluator& e, size_t i) { return e.Gn_cos(8, in.a[i], 2 * in.c[i] - 1); });
  row("airlight(β, I0, T, T_vp, γ)",
      [&](const Evaluator& e, size_t i) { return e.airlight(0.5, 1, in.a[i], 3 * in.c[i] * in.a[i], in.b[i]); });
  row("surface_radiance(...)",
      [&](const Evaluator& e, size_t i) { return e.surface_radiance(1, 1, 0.3, in.a[i], 3, 2 * in.c[i] - 1).total(); });
}

struct ExactMaps {
  Grid g;
  std::vector<double> g0;  // e^T G0 on g (scaled: defined for every T)
};

ExactMaps exact_maps(const Evaluator& ex) {
  ExactMaps m;
  m.g = surface_grid();
  for (double T : m.g.T)
    for (double th : m.g.theta) m.g0.push_back(ex.G0_scaled_cos(T, std::cos(th)));
  return m;
}

double g0_max_error(const Evaluator& tb, const ExactMaps& m, FILE* csv) {
  double worst = 0;
  size_t k = 0;
  if (csv) std::fprintf(csv, "T,theta,exact,table,rel_err\n");
  for (double T : m.g.T) {
    for (double th : m.g.theta) {
      const double ref = m.g0[k++], v = tb.G0_scaled_cos(T, std::cos(th));
      worst = std::max(worst, rel(v, ref));
      if (csv) std::fprintf(csv, "%.9g,%.9g,%.12g,%.12g,%.4g\n", T, th, ref, v, rel(v, ref));
    }
  }
  return worst;
}

double F_max_error(const Evaluator& tb, const Evaluator& ex, FILE* csv) {
  double worst = 0;
  if (csv) std::fprintf(csv, "u,v,exact,table,rel_err\n");
  for (double lu = -6; lu <= 6.001; lu += 0.1) {
    for (int j = 0; j <= 60; ++j) {
      const double u = std::pow(10.0, lu), v = 0.5 * kPi * std::max(j, 1) / 60.0 * (j == 0 ? 1e-3 : 1);
      const double ref = ex.F(u, v), t = tb.F(u, v);
      worst = std::max(worst, rel(t, ref));
      if (csv) std::fprintf(csv, "%.9g,%.9g,%.12g,%.12g,%.4g\n", u, v, ref, t, rel(t, ref));
    }
  }
  return worst;
}

double airlight_max_error(const Evaluator& tb, const Evaluator& ex, FILE* csv) {
  double worst = 0;
  if (csv) std::fprintf(csv, "T_sv,gamma,T_vp,exact,table,rel_err\n");
  for (double lt = -6; lt <= 1.71; lt += 0.1) {
    for (int j = 0; j <= 60; ++j) {
      const double T = std::pow(10.0, lt);
      const double g = std::clamp(kPi * j / 60, 1e-4, kPi - 1e-4);
      for (double f : {0.5, 2.0}) {
        const double ref = ex.airlight(1, 1, T, f * T, g), t = tb.airlight(1, 1, T, f * T, g);
        if (!(ref > 1e-300)) continue;
        worst = std::max(worst, rel(t, ref));
        if (csv) std::fprintf(csv, "%.9g,%.9g,%.9g,%.12g,%.12g,%.4g\n", T, g, f * T, ref, t, rel(t, ref));
      }
    }
  }
  return worst;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string arg = argc > 1 ? argv[1] : "";
  const bool quick = arg == "--quick";
  const std::string dir = quick ? "" : arg;
  std::printf("shaft bench_sun05: Sun et al. 2005 special functions\n");

  auto t0 = Clock::now();
  const Evaluator tb(Mode::table);
  std::printf("\n== table build (default resolution, TBB) ==\n");
  std::printf("F, H, corner ρ and G0 tables: %.3f s (first use in a process)\n", seconds(t0));
  t0 = Clock::now();
  const Evaluator tb8(Mode::table, {8.0});
  std::printf("one Gn table (n = 8):        %.3f s (once per exponent)\n", seconds(t0));
  const Evaluator ex(Mode::exact);

  timings(tb8, ex);
  if (quick) return 0;

  std::printf("\n== table-mode max relative error against exact mode ==\n");
  t0 = Clock::now();
  const ExactMaps maps = exact_maps(ex);
  std::printf("(exact G0 on %zu T × %zu θ points, T ∈ {0} ∪ [1e-6, 1e5]: %.1f s)\n", maps.g.T.size(),
              maps.g.theta.size(), seconds(t0));
  std::printf("%-34s %10s %12s %12s %12s\n", "resolution (H u×v, surface T×θ)", "build s", "G0 max", "F max",
              "airlight max");
  const std::vector<TableResolution> sizes = {{96, 96, 65, 65}, {192, 192, 129, 129}, {384, 384, 256, 257}, {384, 384, 512, 257}, {768, 768, 1024, 513}};
  for (const TableResolution& r : sizes) {
    // Built without the cache (what a first process pays); the Evaluator then goes through it.
    const double build = shaft::sun05::load_or_build_tables("", r).seconds;
    const Evaluator e(r);
    const bool is_default = r == TableResolution{};
    FILE* f_g0 = nullptr;
    FILE* f_F = nullptr;
    FILE* f_la = nullptr;
    if (is_default && !dir.empty()) {
      f_g0 = std::fopen((dir + "/sun05_error_G0.csv").c_str(), "w");
      f_F = std::fopen((dir + "/sun05_error_F.csv").c_str(), "w");
      f_la = std::fopen((dir + "/sun05_error_airlight.csv").c_str(), "w");
      if (!f_g0 || !f_F || !f_la) {
        std::fprintf(stderr, "bench_sun05: cannot write CSV files into '%s'\n", dir.c_str());
        return 1;
      }
    }
    const double eg = g0_max_error(e, maps, f_g0);
    const double ef = F_max_error(e, ex, f_F);
    const double ea = airlight_max_error(e, ex, f_la);
    for (FILE* f : {f_g0, f_F, f_la})
      if (f) std::fclose(f);
    char label[64];
    std::snprintf(label, sizeof label, "%d×%d, %d×%d%s", r.airlight_u, r.airlight_v, r.surface_t, r.surface_angle,
                  is_default ? " (default)" : "");
    std::printf("%-34s %10.2f %12.2e %12.2e %12.2e\n", label, build, eg, ef, ea);
  }
  std::printf("(build s: a build without the table cache, what the first process on a machine pays)\n");
  if (!dir.empty()) std::printf("\nerror maps written to %s/sun05_error_{G0,F,airlight}.csv\n", dir.c_str());
  return 0;
}
