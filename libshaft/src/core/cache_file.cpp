#include "shaft/core/cache_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <thread>

namespace shaft {

namespace fs = std::filesystem;

std::string cache_root() {
  if (const char* d = std::getenv("SHAFT_CACHE_DIR")) {
    const std::string s = d;
    if (s.empty() || s == "off" || s == "0") return "";
    return s;
  }
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return (fs::path(x) / "shaft").string();
  if (const char* h = std::getenv("HOME"); h && *h) return (fs::path(h) / ".cache" / "shaft").string();
  return "";
}

bool write_cache_file(const std::string& path, std::initializer_list<std::string_view> parts, bool sync) {
  static std::atomic<uint64_t> counter{0};
  const fs::path p(path);
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  const uint64_t tid = std::hash<std::thread::id>{}(std::this_thread::get_id());
  const fs::path tmp = p.parent_path() / ("." + p.filename().string() + ".tmp-" + std::to_string(getpid()) + "-" +
                                          std::to_string(tid % 1000000007) + "-" + std::to_string(counter++));
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  bool ok = true;
  for (const std::string_view part : parts) {
    size_t done = 0;
    while (ok && done < part.size()) {
      const ssize_t w = ::write(fd, part.data() + done, part.size() - done);
      if (w <= 0) ok = false;
      else done += size_t(w);
    }
  }
  if (sync) ok = ::fsync(fd) == 0 && ok;
  ok = ::close(fd) == 0 && ok;
  if (ok) ok = std::rename(tmp.c_str(), p.c_str()) == 0;
  if (!ok) fs::remove(tmp, ec);
  return ok;
}

}  // namespace shaft
