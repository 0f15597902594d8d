// Safe outputs: write to a temporary name beside the target, rename on success, so a
// failed or interrupted run leaves the previous output untouched and no partial file.
#pragma once

#include <string>
#include <vector>

namespace shaft {

/// A pending output. Write to temp_path(); commit() renames it onto the final path.
/// Destruction without commit() removes the temporary file.
class AtomicOutput {
 public:
  /// Checks that the directory exists and is writable; throws InputError if not.
  explicit AtomicOutput(std::string final_path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::string& temp_path() const { return temp_; }
  const std::string& final_path() const { return final_; }
  /// Renames the temporary onto the final path (atomic on POSIX). Throws RuntimeFailure.
  void commit();

 private:
  std::string final_;
  std::string temp_;
  bool committed_ = false;
};

/// Throws InputError when `output` names the same file as any of `inputs`
/// (after resolving links and relative paths). `what` names the option ("-o").
void refuse_output_over_input(const std::string& output, const std::vector<std::string>& inputs,
                              const std::string& what);

/// Memory the machine can still give (MemAvailable from /proc/meminfo), in bytes.
double available_memory_bytes();

/// Throws InputError naming `what` and both sizes when `bytes` exceeds `limit_bytes`
/// (limit ≤ 0: the machine's available memory); `hint` says how to need less.
void check_memory(double bytes, double limit_bytes, const std::string& what,
                  const std::string& hint = "reduce the domain or raise voxel_size");

/// Peak resident memory of this process so far, in bytes.
double peak_memory_bytes();

}  // namespace shaft
