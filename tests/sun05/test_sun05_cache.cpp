// The Sun05 table cache (sun05_cache.cpp): loaded tables are bit-identical to built ones;
// corrupt, truncated, stale and foreign files are rejected and rebuilt; processes that
// start together on an empty cache all end with correct tables and leave complete files.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "shaft/sun05/sun05.h"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using shaft::sun05::load_or_build_tables;
using shaft::sun05::TableCacheResult;
using shaft::sun05::TableResolution;

// Small tables: the cache logic does not depend on the size, and they build in ~0.1 s.
const TableResolution kRes{32, 32, 24, 17};
const std::vector<double> kExponents{20.0};

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("shaft_sun05_cache_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::vector<fs::path> files_in(const fs::path& d) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(d)) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

uint64_t reference_digest() {
  static const uint64_t d = load_or_build_tables("", kRes, kExponents).digest;
  return d;
}

void flip_byte(const fs::path& p, long offset_from_end) {
  std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(-offset_from_end, std::ios::end);
  char c = 0;
  f.get(c);
  f.seekp(-offset_from_end, std::ios::end);
  f.put(char(c ^ 0x10));
}

TEST(Sun05Cache, LoadedTablesAreBitIdenticalToBuiltOnes) {
  const fs::path d = fresh_dir("roundtrip");
  const TableCacheResult first = load_or_build_tables(d.string(), kRes, kExponents);
  EXPECT_FALSE(first.loaded);
  EXPECT_TRUE(first.stored);
  EXPECT_EQ(first.rejected, "missing");
  EXPECT_EQ(first.digest, reference_digest());
  ASSERT_EQ(files_in(d).size(), 2u);  // F/H/G0 and the one Gn table, no temporaries left
  const TableCacheResult second = load_or_build_tables(d.string(), kRes, kExponents);
  EXPECT_TRUE(second.loaded);
  EXPECT_FALSE(second.stored);
  EXPECT_EQ(second.digest, reference_digest());
  // The digest covers every stored value: another resolution differs.
  EXPECT_NE(load_or_build_tables("", TableResolution{32, 32, 24, 19}).digest, reference_digest());
  fs::remove_all(d);
}

// Every way a file can be bad: each is rejected with its reason, rebuilt and replaced.
TEST(Sun05Cache, BadFilesAreRejectedAndRebuilt) {
  const fs::path d = fresh_dir("bad");
  ASSERT_TRUE(load_or_build_tables(d.string(), kRes).stored);
  const fs::path file = load_or_build_tables(d.string(), kRes).file;
  ASSERT_TRUE(fs::exists(file));
  const uint64_t good = load_or_build_tables("", kRes).digest;
  std::string original;
  {
    std::ifstream in(file, std::ios::binary);
    original.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto rewrite = [&](const std::string& bytes) {
    std::ofstream(file, std::ios::binary | std::ios::trunc) << bytes;
  };
  struct Case {
    std::string name, expect;
    std::function<void()> damage;
  };
  const std::vector<Case> cases = {
      {"payload bit flip", "checksum", [&] { flip_byte(file, 1000); }},
      {"truncated", "truncated", [&] { rewrite(original.substr(0, original.size() - 4096)); }},
      {"padded", "truncated", [&] { rewrite(original + "xx"); }},
      {"empty", "not a shaft table file", [&] { rewrite(""); }},
      {"foreign", "not a shaft table file", [&] { rewrite("P6\n2 2\n255\n" + std::string(12, '\0')); }},
      {"other format version", "format version", [&] {
         std::string s = original;
         s[8] = char(s[8] + 1);
         rewrite(s);
       }},
      {"other sources (stale key)", "stale", [&] {
         std::string s = original;
         const size_t at = s.find("src=");
         ASSERT_NE(at, std::string::npos);
         s[at + 4] = s[at + 4] == 'a' ? 'b' : 'a';
         rewrite(s);
       }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    c.damage();
    const TableCacheResult r = load_or_build_tables(d.string(), kRes);
    EXPECT_FALSE(r.loaded);
    EXPECT_NE(r.rejected.find(c.expect), std::string::npos) << r.rejected;
    EXPECT_TRUE(r.stored);
    EXPECT_EQ(r.digest, good);
    const TableCacheResult again = load_or_build_tables(d.string(), kRes);
    EXPECT_TRUE(again.loaded) << again.rejected;
    EXPECT_EQ(again.digest, good);
  }
  fs::remove_all(d);
}

// A well-formed file whose values are not what this build computes (same key, checksum
// fixed up): the spot check of recomputed entries rejects it.
TEST(Sun05Cache, ValuesThatDifferFromTheQuadratureAreRejected) {
  const fs::path d = fresh_dir("spot");
  ASSERT_TRUE(load_or_build_tables(d.string(), kRes).stored);
  const fs::path file = load_or_build_tables(d.string(), kRes).file;
  std::string s;
  {
    std::ifstream in(file, std::ios::binary);
    s.assign(std::istreambuf_iterator<char>(in), {});
  }
  // The payload starts after magic, version, key length, key, size and checksum.
  uint64_t key_len = 0;
  std::memcpy(&key_len, s.data() + 12, 8);
  const size_t start = 20 + key_len + 16;
  // The F grid's header (2 ints, 4 doubles, the count), then F(i = 1, j = 1) as a float.
  const size_t at = start + 8 + 32 + 8 + (size_t(1) * kRes.airlight_v + 1) * 4;
  float v;
  std::memcpy(&v, s.data() + at, 4);
  v = std::nextafter(v, 2.0f);  // one ulp: invisible in an image, still not this build's table
  std::memcpy(s.data() + at, &v, 4);
  // Recompute the checksum as the writer does (a tool that "repairs" a file would).
  const std::string payload = s.substr(start);
  uint64_t h = 1469598103934665603ull;
  size_t i = 0;
  for (; i + 8 <= payload.size(); i += 8) {
    uint64_t w;
    std::memcpy(&w, payload.data() + i, 8);
    h = (h ^ w) * 1099511628211ull;
    h ^= h >> 29;
  }
  for (; i < payload.size(); ++i) h = (h ^ uint8_t(payload[i])) * 1099511628211ull;
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  std::memcpy(s.data() + start - 8, &h, 8);
  std::ofstream(file, std::ios::binary | std::ios::trunc) << s;
  const TableCacheResult r = load_or_build_tables(d.string(), kRes);
  EXPECT_FALSE(r.loaded);
  EXPECT_NE(r.rejected.find("differ"), std::string::npos) << r.rejected;
  EXPECT_EQ(r.digest, load_or_build_tables("", kRes).digest);
  fs::remove_all(d);
}

TEST(Sun05Cache, UnwritableDirectoryStillGivesTables) {
  // A path below a regular file can never be created: the tables are built, nothing stored.
  const fs::path d = fresh_dir("unwritable");
  std::ofstream(d / "file") << "x";
  const TableCacheResult r = load_or_build_tables((d / "file" / "sub").string(), kRes, kExponents);
  EXPECT_FALSE(r.loaded);
  EXPECT_FALSE(r.stored);
  EXPECT_EQ(r.digest, reference_digest());
  fs::remove_all(d);
}

TEST(Sun05Cache, CacheDirFollowsTheEnvironment) {
  const char* old = std::getenv("SHAFT_CACHE_DIR");
  const std::string keep = old ? old : "";
  setenv("SHAFT_CACHE_DIR", "/some/where", 1);
  EXPECT_EQ(shaft::sun05::table_cache_dir(), "/some/where/sun05");
  setenv("SHAFT_CACHE_DIR", "off", 1);
  EXPECT_EQ(shaft::sun05::table_cache_dir(), "");
  if (old) setenv("SHAFT_CACHE_DIR", keep.c_str(), 1);
  else unsetenv("SHAFT_CACHE_DIR");
}

// Run by ConcurrentProcessesShareOneCache in child processes only.
TEST(Sun05Cache, DISABLED_ChildProcess) {
  const char* dir = std::getenv("SHAFT_TEST_CACHE_CHILD_DIR");
  const char* out = std::getenv("SHAFT_TEST_CACHE_CHILD_OUT");
  ASSERT_TRUE(dir && out);
  const TableCacheResult r = load_or_build_tables(dir, kRes, kExponents);
  std::ofstream(out) << r.digest << " " << r.loaded << "\n";
}

TEST(Sun05Cache, ConcurrentProcessesShareOneCache) {
  const fs::path d = fresh_dir("concurrent");
  const int n = 6;
  std::vector<pid_t> pids;
  for (int k = 0; k < n; ++k) {
    const std::string out = (d / ("child" + std::to_string(k) + ".txt")).string();
    std::vector<std::string> env_s;
    for (char** e = environ; *e; ++e) env_s.push_back(*e);
    env_s.push_back("SHAFT_TEST_CACHE_CHILD_DIR=" + (d / "cache").string());
    env_s.push_back("SHAFT_TEST_CACHE_CHILD_OUT=" + out);
    std::vector<char*> envp;
    for (auto& s : env_s) envp.push_back(s.data());
    envp.push_back(nullptr);
    std::string exe = fs::read_symlink("/proc/self/exe").string(), filter = "--gtest_filter=Sun05Cache.DISABLED_ChildProcess",
                also = "--gtest_also_run_disabled_tests";
    char* argv[] = {exe.data(), filter.data(), also.data(), nullptr};
    posix_spawn_file_actions_t quiet;  // the children's gtest report would interleave with ours
    posix_spawn_file_actions_init(&quiet);
    posix_spawn_file_actions_addopen(&quiet, 1, "/dev/null", O_WRONLY, 0);
    pid_t pid = 0;
    const int rc = posix_spawn(&pid, exe.c_str(), &quiet, nullptr, argv, envp.data());
    posix_spawn_file_actions_destroy(&quiet);
    ASSERT_EQ(rc, 0);
    pids.push_back(pid);
  }
  for (pid_t pid : pids) {
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  for (int k = 0; k < n; ++k) {
    std::ifstream in(d / ("child" + std::to_string(k) + ".txt"));
    uint64_t digest = 0;
    int loaded = -1;
    ASSERT_TRUE(in >> digest >> loaded) << "child " << k;
    EXPECT_EQ(digest, reference_digest()) << "child " << k;
  }
  // Two complete files, no temporaries; a later process loads both.
  const auto files = files_in(d / "cache");
  ASSERT_EQ(files.size(), 2u);
  for (const auto& f : files) EXPECT_EQ(f.filename().string()[0] != '.', true) << f;
  const TableCacheResult r = load_or_build_tables((d / "cache").string(), kRes, kExponents);
  EXPECT_TRUE(r.loaded) << r.rejected;
  EXPECT_EQ(r.digest, reference_digest());
  fs::remove_all(d);
}

}  // namespace
