// shaft-bake --frames end to end: a sequence of real .vdb files with frame/time metadata,
// bad frame lists refused before anything is written, an interrupted sequence that keeps
// its finished frames, and --skip-existing resuming it.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include <openvdb/io/File.h>

#include "shaft/io/vdb_io.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;
using shaft_test::run;
using shaft_test::write_text;

const std::string kBake = SHAFT_BAKE_EXE;
const char* kRecipe = R"({"domain": {"min": [0,0,0], "max": [0.3,0.3,0.3], "voxel_size": 0.02},
                          "motion": {"fps": 12, "wind": [0.1, 0, 0]}})";

size_t file_count(const std::string& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().extension() != ".json";
  return n;
}

TEST(BakeFrames, WritesASequenceWithFrameAndTime) {
  const std::string dir = shaft_test::scratch_dir("bake-frames");
  write_text(dir + "/r.json", kRecipe);
  const auto r = run(kBake, "'" + dir + "/r.json' -o '" + dir + "/dust.####.vdb' --frames 1-3,10 --velocity");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(file_count(dir), 4u);
  for (int f : {1, 2, 3, 10}) {
    char name[64];
    std::snprintf(name, sizeof name, "/dust.%04d.vdb", f);
    openvdb::io::File file = shaft::open_vdb(dir + name);
    const auto meta = file.getMetadata();
    EXPECT_EQ(meta->metaValue<int64_t>("shaft:frame"), f);
    EXPECT_DOUBLE_EQ(meta->metaValue<double>("shaft:time"), (f - 1) / 12.0);
    bool velocity = false;
    for (auto it = file.beginName(); it != file.endName(); ++it) velocity |= it.gridName() == "velocity";
    EXPECT_TRUE(velocity);
    file.close();
  }
}

TEST(BakeFrames, BadFrameInputIsOneLineExitTwoAndWritesNothing) {
  const std::string dir = shaft_test::scratch_dir("bake-frames-bad");
  write_text(dir + "/r.json", kRecipe);
  write_text(dir + "/still.json", R"({"domain": {"max": [0.1, 0.1, 0.1]}})");
  const std::string r = "'" + dir + "/r.json' ";
  const struct {
    std::string args, message;
  } cases[] = {
      {r + "-o '" + dir + "/d.####.vdb' --frames 5-1", "ends before it starts"},
      {r + "-o '" + dir + "/d.####.vdb' --frames 1-99999999", "more than"},
      {r + "-o '" + dir + "/d.####.vdb' --frames -4", "--frames"},
      {r + "-o '" + dir + "/d.vdb' --frames 1-3", "need a run of '#'"},
      {r + "-o '" + dir + "/d.####.vdb' --frames 1-3 --set motion.fps=0", "motion.fps"},
      {r + "-o '" + dir + "/d.####.vdb' --frames 1-3 --set motion.fps=-24", "motion.fps"},
      {r + "-o '" + dir + "/d.####.vdb'", "give --frames"},
      {r + "-o '" + dir + "/d.vdb' --skip-existing", "--skip-existing"},
      {"'" + dir + "/still.json' -o '" + dir + "/d.vdb' --velocity", "no motion section"},
  };
  for (const auto& c : cases) {
    const auto res = run(kBake, c.args);
    EXPECT_EQ(res.exit_code, 2) << c.args << "\n" << res.err;
    EXPECT_EQ(shaft_test::line_count(res.err), 1) << res.err;
    EXPECT_NE(res.err.find(c.message), std::string::npos) << res.err;
    EXPECT_EQ(file_count(dir), 0u) << c.args;
  }
}

// SIGINT during frame 2 of a sequence: exit 130, frame 1 complete, no frame 2 and no
// temporary file; --skip-existing then bakes only what is missing.
TEST(BakeFrames, InterruptedSequenceKeepsFinishedFramesAndResumes) {
  const std::string dir = shaft_test::scratch_dir("bake-frames-int");
  write_text(dir + "/r.json", R"({"domain": {"min": [0,0,0], "max": [1.0,1.0,1.0], "voxel_size": 0.005},
                                  "direction": {"model": "none"}, "motion": {"wind": [0.1, 0, 0]}})");
  const std::string cmd = "'" + kBake + "' '" + dir + "/r.json' -o '" + dir + "/d.####.vdb' --frames 1-3 2>'" + dir +
                          "/err' & pid=$!; for i in $(seq 1200); do grep -q 'frame 2' '" + dir +
                          "/err' && break; sleep 0.05; done; sleep 0.2; kill -INT $pid; wait $pid; echo $? > '" + dir +
                          "/result'";
  write_text(dir + "/run.sh", cmd + "\n");
  ASSERT_EQ(std::system(("bash '" + dir + "/run.sh'").c_str()), 0);
  int code = -1;
  std::istringstream(shaft_test::slurp(dir + "/result")) >> code;
  ASSERT_EQ(code, 130) << shaft_test::slurp(dir + "/err");
  EXPECT_TRUE(fs::exists(dir + "/d.0001.vdb"));
  EXPECT_FALSE(fs::exists(dir + "/d.0002.vdb"));
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name == "d.0001.vdb" || name == "r.json" || name == "err" || name == "result" || name == "run.sh")
        << "left behind: " << name;
  }
  const auto before = fs::last_write_time(dir + "/d.0001.vdb");
  // Resume on a small domain (the test's time): frame 1 stays, frames 2 and 3 appear.
  const auto res = run(kBake, "'" + dir + "/r.json' -o '" + dir +
                                  "/d.####.vdb' --frames 1-3 --skip-existing --set domain.voxel_size=0.05");
  ASSERT_EQ(res.exit_code, 0) << res.err;
  EXPECT_NE(res.err.find("1 skipped"), std::string::npos) << res.err;
  EXPECT_EQ(fs::last_write_time(dir + "/d.0001.vdb"), before);
  EXPECT_TRUE(fs::exists(dir + "/d.0002.vdb"));
  EXPECT_TRUE(fs::exists(dir + "/d.0003.vdb"));
}

}  // namespace
