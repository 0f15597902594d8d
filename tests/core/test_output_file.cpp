// AtomicOutput, the one way outputs are written: the write is checked to the last byte and
// synced before the rename; failures leave the previous file and no temporary; temporaries
// of killed runs are recognised and swept. Real files, a real full file system (a
// size-limited tmpfs in a private mount namespace, where the machine allows it), a real
// file size limit and a real SIGKILL.
#include <gtest/gtest.h>

#include <sched.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <functional>
#include <string>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;
using shaft_test::slurp;
using shaft_test::write_text;

std::vector<std::string> temporaries(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-shaft-") != std::string::npos) out.push_back(e.path().string());
  return out;
}

/// Runs `body` in a forked child (fresh, single-threaded, so it may change its limits and
/// mount namespace) and returns its exit code; the child reports failures on stderr.
int in_child(const std::function<int()>& body) {
  const pid_t pid = fork();
  if (pid == 0) {
    int code = 99;
    try {
      code = body();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "child: unexpected exception: %s\n", e.what());
    }
    std::fflush(stderr);
    _exit(code);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// In the child: writes `bytes` bytes to `path` through AtomicOutput; 0 if commit() threw
/// a RuntimeFailure containing `expect`, 1 if it succeeded, 2 if the message was wrong.
int write_expecting_failure(const std::string& path, size_t bytes, const std::string& expect) {
  try {
    shaft::AtomicOutput out(path);
    const std::string chunk(4096, 'x');
    for (size_t n = 0; n < bytes; n += chunk.size()) out.stream().write(chunk.data(), std::streamsize(chunk.size()));
    out.commit();
  } catch (const shaft::RuntimeFailure& e) {
    const std::string msg = e.what();
    if (msg.find(expect) != std::string::npos && msg.find(path) != std::string::npos) return 0;
    std::fprintf(stderr, "child: wrong message: %s\n", msg.c_str());
    return 2;
  }
  return 1;
}

TEST(AtomicOutput, WritesThroughTheStreamAndRenames) {
  const std::string dir = shaft_test::scratch_dir("atomic-basic");
  const std::string path = dir + "/out.bin";
  write_text(path, "previous");
  {
    shaft::AtomicOutput out(path);
    ASSERT_EQ(temporaries(dir).size(), 1u);
    EXPECT_EQ(fs::path(out.temp_path()).filename().string().rfind(".out.bin.tmp-shaft-", 0), 0u) << out.temp_path();
    out.stream() << "new contents";
    EXPECT_EQ(slurp(path), "previous");  // nothing replaced before commit
    out.commit();
  }
  EXPECT_EQ(slurp(path), "new contents");
  EXPECT_TRUE(temporaries(dir).empty());
  {
    shaft::AtomicOutput out(path);
    out.stream() << "abandoned";
  }  // no commit: a failed run
  EXPECT_EQ(slurp(path), "new contents");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(AtomicOutput, SeeksLikeAFile) {
  // OpenVDB and OpenEXR write a placeholder and seek back to fill in offsets.
  const std::string dir = shaft_test::scratch_dir("atomic-seek");
  {
    shaft::AtomicOutput out(dir + "/s.bin");
    std::ostream& os = out.stream();
    os << "0000-tail";
    const auto end = os.tellp();
    EXPECT_EQ(int(end), 9);
    os.seekp(0);
    os << "head";
    os.seekp(end);
    os << "!";
    out.commit();
  }
  EXPECT_EQ(slurp(dir + "/s.bin"), "head-tail!");
}

// Issue 17: shaft-bake printed "wrote …" and left a truncated file on a full disk. The
// writer now sees the failed write; on a real full tmpfs the previous file survives.
TEST(AtomicOutput, FullFileSystemFailsAndKeepsThePreviousFile) {
  const std::string dir = shaft_test::scratch_dir("atomic-full");
  const int code = in_child([&] {
    if (unshare(CLONE_NEWNS) != 0 || mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0 ||
        mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=256k") != 0)
      return 77;  // no mount namespaces here (not root, or a container without CAP_SYS_ADMIN)
    write_text(dir + "/out.vdb", "previous");
    const int r = write_expecting_failure(dir + "/out.vdb", 1 << 20, "No space left on device");
    if (r != 0) return 10 + r;
    if (slurp(dir + "/out.vdb") != "previous") return 20;
    if (!temporaries(dir).empty()) return 21;
    // The same disk, with room: the write succeeds (the failure was the disk, not the code).
    return write_expecting_failure(dir + "/out.vdb", 64 << 10, "") == 1 ? 0 : 22;
  });
  if (code == 77) GTEST_SKIP() << "cannot mount a tmpfs in a private mount namespace here; see FileSizeLimit";
  EXPECT_EQ(code, 0) << "11: no error reported, 12: wrong message, 20: previous file changed, 21: temporary left";
}

TEST(AtomicOutput, FileSizeLimitFailsAndKeepsThePreviousFile) {
  const std::string dir = shaft_test::scratch_dir("atomic-fsize");
  write_text(dir + "/out.exr", "previous");
  const int code = in_child([&] {
    std::signal(SIGXFSZ, SIG_IGN);
    const rlimit lim{100000, 100000};
    if (setrlimit(RLIMIT_FSIZE, &lim) != 0) return 77;
    return write_expecting_failure(dir + "/out.exr", 1 << 20, "File too large");
  });
  EXPECT_EQ(code, 0);
  EXPECT_EQ(slurp(dir + "/out.exr"), "previous");
  EXPECT_TRUE(temporaries(dir).empty());
}

TEST(AtomicOutput, DirectoryRemovedBeforeTheWriteIsARuntimeFailure) {
  const std::string dir = shaft_test::scratch_dir("atomic-gone");
  shaft::AtomicOutput::probe(dir + "/x.png");  // exists now
  fs::remove_all(dir);
  try {
    shaft::AtomicOutput out(dir + "/x.png");
    FAIL() << "no error";
  } catch (const shaft::RuntimeFailure& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
  // Up front, a missing directory is the user's typo: bad input.
  EXPECT_THROW(shaft::AtomicOutput::probe(dir + "/x.png"), shaft::InputError);
}

TEST(AtomicOutput, DirectoryRemovedDuringTheWriteFailsAtRename) {
  const std::string dir = shaft_test::scratch_dir("atomic-gone-mid");
  shaft::AtomicOutput out(dir + "/x.vdb");
  out.stream() << "data";
  fs::remove_all(dir);
  try {
    out.commit();
    FAIL() << "no error";
  } catch (const shaft::RuntimeFailure& e) {
    EXPECT_NE(std::string(e.what()).find("removed during the run"), std::string::npos) << e.what();
  }
}

// A SIGKILLed writer (a scheduler's kill) leaves its temporary; the next run over the same
// output removes it, while the temporary of a live writer is left alone.
TEST(AtomicOutput, StaleTemporariesOfKilledRunsAreSwept) {
  const std::string dir = shaft_test::scratch_dir("atomic-stale");
  const std::string path = dir + "/frame.exr";
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    shaft::AtomicOutput out(path);
    out.stream() << std::string(100000, 'p');
    out.stream().flush();
    (void)!write(ready[1], "k", 1);
    pause();
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  close(ready[0]);
  close(ready[1]);
  ASSERT_EQ(temporaries(dir).size(), 1u);
  EXPECT_EQ(shaft::remove_stale_temporaries(path), 0) << "a live writer's temporary was taken";
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  ASSERT_EQ(temporaries(dir).size(), 1u);  // what a killed task leaves behind
  EXPECT_FALSE(fs::exists(path));            // and it is not taken for the output
  {
    shaft::AtomicOutput live(path);  // the rerun
    EXPECT_EQ(temporaries(dir).size(), 1u) << "the rerun's own temporary only";
    live.stream() << "rerun";
    live.commit();
  }
  EXPECT_EQ(slurp(path), "rerun");
  EXPECT_TRUE(temporaries(dir).empty());
  // Other outputs' temporaries are not ours to sweep.
  write_text(dir + "/.other.exr.tmp-shaft-1-00000000", "x");
  EXPECT_EQ(shaft::remove_stale_temporaries(path), 0);
  EXPECT_TRUE(fs::exists(dir + "/.other.exr.tmp-shaft-1-00000000"));
}

TEST(AtomicOutput, LongNonAsciiNamesGetATemporaryThatFits) {
  const std::string dir = shaft_test::scratch_dir("atomic-long");
  std::string name;
  while (name.size() + 2 + 4 <= 255) name += "é";  // two bytes each
  name += ".vdb";
  ASSERT_LE(name.size(), 255u);
  const std::string prefix = shaft::AtomicOutput::temp_prefix(dir + "/" + name);
  EXPECT_LE(prefix.size() + 20, 255u);
  EXPECT_EQ(prefix.find("\xC3."), std::string::npos) << "cut inside a UTF-8 character";
  {
    shaft::AtomicOutput out(dir + "/" + name);
    out.stream() << "long";
    out.commit();
  }
  EXPECT_EQ(slurp(dir + "/" + name), "long");
  EXPECT_TRUE(temporaries(dir).empty());
}

}  // namespace
