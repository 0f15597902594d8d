// Long runs (issue 17): 200 small frames rendered in one process, each as shaft-render does
// it (scene, grids and geometry loaded, rendered, written as EXR and PNG), must not grow in
// memory or file descriptors. shaft-render has no frame sequences yet, so the loop runs in
// process here; the baked sequence (shaft-bake --frames) is faults.sh's `longrun` case.
#include <gtest/gtest.h>

#include <dirent.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "render_fixtures.h"
#include "shaft/io/image_io.h"

namespace {

using namespace shaft_test;

int open_fds() {
  int n = 0;
  if (DIR* d = opendir("/proc/self/fd")) {
    while (const dirent* e = readdir(d)) n += e->d_name[0] != '.';
    closedir(d);
  }
  return n - 1;  // the directory stream itself
}

double status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string k;
  double v = 0;
  std::string rest;
  while (in >> k) {
    if (k == key) {
      in >> v;
      return v;
    }
    std::getline(in, rest);
  }
  return 0;
}

TEST(LongRun, TwoHundredRendersInOneProcessKeepMemoryAndDescriptorsFlat) {
  const std::string dir = test_dir();
  GridSpec g;
  g.hi = openvdb::Coord(15);
  write_grid(dir + "/dust.vdb", g);
  shaft::Json doc = {
      {"version", 1},
      {"camera", {{"from", {0.8, -3.0, 0.8}}, {"to", {0.8, 0.8, 0.8}}, {"fov", 40}, {"resolution", {32, 24}}}},
      {"lights", shaft::Json::array({{{"type", "spot"}, {"position", {0.8, 0.8, 4.0}}, {"direction", {0, 0, -1}},
                                      {"cone_angle", 20}, {"intensity", 10}}})},
      {"geometry", shaft::Json::array({{{"type", "quad"}, {"corner", {-2, -2, 0}}, {"u", {5, 0, 0}}, {"v", {0, 5, 0}}}})},
      {"volume", {{"path", "dust.vdb"}}},
      {"render", {{"preset", "draft"}}}};
  const int frames = 200, settle = 20;
  double rss_settled = 0, hwm_settled = 0;
  int fds_settled = 0;
  for (int f = 0; f < frames; ++f) {
    doc["render"]["seed"] = f;
    const shaft::Frame frame = render_doc(doc, dir);
    ASSERT_TRUE(all_finite(frame)) << "frame " << f;
    char name[64];
    std::snprintf(name, sizeof name, "/frame.%04d", f % 10);  // 10 names, rewritten: no disk growth
    shaft::write_exr(dir + name + ".exr", frame, {{"frame", std::to_string(f)}});
    shaft::write_png_preview(dir + name + ".png", frame, 0.0);
    if (f + 1 == settle) {
      rss_settled = status_kib("VmRSS:");
      hwm_settled = status_kib("VmHWM:");
      fds_settled = open_fds();
    }
  }
  const double rss = status_kib("VmRSS:"), hwm = status_kib("VmHWM:");
  const int fds = open_fds();
  std::printf("long run: %d renders; after %d: RSS %.0f KiB, peak %.0f KiB, %d fds; after %d: RSS %.0f KiB, peak "
              "%.0f KiB, %d fds\n",
              frames, settle, rss_settled, hwm_settled, fds_settled, frames, rss, hwm, fds);
  EXPECT_EQ(fds, fds_settled) << "file descriptors grew";
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "memory figures are ASan's quarantine under the sanitizer build";
#else
  // A leak of one frame buffer per frame (32 × 24 × 48 bytes = 36 KiB) would add 6.5 MiB.
  EXPECT_LT(hwm, hwm_settled * 1.03 + 1024) << "peak RSS grew";
  EXPECT_LT(rss, rss_settled * 1.03 + 1024) << "RSS grew";
#endif
}

}  // namespace
