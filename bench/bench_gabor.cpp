// Cost of one Gabor-noise lookup and one Gabor direction: ns per call, median of repeats.
// Times are this thread's CPU time, so other jobs sharing the cores inflate them less.
// Usage: bench_gabor [calls per repeat, default 200000]
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "shaft/bake/directions.h"
#include "shaft/bake/gabor.h"
#include "shaft/core/hash.h"

namespace {

constexpr int kRepeats = 7;

double thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

// Points spread over a 40³ box, from the hash (the same on every run).
std::vector<double> make_points(size_t n) {
  std::vector<double> p(3 * n);
  for (size_t i = 0; i < 3 * n; ++i) p[i] = 40.0 * shaft::unit_double(shaft::hash_words(0xBE7C4ull, i)) - 20.0;
  return p;
}

// A bake's order: a lattice of spacing 0.05 world units (about 20 voxels per default cell),
// z fastest, so consecutive lookups mostly share their home cell.
std::vector<double> make_bake_points(size_t n) {
  size_t side = 1;
  while (side * side * side < n) ++side;
  std::vector<double> p;
  p.reserve(3 * side * side * side);
  for (size_t i = 0; i < side; ++i)
    for (size_t j = 0; j < side; ++j)
      for (size_t k = 0; k < side; ++k) {
        p.push_back(0.05 * double(i) - 1.3);
        p.push_back(0.05 * double(j) + 0.7);
        p.push_back(0.05 * double(k) - 0.2);
      }
  return p;
}

template <class F>
double median_ns_per_call(const std::vector<double>& p, F&& f, double* sink) {
  const size_t n = p.size() / 3;
  std::vector<double> ns;
  for (int r = 0; r < kRepeats; ++r) {
    const double t0 = thread_cpu_ns();
    double acc = 0.0;
    for (size_t i = 0; i < n; ++i) acc += f(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
    const double t1 = thread_cpu_ns();
    *sink += acc;
    ns.push_back((t1 - t0) / double(n));
  }
  std::sort(ns.begin(), ns.end());
  return ns[kRepeats / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const size_t n = argc > 1 ? size_t(std::strtoull(argv[1], nullptr, 10)) : 200000;
  const std::vector<double> p = make_points(n);
  const std::vector<double> bake = make_bake_points(n);
  double sink = 0.0;
  std::printf("Gabor noise, %zu calls x %d repeats, median CPU ns per call (single thread)\n", n, kRepeats);
  std::printf("  %-28s %12s %12s\n", "", "random", "bake order");
  double base = 0.0;
  for (double m : {4.0, 16.0, 64.0}) {
    for (bool iso : {true, false}) {
      shaft::GaborParams gp;
      gp.impulses_per_cell = m;
      gp.isotropic = iso;
      const shaft::GaborNoise noise(gp);
      const auto f = [&](double x, double y, double z) { return noise.evaluate(x, y, z); };
      const double t = median_ns_per_call(p, f, &sink);
      const double tb = median_ns_per_call(bake, f, &sink);
      if (m == 16.0 && iso) base = t;
      std::printf("  impulses/cell %5.1f %-11s %9.1f ns %9.1f ns\n", m, iso ? "isotropic" : "anisotropic", t, tb);
    }
  }
  const shaft::GaborDirections dirs{shaft::GaborParams{}};
  const double td = median_ns_per_call(
      p, [&](double x, double y, double z) { return dirs.at(x, y, z, 0, 0, 0)[0]; }, &sink);
  std::printf("  GaborDirections::at (3 noises, default params)  %8.1f ns  (%.2f x evaluate)\n", td, td / base);
  const double tu = median_ns_per_call(
      p, [&](double x, double, double) { return shaft::direction_uniform(int32_t(x * 1000), 1, 2, 0)[0]; }, &sink);
  std::printf("  direction_uniform                               %8.1f ns\n", tu);
  std::printf("(checksum %g)\n", sink);
  return 0;
}
