#include "shaft/core/file_digest.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include <openssl/evp.h>

#include "shaft/core/cache_file.h"
#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

// Four independent lanes keep the multipliers busy; words are read little-endian.
struct Digest {
  uint64_t lane[4];
  uint64_t total = 0;
  explicit Digest(uint64_t seed) {
    for (int i = 0; i < 4; ++i) lane[i] = mix64(seed + uint64_t(i) * 0x9E3779B97F4A7C15ull);
  }
  static uint64_t word(const unsigned char* p) {
    uint64_t w = 0;
    for (int i = 7; i >= 0; --i) w = (w << 8) | p[i];
    return w;
  }
  // `size` is a multiple of 32 except for the last call.
  void update(const unsigned char* p, size_t size) {
    size_t i = 0;
    for (; i + 32 <= size; i += 32)
      for (int k = 0; k < 4; ++k) lane[k] = mix64(lane[k] ^ word(p + i + 8 * k));
    unsigned char tail[32] = {};
    if (i < size) {
      std::memcpy(tail, p + i, size - i);
      for (int k = 0; k < 4; ++k) lane[k] = mix64(lane[k] ^ word(tail + 8 * k));
    }
    total += size;
  }
  uint64_t finish() const {
    return hash_words(hash_words(lane[0], lane[1], lane[2]), lane[3], total);
  }
};

}  // namespace

uint64_t digest_bytes(const void* data, size_t size, uint64_t seed) {
  Digest d(seed);
  d.update(static_cast<const unsigned char*>(data), size);
  return d.finish();
}

std::string hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", (unsigned long long)v);
  return buf;
}

std::string FileDigest::text() const { return std::to_string(size) + ":" + hex64(hash); }

namespace {

namespace fs = std::filesystem;

// What identifies a file's content without reading it (see file_digest.h).
struct FileStat {
  uint64_t dev = 0, ino = 0, size = 0;
  int64_t mtime_ns = 0, ctime_ns = 0;
  bool operator==(const FileStat& o) const {
    return dev == o.dev && ino == o.ino && size == o.size && mtime_ns == o.mtime_ns && ctime_ns == o.ctime_ns;
  }
  std::string text() const {
    return std::to_string(dev) + " " + std::to_string(ino) + " " + std::to_string(size) + " " +
           std::to_string(mtime_ns) + " " + std::to_string(ctime_ns);
  }
};

FileStat stat_of(int fd, const std::string& path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) throw InputError(path + ": cannot stat (" + std::strerror(errno) + ")");
  FileStat s;
  s.dev = uint64_t(st.st_dev);
  s.ino = uint64_t(st.st_ino);
  s.size = uint64_t(st.st_size);
  s.mtime_ns = int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  s.ctime_ns = int64_t(st.st_ctim.tv_sec) * 1000000000 + st.st_ctim.tv_nsec;
  return s;
}

struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

int open_input(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError(path + ": cannot open for reading (" + std::strerror(errno) + ")");
  return fd;
}

// Both digests from one pass over the open file.
FileDigests compute(int fd, const std::string& path) {
  std::unique_ptr<EVP_MD_CTX, void (*)(EVP_MD_CTX*)> ctx(EVP_MD_CTX_new(), &EVP_MD_CTX_free);
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1)
    throw RuntimeFailure(path + ": cannot start a SHA-256 digest");
  Digest d(0);
  std::vector<unsigned char> block(1 << 20);  // a multiple of 32
  for (;;) {
    const ssize_t n = ::read(fd, block.data(), block.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw InputError(path + ": read error (" + std::strerror(errno) + ")");
    if (n == 0) break;
    d.update(block.data(), size_t(n));
    if (EVP_DigestUpdate(ctx.get(), block.data(), size_t(n)) != 1) throw RuntimeFailure(path + ": SHA-256 digest failed");
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_DigestFinal_ex(ctx.get(), md, &len) != 1) throw RuntimeFailure(path + ": SHA-256 digest failed");
  static const char* hex = "0123456789abcdef";
  FileDigests out;
  out.fast = {d.total, d.finish()};
  out.sha256 = "sha256:";
  for (unsigned int i = 0; i < len; ++i) {
    out.sha256 += hex[md[i] >> 4];
    out.sha256 += hex[md[i] & 15];
  }
  return out;
}

constexpr const char* kEntryHeader = "shaft input digests 1";

fs::path entry_path(const std::string& dir, const std::string& abs) {
  return fs::path(dir) / (hex64(digest_bytes(abs.data(), abs.size(), 7)) + ".txt");
}

// The entry's digests when it describes exactly this file as it is now.
bool read_entry(const fs::path& p, const std::string& abs, const FileStat& now, FileDigests& out) {
  std::ifstream in(p);
  if (!in) return false;
  std::string header, path_line, stat_line, fast_line, sha_line, end_line, extra;
  if (!std::getline(in, header) || !std::getline(in, path_line) || !std::getline(in, stat_line) ||
      !std::getline(in, fast_line) || !std::getline(in, sha_line) || !std::getline(in, end_line) ||
      std::getline(in, extra))
    return false;
  if (header != kEntryHeader || path_line != "path " + abs || stat_line != "stat " + now.text() || end_line != "end")
    return false;
  if (fast_line.size() != 5 + 16 || fast_line.compare(0, 5, "fast ") != 0) return false;
  if (sha_line.size() != 7 + 64 || sha_line.compare(0, 7, "sha256 ") != 0) return false;
  for (const std::string* h : {&fast_line, &sha_line})
    for (size_t i = h->find(' ') + 1; i < h->size(); ++i)
      if (!std::isxdigit(static_cast<unsigned char>((*h)[i])) || std::isupper(static_cast<unsigned char>((*h)[i])))
        return false;
  out.fast.size = now.size;
  out.fast.hash = std::strtoull(fast_line.c_str() + 5, nullptr, 16);
  out.sha256 = "sha256:" + sha_line.substr(7);
  out.from_cache = true;
  return true;
}

// The entry, by rename (no sync: a torn entry after a crash reads as malformed). A cache
// that cannot be written is no error: the digests were computed.
void write_entry(const fs::path& p, const std::string& abs, const FileStat& st, const FileDigests& d) {
  const std::string text = std::string(kEntryHeader) + "\npath " + abs + "\nstat " + st.text() + "\nfast " +
                           hex64(d.fast.hash) + "\nsha256 " + d.sha256.substr(7) + "\nend\n";
  write_cache_file(p.string(), {text}, false);
}

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// `before`: the open file's state, taken by the caller.
FileDigests digests_of_open(int fd, const FileStat& before, const std::string& path, const std::string& dir,
                            double settle) {
  std::string abs;
  if (!dir.empty()) {
    std::error_code ec;
    abs = fs::absolute(path, ec).lexically_normal().string();
    if (ec || abs.find('\n') != std::string::npos) abs.clear();  // not cacheable
  }
  FileDigests d;
  if (!abs.empty() && read_entry(entry_path(dir, abs), abs, before, d)) return d;
  const int64_t started = now_ns();
  d = compute(fd, path);
  if (d.fast.size != before.size) throw InputError(path + ": changed while it was read");
  if (abs.empty()) return d;
  const FileStat after = stat_of(fd, path);
  const int64_t changed = std::max(after.mtime_ns, after.ctime_ns);
  if (after == before && double(started - changed) >= settle * 1e9) write_entry(entry_path(dir, abs), abs, after, d);
  return d;
}

}  // namespace

FileDigests file_digests(const std::string& path, const std::string& dir, double settle) {
  const Fd f{open_input(path)};
  return digests_of_open(f.fd, stat_of(f.fd, path), path, dir, settle);
}

FileDigests file_digests(const std::string& path) {
  // One computation per file and state in the process: the fingerprint and the input
  // hashes ask for the same file at the same time from two tasks.
  const Fd f{open_input(path)};
  const FileStat st = stat_of(f.fd, path);
  const std::string key = path + "\n" + st.text();
  static std::mutex mutex;
  static std::map<std::string, std::shared_future<FileDigests>> memo;
  std::promise<FileDigests> mine;
  std::shared_future<FileDigests> result;
  bool compute_here = false;
  {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = memo.find(key);
    if (it == memo.end()) {
      result = mine.get_future().share();
      memo.emplace(key, result);
      compute_here = true;
    } else {
      result = it->second;
    }
  }
  if (compute_here) {
    try {
      const std::string root = cache_root();
      mine.set_value(digests_of_open(f.fd, st, path, root.empty() ? "" : (fs::path(root) / "digests").string(), 2.0));
    } catch (...) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        memo.erase(key);  // a later call tries again
      }
      mine.set_exception(std::current_exception());
    }
  }
  return result.get();
}

FileDigest digest_file(const std::string& path) { return file_digests(path).fast; }

std::string file_sha256(const std::string& path) { return file_digests(path).sha256; }

}  // namespace shaft
