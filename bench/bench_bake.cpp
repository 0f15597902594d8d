// Bake throughput (active voxels per second) for each density model and direction model,
// on 1 and 2 threads, as medians over repeated runs. Usage: bench_bake [repeats]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <tbb/global_control.h>

#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Case {
  const char* name;
  const char* recipe;
};

}  // namespace

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  // A 2 m box at 1 cm: 8 M voxels for the cheap models; Gabor on a coarser grid.
  const Case cases[] = {
      {"density lognormal/white", R"({"domain": {"voxel_size": 0.01}, "direction": {"model": "none"}})"},
      {"density lognormal/white*radial*gradient",
       R"({"domain": {"voxel_size": 0.01}, "direction": {"model": "none"}, "density": {"drivers": [{"type": "white"},
         {"type": "radial", "radius": 1.5}, {"type": "gradient", "falloff": "smooth"}]}})"},
      {"density lognormal/gabor driver",
       R"({"domain": {"voxel_size": 0.04}, "direction": {"model": "none"}, "density": {"drivers": [{"type": "gabor"}]}})"},
      {"density gabor model", R"({"domain": {"voxel_size": 0.04}, "direction": {"model": "none"}, "density": {"model": "gabor"}})"},
      {"white + direction uniform", R"({"domain": {"voxel_size": 0.01}, "direction": {"model": "uniform"}})"},
      {"white + direction fibonacci", R"({"domain": {"voxel_size": 0.01}, "direction": {"model": "fibonacci"}})"},
      {"white + direction gabor", R"({"domain": {"voxel_size": 0.04}, "direction": {"model": "gabor"}})"},
  };
  std::printf("%-42s %8s %12s %14s %14s\n", "case", "threads", "voxels", "median s", "M voxels/s");
  for (const auto& c : cases) {
    const shaft::Recipe r = shaft::parse_recipe(shaft::Json::parse(c.recipe), "bench");
    double per_thread[2] = {0, 0};
    for (int threads : {1, 2}) {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
      std::vector<double> times;
      uint64_t voxels = 0;
      for (int i = 0; i < repeats; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        const shaft::BakedGrids g = shaft::bake(r);
        times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        voxels = g.stats.active_voxels;
      }
      const double m = median(times);
      per_thread[threads - 1] = voxels / m * 1e-6;
      std::printf("%-42s %8d %12llu %14.4f %14.2f\n", c.name, threads, (unsigned long long)voxels, m,
                  voxels / m * 1e-6);
    }
    std::printf("%-42s %8s %12s %14s %13.2fx\n", "", "2 vs 1", "", "", per_thread[1] / per_thread[0]);
  }
  return 0;
}
