#include "shaft/core/output_file.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"

namespace fs = std::filesystem;

namespace shaft {

AtomicOutput::AtomicOutput(std::string final_path) : final_(std::move(final_path)) {
  if (final_.empty()) throw InputError("output path is empty");
  const fs::path p(final_);
  std::error_code ec;
  if (fs::is_directory(p, ec)) throw InputError(final_ + ": output path is a directory");
  const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) throw InputError(final_ + ": output directory " + dir.string() + " does not exist");
  if (access(dir.c_str(), W_OK) != 0) throw InputError(final_ + ": output directory " + dir.string() + " is not writable");
  // A hidden temporary in the same directory, so rename() stays on one file system.
  temp_ = (dir / ("." + p.filename().string() + ".tmp-" + std::to_string(getpid()))).string();
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) std::remove(temp_.c_str());
}

void AtomicOutput::commit() {
  if (std::rename(temp_.c_str(), final_.c_str()) != 0)
    throw RuntimeFailure(final_ + ": cannot rename temporary output into place: " + std::strerror(errno));
  committed_ = true;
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

void check_memory(double bytes, double limit_bytes, const std::string& what, const std::string& hint) {
  const bool explicit_limit = limit_bytes > 0;
  const double limit = explicit_limit ? limit_bytes : available_memory_bytes();
  if (bytes > limit)
    throw InputError(what + " would need about " + format_bytes(bytes) + " of memory, more than the " +
                     (explicit_limit ? "--max-memory limit of " : "machine's available ") + format_bytes(limit) +
                     "; " + hint);
}

double peak_memory_bytes() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return double(ru.ru_maxrss) * 1024.0;
}

}  // namespace shaft
