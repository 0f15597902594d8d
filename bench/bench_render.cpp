// Render benchmark: one scene at several resolutions and steps, for 1 and 2 threads,
// printing the median of several runs: time, march steps per second, cost per step.
//
//   bench_render [SCENE.json] [--runs N]
// Without SCENE.json it renders grids/default_scene.json when its default_dust.vdb has been
// baked, else the same room around a synthetic 200×150×130-voxel white-noise dust box.
#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include "shaft/bake/lognormal.h"
#include "shaft/core/hash.h"
#include "shaft/core/progress.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/render.h"
#include "shaft/render/scene.h"
#include "shaft/sun05/sun05.h"

namespace fs = std::filesystem;

namespace {

// The default recipe's grid (box [−2, 2]×[−1.5, 1.5]×[0, 2.6], voxel 0.02, white driver,
// μ = σ = 0.5) built in memory, so that the bench runs without shaft-bake.
void write_synthetic(const std::string& path) {
  openvdb::initialize();
  auto xf = openvdb::math::Transform::createLinearTransform(0.02);
  auto d = openvdb::FloatGrid::create(0.f);
  d->setName("density");
  d->setGridClass(openvdb::GRID_FOG_VOLUME);
  d->setTransform(xf);
  auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
  v->setName("direction");
  v->setTransform(xf);
  auto da = d->getAccessor();
  auto va = v->getAccessor();
  for (int x = -100; x <= 100; ++x)
    for (int y = -75; y <= 75; ++y)
      for (int z = 0; z <= 130; ++z) {
        const uint64_t h = shaft::cell_hash(shaft::pack_coord(x, y, z), shaft::Channel::kDensityWhite, 0);
        da.setValue({x, y, z}, float(shaft::lognormal_cdf(10.0 * shaft::unit_double(h), 0.5, 0.5)));
        const uint64_t g = shaft::cell_hash(shaft::pack_coord(x, y, z), shaft::Channel::kDirection, 0);
        const double zc = 2 * shaft::unit_double(g) - 1, phi = 6.283185307179586 * shaft::unit_double(shaft::mix64(g));
        const double r = std::sqrt(1 - zc * zc);
        va.setValue({x, y, z}, openvdb::Vec3s(float(r * std::cos(phi)), float(r * std::sin(phi)), float(zc)));
      }
  openvdb::io::File(path).write({d, v});
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_path;
  int runs = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) runs = std::max(1, std::atoi(argv[++i]));
    else scene_path = a;
  }
  std::vector<std::string> overrides;
  if (scene_path.empty()) {
    scene_path = (fs::path(__FILE__).parent_path().parent_path() / "grids" / "default_scene.json").string();
    const fs::path vdb = fs::path(scene_path).parent_path() / "default_dust.vdb";
    if (!fs::exists(vdb)) {
      const std::string tmp = (fs::temp_directory_path() / "shaft_bench_dust.vdb").string();
      if (!fs::exists(tmp)) {
        std::printf("baking a synthetic dust grid to %s ...\n", tmp.c_str());
        write_synthetic(tmp);
      }
      overrides.push_back("volume.path=\"" + tmp + "\"");
    }
  }
  // Build the process-wide Sun05 tables once, outside the timings.
  shaft::sun05::Evaluator(shaft::sun05::Mode::table).G0(0.1, 0.5);
  std::printf("scene %s, median of %d runs (setup incl. shadow maps excluded from per-step cost)\n",
              scene_path.c_str(), runs);
  std::printf("%-10s %-6s %-7s %8s %10s %12s %10s %9s\n", "resolution", "step", "threads", "time s", "steps M",
              "M steps/s", "ns/step", "speedup");
  struct Config {
    int w, h;
    double step;
  };
  const Config configs[] = {{320, 180, 1.0}, {640, 360, 1.0}, {640, 360, 0.5}, {1280, 720, 1.0}};
  for (const Config& c : configs) {
    double t1 = 0;
    for (int threads : {1, 2}) {
      shaft::SceneOptions so;
      so.overrides = overrides;
      so.overrides.push_back("camera.resolution=[" + std::to_string(c.w) + "," + std::to_string(c.h) + "]");
      so.overrides.push_back("render.step=" + std::to_string(c.step));
      const shaft::Scene scene = shaft::load_scene(scene_path, so);
      const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
      const shaft::Geometry geometry(scene.geometry);
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
      std::vector<double> times, march;
      uint64_t steps = 0;
      for (int r = 0; r < runs; ++r) {
        const shaft::Frame f = shaft::render(scene, medium, geometry, shaft::null_progress());
        times.push_back(f.stats.seconds);
        march.push_back(f.stats.seconds - f.stats.setup_seconds);
        steps = f.stats.steps;
      }
      const double t = median(times), tm = median(march);
      if (threads == 1) t1 = t;
      std::printf("%4dx%-5d %-6.2f %-7d %8.3f %10.2f %12.2f %10.1f %9.2f\n", c.w, c.h, c.step, threads, t,
                  steps * 1e-6, steps / tm * 1e-6, tm / double(steps) * 1e9 * threads, t1 / t);
    }
  }
  std::printf("ns/step is thread-seconds per step: equal across thread counts when scaling is perfect.\n");
  return 0;
}
