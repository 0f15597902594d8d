// Input digests and their cache: the fast digest and the SHA-256 against independent
// computations (digest_bytes over the bytes read here; FIPS 180-2's "abc" vector); an
// entry is used only while the file is unchanged — a rewrite of the same size with its
// modification time set back, a truncation and a replacement by rename are all seen; a
// malformed entry is ignored and replaced; a file changed just now is not cached.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "shaft/core/error.h"
#include "shaft/core/file_digest.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;
using shaft_test::scratch_dir;
using shaft_test::slurp;
using shaft_test::write_text;

std::vector<fs::path> entries(const std::string& dir) {
  std::vector<fs::path> out;
  if (fs::exists(dir))
    for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path());
  return out;
}

void set_mtime(const std::string& path, const timespec& t) {
  const timespec ts[2] = {t, t};
  ASSERT_EQ(::utimensat(AT_FDCWD, path.c_str(), ts, 0), 0);
}

// File times tick with the kernel's coarse clock (a few ms): a change made in the same
// tick as the entry could keep every time, which is why real use caches only files left
// unchanged for 2 s. The test, caching at once (settle 0), waits a few ticks first.
void next_tick() { std::this_thread::sleep_for(std::chrono::milliseconds(30)); }

timespec mtime_of(const std::string& path) {
  struct stat st {};
  EXPECT_EQ(::stat(path.c_str(), &st), 0);
  return st.st_mtim;
}

TEST(FileDigests, ValuesAgainstIndependentComputations) {
  const std::string dir = scratch_dir("file_digests_values");
  write_text(dir + "/abc", "abc");
  const shaft::FileDigests d = shaft::file_digests(dir + "/abc", "", 0);
  EXPECT_EQ(d.sha256, "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(d.fast.size, 3u);
  EXPECT_EQ(d.fast.hash, shaft::digest_bytes("abc", 3));
  EXPECT_FALSE(d.from_cache);
  // Larger than the read block and not a multiple of 32 bytes.
  std::string big(3 * (1 << 20) + 17, '\0');
  for (size_t i = 0; i < big.size(); ++i) big[i] = char((i * 131 + i / 7) & 0xff);
  write_text(dir + "/big", big);
  const shaft::FileDigests b = shaft::file_digests(dir + "/big", "", 0);
  EXPECT_EQ(b.fast.size, big.size());
  EXPECT_EQ(b.fast.hash, shaft::digest_bytes(big.data(), big.size()));
  // The process-wide entry points agree.
  EXPECT_EQ(shaft::digest_file(dir + "/big").hash, b.fast.hash);
  EXPECT_EQ(shaft::file_sha256(dir + "/big"), b.sha256);
  EXPECT_NE(shaft_test::input_error_of([&] { shaft::file_digests(dir + "/missing", "", 0); }).find("missing: cannot open"),
            std::string::npos);
}

TEST(FileDigests, TheCacheServesOnlyAnUnchangedFile) {
  const std::string dir = scratch_dir("file_digests_cache");
  const std::string cache = dir + "/cache";
  const std::string f = dir + "/grid.bin";
  write_text(f, std::string(100000, 'a'));
  const shaft::FileDigests first = shaft::file_digests(f, cache, 0);
  EXPECT_FALSE(first.from_cache);
  ASSERT_EQ(entries(cache).size(), 1u);
  const shaft::FileDigests again = shaft::file_digests(f, cache, 0);
  EXPECT_TRUE(again.from_cache);
  EXPECT_EQ(again.sha256, first.sha256);
  EXPECT_EQ(again.fast.hash, first.fast.hash);
  EXPECT_EQ(again.fast.size, first.fast.size);

  // Same size, one byte changed, the modification time set back: the status-change time moved.
  const timespec m = mtime_of(f);
  next_tick();
  std::string changed(100000, 'a');
  changed[5000] = 'b';
  write_text(f, changed);
  set_mtime(f, m);
  const shaft::FileDigests edited = shaft::file_digests(f, cache, 0);
  EXPECT_FALSE(edited.from_cache);
  EXPECT_NE(edited.sha256, first.sha256);
  EXPECT_EQ(edited.fast.hash, shaft::digest_bytes(changed.data(), changed.size()));
  EXPECT_TRUE(shaft::file_digests(f, cache, 0).from_cache);

  // Truncated, and replaced by a rename (another inode): recomputed each time.
  next_tick();
  ASSERT_EQ(::truncate(f.c_str(), 10), 0);
  EXPECT_EQ(shaft::file_digests(f, cache, 0).fast.hash, shaft::digest_bytes(changed.data(), 10));
  next_tick();
  write_text(dir + "/other", "other content");
  fs::rename(dir + "/other", f);
  const shaft::FileDigests renamed = shaft::file_digests(f, cache, 0);
  EXPECT_FALSE(renamed.from_cache);
  EXPECT_EQ(renamed.fast.hash, shaft::digest_bytes("other content", 13));

  // A malformed entry (here: a wrong digest's length) is ignored and rewritten.
  ASSERT_EQ(entries(cache).size(), 1u);
  const fs::path entry = entries(cache)[0];
  std::string text = slurp(entry.string());
  const size_t at = text.find("\nfast ");
  ASSERT_NE(at, std::string::npos);
  text.erase(at + 7, 1);
  write_text(entry.string(), text);
  const shaft::FileDigests repaired = shaft::file_digests(f, cache, 0);
  EXPECT_FALSE(repaired.from_cache);
  EXPECT_EQ(repaired.fast.hash, renamed.fast.hash);
  EXPECT_TRUE(shaft::file_digests(f, cache, 0).from_cache);
  EXPECT_EQ(entries(cache).size(), 1u);  // no temporaries left
}

TEST(FileDigests, AFileChangedJustNowIsNotCached) {
  const std::string dir = scratch_dir("file_digests_settle");
  const std::string cache = dir + "/cache";
  write_text(dir + "/fresh", "just written");
  EXPECT_FALSE(shaft::file_digests(dir + "/fresh", cache, 60).from_cache);
  EXPECT_TRUE(entries(cache).empty());
  EXPECT_FALSE(shaft::file_digests(dir + "/fresh", cache, 60).from_cache);
  // Cache off: computed every time.
  EXPECT_FALSE(shaft::file_digests(dir + "/fresh", "", 0).from_cache);
}

TEST(FileDigests, CacheRootFollowsTheEnvironment) {
  const char* old = std::getenv("SHAFT_CACHE_DIR");
  const std::string keep = old ? old : "";
  setenv("SHAFT_CACHE_DIR", "/some/where", 1);
  EXPECT_EQ(shaft::cache_root(), "/some/where");
  setenv("SHAFT_CACHE_DIR", "off", 1);
  EXPECT_EQ(shaft::cache_root(), "");
  if (old) setenv("SHAFT_CACHE_DIR", keep.c_str(), 1);
  else unsetenv("SHAFT_CACHE_DIR");
}

}  // namespace
