// What every shaft tool shares: one place that maps errors to exit codes, signal handling,
// thread-count control, and the progress reporter on stderr.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <tbb/global_control.h>

#include "shaft/core/schema.h"

namespace shaft::tool {

/// Runs `body` and returns the process exit code. Errors are printed as one line
/// "TOOL: error: MESSAGE" on stderr: InputError → 2, RuntimeFailure → 3, Cancelled → 130,
/// anything else → 3. SIGINT and SIGTERM request cancellation while `body` runs.
int run(const char* tool, const std::function<int()>& body);

/// Parses the command line. Returns an exit code when the run is over (--help, --version),
/// nothing when the tool should go on; a parse error becomes an InputError with a hint.
std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv, const char* tool);

/// Prints a library job's lines (core/progress.h MessageSink) on stderr as "TOOL: LINE";
/// a line that starts with a space (a summary's row) as it is.
std::function<void(const std::string&)> stderr_messages(const char* tool);

/// `--schema`: prints the JSON Schema 2020-12 document of `node` to stdout; returns kExitOk.
int print_schema(const SchemaNode& node, const std::string& id, const std::string& title);

/// Limits TBB to `threads` workers for the rest of the process (0: all cores).
class ThreadLimit {
 public:
  explicit ThreadLimit(int threads);
  ~ThreadLimit();

 private:
  std::unique_ptr<tbb::global_control> control_;
};

/// Large grids load with far fewer page faults on transparent huge pages: makes the main
/// malloc arena (glibc's brk heap) take huge pages (madvise MADV_HUGEPAGE over a 512 MiB
/// top pad reserved now) and serves blocks up to 32 MiB from it, as glibc's
/// glibc.malloc.hugetlb=1 tunable does for the whole process. No effect on other C
/// libraries, under sanitizers, under an address-space limit (ulimit -v), or where the
/// kernel gives no huge pages. Every thread allocates from that one arena (M_ARENA_MAX 1):
/// the direction grid, read on a TBB worker, lands on huge pages too, and a long --frames
/// run does not leave a freed grid's worth of memory behind in each thread's own arena.
void prefer_huge_pages();

/// After prefer_huge_pages(), right before the grids are read (their memory checked):
/// grows the huge-page heap to hold `bytes` more, so that a grid larger than the pad lands
/// on huge pages too, and faults those pages in on every TBB worker (the kernel zeroes
/// each page at its first touch: 65 % of a 1e9-voxel load, serial in the reader). No
/// effect where prefer_huge_pages() had none or the heap cannot grow in place.
void ready_heap(uint64_t bytes);

/// Ends the process with `code` once every output is committed: stdio flushed, then _Exit,
/// skipping the static destructors (TBB's scheduler, OpenEXR's pool and OpenVDB's registries
/// tear down for ~20 ms on this machine, which a 1 s preview notices). Under ASan/TSan it
/// returns `code` instead, so that the leak check at exit still runs.
int end_process(int code);

}  // namespace shaft::tool
