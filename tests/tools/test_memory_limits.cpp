// Honest limits (issue 29): under an address-space limit (`prlimit --as`, `ulimit -v`) or a
// memory cgroup's limit both tools either finish or stop with exit 3 and one line, never
// std::terminate (SIGABRT, exit 134), the kernel's OOM kill (SIGKILL) nor a half-written
// output; --max-memory refuses the physical model whose light volume would not fit, before
// building it.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "render_fixtures.h"
#include "tool_runner.h"

#if defined(SHAFT_RENDER_EXE) && defined(SHAFT_BAKE_EXE)

// AddressSanitizer reserves terabytes of shadow address space as a process starts, so the
// sanitizer build's tools cannot start under an address-space limit at all: these limits
// are tested in the plain build (scripts/test.sh runs that suite first).
#if defined(__SANITIZE_ADDRESS__)
#define SKIP_UNDER_ASAN() GTEST_SKIP() << "an ASan build cannot start under prlimit --as"
#else
#define SKIP_UNDER_ASAN() (void)0
#endif

namespace {

using shaft::Json;
using namespace shaft_test;
namespace fs = std::filesystem;

Json scene_doc(const std::string& model, int width, int height) {
  Json j = {{"version", 1},
            {"camera", {{"from", {1.6, -5.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 45}, {"resolution", {width, height}}}},
            {"lights", Json::array({{{"type", "spot"}, {"position", {1.6, 1.6, 8.0}}, {"direction", {0, 0, -1}},
                                     {"cone_angle", 25}, {"intensity", 20}}})},
            {"volume", {{"path", "dust.vdb"}}},
            {"render", {{"shadow_map_size", 64}}}};
  if (model == "physical") j["model"] = {{"name", "physical"}};
  else j["model"] = {{"is_gain", 1.0}};
  return j;
}

bool one_error_line(const RunResult& r, const std::string& tool) {
  return line_count(r.err) == 1 && r.err.rfind(tool + ": error: ", 0) == 0;
}

// A memory cgroup of its own under this process's (v2 if its memory controller is there,
// else v1's memory hierarchy), limited to `bytes`; removed again at the end. Empty dir()
// when this machine does not let the test make one (not root, no writable hierarchy).
class ChildCgroup {
 public:
  explicit ChildCgroup(uint64_t bytes) {
    std::ifstream in("/proc/self/cgroup");
    std::string line, v1, v2;
    while (std::getline(in, line)) {
      const size_t a = line.find(':'), b = line.find(':', a + 1);
      if (line.rfind("0::", 0) == 0) v2 = "/sys/fs/cgroup" + line.substr(3);
      else if (("," + line.substr(a + 1, b - a - 1) + ",").find(",memory,") != std::string::npos)
        v1 = "/sys/fs/cgroup/memory" + line.substr(b + 1);
    }
    const std::string name = "/shaft_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++);
    std::ifstream controllers(v2 + "/cgroup.subtree_control");
    std::string c, all;
    while (controllers >> c) all += " " + c + " ";
    if (!v2.empty() && all.find(" memory ") != std::string::npos) try_make(v2 + name, "memory.max", bytes);
    if (dir_.empty() && !v1.empty()) try_make(v1 + name, "memory.limit_in_bytes", bytes);
  }
  ~ChildCgroup() {
    std::error_code ec;
    if (!dir_.empty()) fs::remove(dir_, ec);  // rmdir: the processes in it have exited
  }
  const std::string& dir() const { return dir_; }
  // A shell command line that moves itself into this cgroup, then runs `command`.
  std::string enter(const std::string& command) const {
    return "-c 'echo $$ > \"" + dir_ + "/cgroup.procs\" && exec " + command + "'";
  }

 private:
  void try_make(const std::string& dir, const char* file, uint64_t bytes) {
    std::error_code ec;
    if (!fs::create_directory(dir, ec)) return;
    std::ofstream(dir + "/" + file) << bytes;
    std::ifstream back(dir + "/" + file);
    uint64_t got = 0;
    if (back >> got && got > 0 && got <= bytes) dir_ = dir;  // v1 rounds down to a page
    else fs::remove(dir, ec);
  }
  static inline int counter_ = 0;
  std::string dir_;
};

class MemoryLimits : public ::testing::Test {
 protected:
  void SetUp() override {
    // One directory per test: ctest runs them in parallel processes.
    dir_ = scratch_dir(std::string("memory_limits_") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    GridSpec g;
    g.hi = openvdb::Coord(63);  // 64³: 1 MiB of density, 3 MiB of directions
    write_grid(dir_ + "/dust.vdb", g);
  }
  RunResult render_under(const std::string& as, const std::string& scene, const std::string& out,
                         const std::string& extra = "") {
    return run("prlimit", "--as=" + as + " -- '" + std::string(SHAFT_RENDER_EXE) + "' '" + scene + "' -o '" + out +
                              "' --quiet " + extra);
  }
  std::string dir_;
};

// A frame far beyond a 600 MiB address space: refused before anything large is allocated,
// naming the limit; exit 3 (the machine's limit, not the input's fault).
TEST_F(MemoryLimits, AddressSpaceLimitIsExit3WithOneLine) {
  SKIP_UNDER_ASAN();
  for (const std::string model : {"shaft", "physical"}) {
    SCOPED_TRACE(model);
    const std::string scene = dir_ + "/big_" + model + ".json", out = dir_ + "/big_" + model + ".exr";
    write_text(scene, scene_doc(model, 8000, 6000).dump());  // 48 M pixels: over 2 GiB of frame
    const RunResult r = render_under("629145600", scene, out);
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_TRUE(one_error_line(r, "shaft-render")) << r.err;
    EXPECT_NE(r.err.find("address-space limit"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
}

// Limits swept from too small to start up to enough: every run either writes its image
// (exit 0) or stops with exit 3 and one line and no output; none dies on a signal.
TEST_F(MemoryLimits, EverySweptLimitFinishesOrFailsCleanly) {
  SKIP_UNDER_ASAN();
  // Below what the dynamic loader needs to map the libraries nothing of shaft runs (exit 127
  // from ld.so): start where `--version` does.
  int start = 100;
  while (start < 2000 && run("prlimit", "--as=" + std::to_string(uint64_t(start) << 20) + " -- '" +
                                            std::string(SHAFT_RENDER_EXE) + "' --version")
                                 .exit_code != 0)
    start += 25;
  int ok = 0, refused = 0;
  for (const std::string model : {"shaft", "physical"}) {
    const std::string scene = dir_ + "/sweep_" + model + ".json";
    write_text(scene, scene_doc(model, 320, 240).dump());
    for (int mib = start; mib <= start + 600; mib += 40) {
      SCOPED_TRACE(model + " under " + std::to_string(mib) + " MiB");
      const std::string out = dir_ + "/sweep_" + model + "_" + std::to_string(mib) + ".exr";
      const RunResult r = render_under(std::to_string(uint64_t(mib) << 20), scene, out);  // bytes (prlimit has no suffixes)
      ASSERT_TRUE(r.exit_code == 0 || r.exit_code == 3) << "exit " << r.exit_code << ": " << r.err;
      if (r.exit_code == 0) {
        ++ok;
        EXPECT_TRUE(fs::exists(out));
      } else {
        ++refused;
        EXPECT_TRUE(one_error_line(r, "shaft-render")) << r.err;
        EXPECT_FALSE(fs::exists(out));
      }
    }
  }
  EXPECT_GT(ok, 0);
  EXPECT_GT(refused, 0);
}

// shaft-bake under the same kind of limit: a domain of 3e8 voxels is refused with exit 3.
TEST_F(MemoryLimits, BakeUnderAddressSpaceLimitIsExit3) {
  SKIP_UNDER_ASAN();
  const std::string out = dir_ + "/baked.vdb";
  const RunResult r = run("prlimit", "--as=629145600 -- '" + std::string(SHAFT_BAKE_EXE) +
                                         "' --set domain.voxel_size=0.0035 -q -o '" + out + "'");
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(one_error_line(r, "shaft-bake")) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

// --max-memory counts the physical model's light volume (sized once the grid is loaded): a
// cell of a quarter voxel (about 70 MiB for the 64³ grid) is refused under 40M, a cell of
// one voxel (about 1 MiB) renders.
TEST_F(MemoryLimits, MaxMemoryCountsThePhysicalLightVolume) {
  const std::string scene = dir_ + "/phys.json", out = dir_ + "/phys.exr";
  write_text(scene, scene_doc("physical", 32, 24).dump());
  RunResult r = run(SHAFT_RENDER_EXE, "'" + scene + "' -o '" + out +
                                          "' --quiet --max-memory 40M --set render.light_volume_cell=0.25");
  EXPECT_EQ(r.exit_code, 2) << r.err;  // the user's own limit: as every --max-memory refusal
  EXPECT_TRUE(one_error_line(r, "shaft-render")) << r.err;
  EXPECT_NE(r.err.find("light volume(s) "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("more than the --max-memory limit of 40.0 MiB"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  r = run(SHAFT_RENDER_EXE, "'" + scene + "' -o '" + out + "' --quiet --max-memory 40M --set render.light_volume_cell=1");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(out));
}

// Under a memory cgroup's limit the kernel does not fail an allocation, it kills the
// process: the tools' pre-check must see the cgroup's limit (v1 or v2) and stop with exit 3
// and one line naming it, before allocating. A render that fits runs (no false refusal).
TEST_F(MemoryLimits, CgroupLimitIsExit3WithOneLineAndWhatFitsRuns) {
  ChildCgroup small(200u << 20);
  if (small.dir().empty()) GTEST_SKIP() << "cannot make a memory cgroup here (needs root and a writable hierarchy)";
  const std::string render = "\"" + std::string(SHAFT_RENDER_EXE) + "\"";
  for (const std::string model : {"shaft", "physical"}) {
    SCOPED_TRACE(model);
    const std::string scene = dir_ + "/cg_" + model + ".json", out = dir_ + "/cg_" + model + ".exr";
    write_text(scene, scene_doc(model, 8000, 6000).dump());  // over 2 GiB of frame
    const RunResult r = run("sh", small.enter(render + " \"" + scene + "\" -o \"" + out + "\" --quiet"));
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_TRUE(one_error_line(r, "shaft-render")) << r.err;
    EXPECT_NE(r.err.find("cgroup memory limit ("), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
  const std::string baked = dir_ + "/cg_baked.vdb";
  RunResult r = run("sh", small.enter("\"" + std::string(SHAFT_BAKE_EXE) + "\" --set domain.voxel_size=0.005 -q -o \"" +
                                      baked + "\""));
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(one_error_line(r, "shaft-bake")) << r.err;
  EXPECT_NE(r.err.find("cgroup memory limit ("), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(baked));
  // The same small render both models draw in a few MiB, under a roomy limit (sanitizer
  // builds need far more than a plain one): it renders.
  ChildCgroup roomy(2048u << 20);
  ASSERT_FALSE(roomy.dir().empty());
  const std::string scene = dir_ + "/cg_small.json", out = dir_ + "/cg_small.exr";
  write_text(scene, scene_doc("shaft", 32, 24).dump());
  r = run("sh", roomy.enter(render + " \"" + scene + "\" -o \"" + out + "\" --quiet"));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(out));
}

}  // namespace

#endif
