// Safe outputs: write to a temporary name beside the target, check the write, sync it to
// disk and rename it onto the target, so that a failed, full, killed or overlapping run
// never leaves a partial file where an output belongs and a failure never passes for
// success. Every writer of a file the user asked for (VDB, EXR, PNG, tiles, merges,
// sequences) goes through AtomicOutput.
#pragma once

#include <memory>
#include <ostream>
#include <string>
#include <vector>

namespace shaft {

/// A pending output.
///
/// The constructor creates the temporary `.NAME.tmp-shaft-PID-RANDOM` beside NAME
/// (hidden, and never ending in the output's extension, so globs and loaders do not take
/// it for an output), holds an exclusive flock on it while the writer lives, and first
/// removes stale temporaries of the same NAME left by killed runs (the ones whose lock is
/// free). Write through stream(): its buffer records the first failed write (ENOSPC,
/// EFBIG, EIO). commit() flushes, checks that every byte reached the file, fsyncs, closes
/// and renames onto NAME (atomic on POSIX: concurrent writers leave one complete file),
/// then fsyncs the directory. Destruction without commit() removes the temporary.
class AtomicOutput {
 public:
  /// Throws RuntimeFailure when the temporary cannot be created (directory missing,
  /// read-only, full): at write time these are failures of the run, exit 3.
  explicit AtomicOutput(std::string final_path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  /// Before long work: InputError when the directory does not exist or the path is a
  /// directory (bad input, exit 2); RuntimeFailure when a file cannot be created there
  /// (read-only, permissions, full: exit 3). Creates and removes a temporary to find out.
  static void probe(const std::string& final_path);

  /// The temporary's stream (binary, seekable). Writers must use it, not temp_path().
  std::ostream& stream();
  /// For libraries that insist on a file name. Their write errors are theirs to detect:
  /// commit() can only sync what reached the file.
  const std::string& temp_path() const { return temp_; }
  const std::string& final_path() const { return final_; }
  /// Throws RuntimeFailure "NAME: cannot write: REASON" if a write through stream() has
  /// failed. Writers call it when their library reports an error, for the real reason.
  void throw_if_failed() const;
  /// Flush, check, fsync, close, rename. Throws RuntimeFailure; the target is untouched then.
  void commit();

  /// The prefix of NAME's temporaries (".NAME.tmp-shaft-", NAME shortened to fit NAME_MAX).
  static std::string temp_prefix(const std::string& final_path);

 private:
  class Buffer;
  std::string final_;
  std::string temp_;
  int fd_ = -1;
  std::unique_ptr<Buffer> buf_;
  std::unique_ptr<std::ostream> stream_;
  bool committed_ = false;
};

/// Removes stale temporaries of `final_path` (killed runs: lock free). Returns how many.
/// The constructor calls it; exposed for tests.
int remove_stale_temporaries(const std::string& final_path);

/// Throws InputError when `output` names the same file as any of `inputs`
/// (after resolving links and relative paths). `what` names the option ("-o").
void refuse_output_over_input(const std::string& output, const std::vector<std::string>& inputs,
                              const std::string& what);

/// Memory the machine can still give (MemAvailable from /proc/meminfo), in bytes.
double available_memory_bytes();

/// A limit on this process's memory: bytes it may still allocate, and a name for messages.
struct MemoryLimit {
  double bytes = 0;
  std::string what;
  bool runtime = false;  ///< a limit set on the process (ulimit -v, cgroup): over it is exit 3
};
/// What the machine lets this process still allocate: MemAvailable, the address-space
/// limit (RLIMIT_AS, `ulimit -v`, `prlimit --as`) less the address space already mapped,
/// and the innermost memory cgroup limit (v2 memory.max, or v1 memory.limit_in_bytes) less
/// what the cgroup uses beyond its reclaimable page cache (when set).
std::vector<MemoryLimit> memory_limits();

/// Checks `bytes` against the smallest of `limit_bytes` (--max-memory; ≤ 0: none) and
/// memory_limits(). Over `limit_bytes` or the machine's available memory: InputError
/// (exit 2, as before); over the address-space or cgroup limit: RuntimeFailure (exit 3, as the
/// allocation failing under it would be). The message names `what`, both sizes and the limit; `hint`
/// says how to need less.
void check_memory(double bytes, double limit_bytes, const std::string& what,
                  const std::string& hint = "reduce the domain or raise voxel_size");

/// Parses a size such as "512M", "2G", "1.5GiB" or a plain byte count (`--max-memory`);
/// throws InputError naming `option`.
double parse_memory_size(const std::string& text, const std::string& option);

/// Peak resident memory of this process so far, in bytes.
double peak_memory_bytes();

}  // namespace shaft
