// Render benchmark: one scene at several resolutions and steps, for 1 and 2 threads,
// printing the median of several runs: time, march steps per second, cost per step.
//
//   bench_render [SCENE.json] [--runs N] [--lookups-only]
// Without SCENE.json it renders grids/default_scene.json when its default_dust.vdb has been
// baked, else the same room around a synthetic 200×150×130-voxel white-noise dust box.
#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <tbb/global_control.h>
// NanoVDB (Debian libnanovdb-dev, header-only) as a read-only density tree, where it is
// installed: its trilinear lookup is timed beside OpenVDB's and shaft's.
#if __has_include(<nanovdb/util/OpenToNanoVDB.h>)
#define SHAFT_BENCH_NANOVDB 1
#include <nanovdb/NanoVDB.h>
#include <nanovdb/util/OpenToNanoVDB.h>
#include <nanovdb/util/SampleFromVoxels.h>
#endif

#include "shaft/bake/lognormal.h"
#include "shaft/core/hash.h"
#include "shaft/core/math.h"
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

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Per-lookup cost of the density along the scene's own camera rays (coherent, one per pixel,
// lattice points 1 voxel apart inside the medium's spans), one thread, three ways over the
// same points: OpenVDB's bare BoxSampler on a ValueAccessor; the previous shaft lookup (the
// nearest voxel's active state probed, then BoxSampler); and shaft's Sampler::density. The
// sums must agree (the same field), which also keeps the loops from being optimised away.
// Returns the number of lattice points read (0 when skipped).
double bench_sampling(const shaft::Scene& scene, const shaft::Medium& medium, int runs) {
  if (scene.volume.scale != 1.0 || glm::length(scene.volume.translate) != 0.0) {
    std::printf("(sampling bench skipped: the scene moves its volume)\n");
    return 0;
  }
  openvdb::io::File file(scene.volume.path);
  file.open();
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid(scene.volume.density_grid));
  file.close();
  const shaft::Camera& c = scene.camera;
  const glm::dvec3 fwd = glm::normalize(c.to - c.from), right = glm::normalize(glm::cross(fwd, c.up)),
                   up = glm::cross(right, fwd);
  const double tan_half = std::tan(c.fov_deg * shaft::kPi / 360.0), aspect = double(c.width) / c.height;
  const double vs = medium.info().voxel_size;
  auto sampler = medium.make_sampler();
  struct Seg {
    glm::dvec3 o, d;
    double t0, t1;
  };
  std::vector<Seg> segs;
  std::vector<shaft::Span> spans;
  uint64_t points = 0;
  for (int y = 0; y < c.height; ++y)
    for (int x = 0; x < c.width; ++x) {
      const double u = (2.0 * (x + 0.5) / c.width - 1.0) * tan_half * aspect, v = (1.0 - 2.0 * (y + 0.5) / c.height) * tan_half;
      const glm::dvec3 d = glm::normalize(fwd + u * right + v * up);
      sampler->spans(c.from, d, 0, 1e3, spans);
      for (const auto& sp : spans) {
        segs.push_back({c.from, d, sp.t0, sp.t1});
        points += uint64_t(std::ceil(sp.t1 / vs - 0.5) - std::ceil(sp.t0 / vs - 0.5));
      }
    }
  auto each = [&](auto&& fn) {
    double sum = 0;
    for (const Seg& g : segs)
      for (double k = std::ceil(g.t0 / vs - 0.5); k < std::ceil(g.t1 / vs - 0.5); k += 1.0) sum += fn(g.o + (k + 0.5) * vs * g.d);
    return sum;
  };
  const openvdb::math::Transform& xf = grid->transform();
  std::vector<double> t_bare, t_before, t_now;
  double s_bare = 0, s_before = 0, s_now = 0;
  // Each timed pass follows an untimed pass of the same lookup over the same points, so
  // that each starts with its own grid in the caches (the medium's grid and this bench's
  // copy are two allocations; delayed loading also reads leaf buffers on first touch).
  auto acc = grid->getConstAccessor();
  auto bare = [&](const glm::dvec3& p) {
    return double(openvdb::tools::BoxSampler::sample(acc, xf.worldToIndex(openvdb::Vec3d(p.x, p.y, p.z))));
  };
  auto before = [&](const glm::dvec3& p) {
    const openvdb::Vec3d xi = xf.worldToIndex(openvdb::Vec3d(p.x, p.y, p.z));
    float v = 0;
    const openvdb::Coord n(int(std::floor(xi[0] + 0.5)), int(std::floor(xi[1] + 0.5)), int(std::floor(xi[2] + 0.5)));
    if (!acc.probeValue(n, v)) return 0.0;
    return double(openvdb::tools::BoxSampler::sample(acc, xi));
  };
  auto now = [&](const glm::dvec3& p) {
    bool active = false;
    return double(sampler->density(p, true, active));
  };
#ifdef SHAFT_BENCH_NANOVDB
  const auto nano_handle = nanovdb::openToNanoVDB(*grid);
  const nanovdb::NanoGrid<float>* nano = nano_handle.grid<float>();
  auto nano_acc = nano->getAccessor();
  auto nano_trilinear = nanovdb::createSampler<1>(nano_acc);
  auto nanovdb_lookup = [&](const glm::dvec3& p) {
    return double(nano_trilinear(nano->worldToIndexF(nanovdb::Vec3f(float(p.x), float(p.y), float(p.z)))));
  };
  std::vector<double> t_nano;
  double s_nano = 0;
#endif
  for (int r = 0; r < runs; ++r) {
#ifdef SHAFT_BENCH_NANOVDB
    each(nanovdb_lookup);
    auto tn = Clock::now();
    s_nano = each(nanovdb_lookup);
    t_nano.push_back(since(tn));
#endif
    each(bare);
    auto t0 = Clock::now();
    s_bare = each(bare);
    t_bare.push_back(since(t0));
    each(before);
    t0 = Clock::now();
    s_before = each(before);
    t_before.push_back(since(t0));
    each(now);
    t0 = Clock::now();
    s_now = each(now);
    t_now.push_back(since(t0));
  }
  const double n = double(points);
  std::printf("\n== density lookups along the camera rays (%.1f M points, 1 voxel apart, 1 thread, median of %d) ==\n",
              n * 1e-6, runs);
  std::printf("%-52s %8s %14s\n", "lookup", "ns", "sum");
  std::printf("%-52s %8.1f %14.6g\n", "OpenVDB BoxSampler on a ValueAccessor (bare)", median(t_bare) / n * 1e9, s_bare);
  std::printf("%-52s %8.1f %14.6g\n", "shaft before: probe nearest + BoxSampler", median(t_before) / n * 1e9, s_before);
  std::printf("%-52s %8.1f %14.6g\n", "shaft now: Sampler::density (leaf-local stencil)", median(t_now) / n * 1e9, s_now);
#ifdef SHAFT_BENCH_NANOVDB
  std::printf("%-52s %8.1f %14.6g\n", "NanoVDB TrilinearSampler (float index point)", median(t_nano) / n * 1e9, s_nano);
  std::printf("NanoVDB / shaft now: %.2fx the time\n", median(t_nano) / median(t_now));
#else
  std::printf("(NanoVDB's lookup not timed: libnanovdb-dev is not installed)\n");
#endif
  std::printf("speed-up of the lookup, before/now: %.2fx\n", median(t_before) / median(t_now));
  return n;
}

// The cost follows the lit, active voxels, not the bounding box: the same dust plus one
// active voxel far off in a corner (the bounding box grows ~27× in volume) renders in about
// the same time with the same number of march steps.
void bench_bounding_box(const shaft::Scene& base, const std::vector<std::string>& overrides, const std::string& scene_path,
                        int runs) {
  openvdb::io::File file(base.volume.path);
  file.open();
  auto grids = file.getGrids();
  file.close();
  auto d = openvdb::gridPtrCast<openvdb::FloatGrid>((*grids)[0]);
  for (auto& g : *grids)
    if (g->getName() == base.volume.density_grid) d = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
  const openvdb::CoordBBox box = d->evalActiveVoxelBoundingBox();
  const openvdb::Coord far = box.max() + box.dim() + box.dim();
  d->tree().setValueOn(far, 0.5f);
  const std::string path = (fs::temp_directory_path() / "shaft_bench_far_voxel.vdb").string();
  openvdb::io::File(path).write(*grids);
  std::printf("\n== cost vs bounding box (640x360, preview, 2 threads, median of %d) ==\n", runs);
  std::printf("%-44s %14s %9s %10s\n", "volume", "bbox voxels M", "time s", "steps M");
  for (int k = 0; k < 2; ++k) {
    shaft::SceneOptions so;
    so.overrides = overrides;
    if (k == 1) so.overrides.push_back("volume.path=\"" + path + "\"");
    const shaft::Scene scene = shaft::load_scene(scene_path, so);
    const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
    const shaft::Geometry geometry(scene.geometry);
    const auto& mi = medium.info();
    const double bbox = (mi.world_max.x - mi.world_min.x) * (mi.world_max.y - mi.world_min.y) *
                        (mi.world_max.z - mi.world_min.z) / std::pow(mi.voxel_size, 3);
    std::vector<double> times;
    uint64_t steps = 0;
    for (int r = 0; r < runs; ++r) {
      const shaft::Frame f = shaft::render(scene, medium, geometry, shaft::null_progress());
      times.push_back(f.stats.seconds);
      steps = f.stats.steps;
    }
    std::printf("%-44s %14.1f %9.3f %10.2f\n", k == 0 ? "the scene's dust" : "the same + 1 active voxel far away",
                bbox * 1e-6, median(times), steps * 1e-6);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_path;
  int runs = 3;
  bool lookups_only = false;  // only the lookup and bounding-box sections
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) runs = std::max(1, std::atoi(argv[++i]));
    else if (a == "--lookups-only") lookups_only = true;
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
  double step_ns_640 = 0, march_s_640 = 0;
  for (const Config& c : configs) {
    if (lookups_only && !(c.w == 640 && c.step == 1.0)) continue;
    double t1 = 0;
    for (int threads : {1, 2}) {
      if (lookups_only && threads == 2) continue;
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
      if (threads == 1 && c.w == 640 && c.step == 1.0) {
        step_ns_640 = tm / double(steps) * 1e9;
        march_s_640 = tm;
      }
      std::printf("%4dx%-5d %-6.2f %-7d %8.3f %10.2f %12.2f %10.1f %9.2f\n", c.w, c.h, c.step, threads, t,
                  steps * 1e-6, steps / tm * 1e-6, tm / double(steps) * 1e9 * threads, t1 / t);
    }
  }
  std::printf("ns/step is thread-seconds per step: equal across thread counts when scaling is perfect.\n");
  {
    shaft::SceneOptions so;
    so.overrides = overrides;
    const shaft::Scene scene = shaft::load_scene(scene_path, so);
    const shaft::Medium medium(scene.volume, shaft::needs_direction(scene.model));
    const double points = bench_sampling(scene, medium, runs);
    bench_bounding_box(scene, overrides, scene_path, runs);
    // steps counts the samples evaluated (dark ones are skipped before their lookup), so the
    // comparable figure is the march time over the lattice points the bare lookups read.
    std::printf("shaft march per evaluated step (640x360, step 1, 1 thread, everything per step): %.1f ns\n",
                step_ns_640);
    if (points > 0)
      std::printf("shaft march per lattice point of the same rays (march time / the %.1f M points above): %.1f ns\n",
                  points * 1e-6, march_s_640 / points * 1e9);
  }
  return 0;
}
