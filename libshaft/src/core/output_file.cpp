#include "shaft/core/output_file.h"

#include <dirent.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <fcntl.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <streambuf>
#include <sstream>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"

namespace fs = std::filesystem;

namespace shaft {

// A write-only, seekable stream buffer on a file descriptor that remembers the first
// error (std::ofstream forgets errno and, at close, the failure of its last flush: a
// full disk then passed for a complete file).
class AtomicOutput::Buffer : public std::streambuf {
 public:
  explicit Buffer(int fd) : fd_(fd), data_(size_t(1) << 16) { reset(); }
  int error() const { return error_; }

 protected:
  int_type overflow(int_type ch) override {
    if (!drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(ch, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(ch);
      pbump(1);
    }
    return traits_type::not_eof(ch);
  }
  int sync() override { return drain() ? 0 : -1; }
  pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
    if (!drain()) return pos_type(off_type(-1));
    const int whence = dir == std::ios_base::beg ? SEEK_SET : dir == std::ios_base::cur ? SEEK_CUR : SEEK_END;
    const off_t at = ::lseek(fd_, off_t(off), whence);
    if (at < 0) {
      error_ = errno;
      return pos_type(off_type(-1));
    }
    return pos_type(off_type(at));
  }
  pos_type seekpos(pos_type pos, std::ios_base::openmode which) override {
    return seekoff(off_type(pos), std::ios_base::beg, which);
  }

 private:
  void reset() { setp(data_.data(), data_.data() + data_.size()); }
  bool drain() {
    if (error_ != 0) return false;
    const char* p = pbase();
    while (p < pptr()) {
      const ssize_t n = ::write(fd_, p, size_t(pptr() - p));
      if (n < 0 && errno == EINTR) continue;  // SIGINT's handler does not restart calls
      if (n <= 0) {
        error_ = n < 0 ? errno : EIO;
        return false;
      }
      p += n;
    }
    reset();
    return true;
  }

  int fd_;
  std::vector<char> data_;
  int error_ = 0;
};

namespace {

fs::path directory_of(const std::string& path) {
  const fs::path p(path);
  return p.has_parent_path() ? p.parent_path() : fs::path(".");
}

std::string reason(int err) {
  std::string r = std::strerror(err);
  if (err == ENOSPC) r += " (the disk is full)";
  if (err == EFBIG) r += " (over the file size limit, ulimit -f)";
  if (err == EDQUOT) r += " (over the disk quota)";
  return r;
}

}  // namespace

std::string AtomicOutput::temp_prefix(const std::string& final_path) {
  std::string name = fs::path(final_path).filename().string();
  // ".NAME.tmp-shaft-" + "PID-RANDOM" must fit in one directory entry (255 bytes): a long
  // NAME is shortened, at a UTF-8 character boundary.
  constexpr size_t kRoom = 255 - 1 - 11 - 20;
  if (name.size() > kRoom) {
    size_t cut = kRoom;
    while (cut > 0 && (static_cast<unsigned char>(name[cut]) & 0xC0) == 0x80) --cut;
    name.resize(cut);
  }
  return "." + name + ".tmp-shaft-";
}

int remove_stale_temporaries(const std::string& final_path) {
  const fs::path dir = directory_of(final_path);
  const std::string prefix = AtomicOutput::temp_prefix(final_path);
  DIR* d = ::opendir(dir.c_str());
  if (!d) return 0;
  int removed = 0;
  while (const dirent* e = ::readdir(d)) {
    if (std::strncmp(e->d_name, prefix.c_str(), prefix.size()) != 0) continue;
    const std::string path = (dir / e->d_name).string();
    const int fd = ::open(path.c_str(), O_RDWR | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) continue;
    // A live writer holds the lock until it has renamed its temporary; a killed one
    // released it when it died (the kernel drops flock locks of dead processes).
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
      struct stat held {}, named {};
      if (::fstat(fd, &held) == 0 && ::lstat(path.c_str(), &named) == 0 && S_ISREG(held.st_mode) &&
          held.st_dev == named.st_dev && held.st_ino == named.st_ino && ::unlink(path.c_str()) == 0)
        ++removed;
    }
    ::close(fd);
  }
  ::closedir(d);
  return removed;
}

AtomicOutput::AtomicOutput(std::string final_path) : final_(std::move(final_path)) {
  if (final_.empty()) throw InputError("output path is empty");
  std::error_code ec;
  if (fs::is_directory(final_, ec)) throw InputError(final_ + ": output path is a directory");
  const fs::path dir = directory_of(final_);
  remove_stale_temporaries(final_);
  const std::string prefix = (dir / temp_prefix(final_)).string();
  std::random_device entropy;
  for (int attempt = 0;; ++attempt) {
    char suffix[32];
    std::snprintf(suffix, sizeof suffix, "%d-%08x", int(getpid()), unsigned(entropy()));
    temp_ = prefix + suffix;
    fd_ = ::open(temp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd_ < 0) {
      const int err = errno;
      if (err == EEXIST && attempt < 100) continue;
      temp_.clear();
      if (err == ENOENT || err == ENOTDIR)
        throw RuntimeFailure(final_ + ": output directory " + dir.string() + " does not exist (removed during the run?)");
      throw RuntimeFailure(final_ + ": cannot create a file in " + dir.string() + ": " + reason(err));
    }
    while (::flock(fd_, LOCK_EX) != 0 && errno == EINTR) {
    }
    // A stale-temporary sweep of another run may have taken the file between open() and
    // flock(); it is unlinked then, and we start over with a new name.
    struct stat st {};
    if (::fstat(fd_, &st) == 0 && st.st_nlink > 0) break;
    ::close(fd_);
    fd_ = -1;
  }
  buf_ = std::make_unique<Buffer>(fd_);
}

AtomicOutput::~AtomicOutput() {
  stream_.reset();
  buf_.reset();
  // Unlink before closing: the lock keeps other runs' sweeps off it until it is gone.
  if (!committed_ && !temp_.empty()) ::unlink(temp_.c_str());
  if (fd_ >= 0) ::close(fd_);
}

void AtomicOutput::probe(const std::string& final_path) {
  if (final_path.empty()) throw InputError("output path is empty");
  std::error_code ec;
  if (fs::is_directory(final_path, ec)) throw InputError(final_path + ": output path is a directory");
  const fs::path dir = directory_of(final_path);
  if (!fs::is_directory(dir, ec))
    throw InputError(final_path + ": output directory " + dir.string() + " does not exist");
  AtomicOutput trial(final_path);  // creates and removes a temporary: can we write here?
}

std::ostream& AtomicOutput::stream() {
  if (!stream_) stream_ = std::make_unique<std::ostream>(buf_.get());
  return *stream_;
}

void AtomicOutput::throw_if_failed() const {
  const int err = buf_ ? buf_->error() : 0;
  if (err != 0) throw RuntimeFailure(final_ + ": cannot write: " + reason(err) + "; nothing was replaced");
  if (stream_ && stream_->fail()) throw RuntimeFailure(final_ + ": cannot write: the stream failed; nothing was replaced");
}

void AtomicOutput::commit() {
  if (committed_) return;
  if (stream_) stream_->flush();
  throw_if_failed();
  if (::fsync(fd_) != 0) {
    const int err = errno;
    throw RuntimeFailure(final_ + ": cannot write: " + reason(err) + " (while syncing to disk); nothing was replaced");
  }
  // Rename while the lock is still held, so no sweep takes the finished temporary.
  if (std::rename(temp_.c_str(), final_.c_str()) != 0) {
    const int err = errno;
    throw RuntimeFailure(final_ + ": cannot rename the temporary output into place: " + reason(err) +
                         (err == ENOENT ? " (was the output directory removed during the run?)" : ""));
  }
  committed_ = true;
  stream_.reset();
  buf_.reset();
  ::close(fd_);  // after fsync, close reports nothing new
  fd_ = -1;
  // Make the rename itself durable (best effort: some file systems refuse to sync a directory).
  const int dfd = ::open(directory_of(final_).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

void refuse_output_over_input(const std::string& output, const std::vector<std::string>& inputs,
                              const std::string& what) {
  std::error_code ec;
  const fs::path out = fs::weakly_canonical(fs::absolute(output, ec), ec);
  for (const auto& in : inputs) {
    if (in.empty()) continue;
    std::error_code ec2;
    const bool same_file = fs::exists(output, ec2) && fs::exists(in, ec2) && fs::equivalent(output, in, ec2);
    const fs::path inp = fs::weakly_canonical(fs::absolute(in, ec2), ec2);
    if (same_file || (!out.empty() && out == inp))
      throw InputError(what + " " + output + ": output path names an input file (" + in + "); refusing to overwrite it");
  }
}

double available_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  double kb = 0;
  std::string unit;
  while (in >> key >> kb >> unit) {
    if (key == "MemAvailable:") return kb * 1024.0;
  }
  return 8.0 * 1024 * 1024 * 1024;  // unknown: assume a modest machine
}

namespace {

double read_number_file(const std::string& path) {  // < 0 when missing, unreadable or "max"
  std::ifstream in(path);
  std::string text;
  if (!(in >> text) || text == "max") return -1;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  return end && *end == 0 && v >= 0 ? v : -1;
}

// A value of memory.stat ("key value" lines), or 0 when absent.
double stat_value(const std::string& path, const std::string& key) {
  std::ifstream in(path);
  std::string k;
  double v = 0;
  while (in >> k >> v)
    if (k == key) return v;
  return 0;
}

// This process's memory cgroup directories, innermost first, with each one's file names:
// cgroup v2 ("0::/path" in /proc/self/cgroup, under /sys/fs/cgroup: memory.max,
// memory.current) and cgroup v1's memory controller ("N:...memory...:/path", under
// /sys/fs/cgroup/memory: memory.limit_in_bytes, memory.usage_in_bytes). A container on a
// hybrid host (systemd's default before cgroup v2 alone) has its limit in v1 only.
struct CgroupFiles {
  std::filesystem::path dir, root;
  const char *limit, *usage, *inactive_file;
};
std::vector<CgroupFiles> cgroup_dirs() {
  std::vector<CgroupFiles> out;
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
    if (b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1), path = line.substr(b + 1);
    if (line.rfind("0::", 0) == 0)
      out.push_back({"/sys/fs/cgroup" + path, "/sys/fs/cgroup", "memory.max", "memory.current", "inactive_file"});
    else if (("," + controllers + ",").find(",memory,") != std::string::npos)
      out.push_back({"/sys/fs/cgroup/memory" + path, "/sys/fs/cgroup/memory", "memory.limit_in_bytes",
                     "memory.usage_in_bytes", "total_inactive_file"});
  }
  return out;
}

}  // namespace

std::vector<MemoryLimit> memory_limits() {
  std::vector<MemoryLimit> out;
  out.push_back({available_memory_bytes(), "machine's available memory of"});
  struct rlimit rl {};
  if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) {
    // The headroom: the limit less the address space this process already maps.
    std::ifstream statm("/proc/self/statm");
    double pages = 0;
    statm >> pages;
    double used = pages * double(sysconf(_SC_PAGESIZE));
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
    // Free chunks malloc already maps are reused without mapping more.
    used = std::max(0.0, used - double(mallinfo2().fordblks));
#endif
    out.push_back({std::max(0.0, double(rl.rlim_cur) - used),
                   "address-space limit (ulimit -v) of " + format_bytes(double(rl.rlim_cur)) + " less the " +
                       format_bytes(used) + " in use, that is", true});
  }
  // The innermost cgroup limit on the way up (a container's, a systemd slice's). Over it the
  // kernel does not fail an allocation: it kills the process, so this check is the only
  // clean way out. In use = the usage less the inactive page cache the kernel reclaims first
  // (a grid file just read is cached and charged to the cgroup).
  for (const CgroupFiles& cg : cgroup_dirs()) {
    bool found = false;
    for (std::filesystem::path dir = cg.dir; dir.string().size() >= cg.root.string().size(); dir = dir.parent_path()) {
      const double max = read_number_file((dir / cg.limit).string());
      if (max >= 0 && max < 0x1p60) {  // v1 writes "unlimited" as about 2^63
        const double usage = std::max(0.0, read_number_file((dir / cg.usage).string()));
        const double current = std::max(0.0, usage - stat_value((dir / "memory.stat").string(), cg.inactive_file));
        out.push_back({std::max(0.0, max - current), "cgroup memory limit (" + (dir / cg.limit).string() + ") of " +
                                                         format_bytes(max) + " less the " + format_bytes(current) +
                                                         " in use, that is", true});
        found = true;
        break;
      }
      if (dir == dir.parent_path() || dir == cg.root) break;
    }
    if (found) break;
  }
  return out;
}
void check_memory(double bytes, double limit_bytes, const std::string& what, const std::string& hint) {
  // The smallest of --max-memory and what the machine lets this process have.
  MemoryLimit least{std::numeric_limits<double>::infinity(), "", false};
  if (limit_bytes > 0) least = {limit_bytes, "--max-memory limit of", false};
  for (const MemoryLimit& m : memory_limits())
    if (m.bytes < least.bytes) least = m;
  if (!(bytes > least.bytes)) return;
  const std::string message = what + " would need about " + format_bytes(bytes) + " of memory, more than the " +
                              least.what + " " + format_bytes(least.bytes) + "; " + hint;
  // Over --max-memory or the machine's memory: an input error (exit 2); over a limit set on
  // this process (ulimit -v, a cgroup): a runtime failure (exit 3), as the allocation would be.
  if (least.runtime) throw RuntimeFailure(message);
  throw InputError(message);
}

double peak_memory_bytes() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return double(ru.ru_maxrss) * 1024.0;
}

double parse_memory_size(const std::string& text, const std::string& option) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  std::string suffix;
  for (const char* c = end ? end : ""; *c; ++c)
    if (*c != ' ') suffix += char(std::toupper(static_cast<unsigned char>(*c)));
  // K, M, G, T and KiB, MiB, ... are powers of 1024; KB, MB, GB, TB powers of 1000 (SI);
  // case does not matter.
  double scale = -1;
  const char* letters = "KMGT";
  if (suffix.empty() || suffix == "B") scale = 1;
  for (int i = 0; i < 4; ++i) {
    const std::string l(1, letters[i]);
    if (suffix == l || suffix == l + "IB") scale = std::pow(1024.0, i + 1);
    if (suffix == l + "B") scale = std::pow(1000.0, i + 1);
  }
  if (end == text.c_str() || scale < 0 || !(v > 0) || v > 1e18)
    throw InputError(option + " " + text + ": expected a positive size such as 512M, 4G, 2GB or 1.5GiB");
  return v * scale;
}

}  // namespace shaft
