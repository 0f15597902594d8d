#include "tool_common.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <exception>
#include <new>

#if defined(__GLIBC__)
#include <malloc.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>
#endif

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "shaft/core/error.h"
#include "shaft/core/progress.h"

namespace shaft::tool {
namespace {

extern "C" void on_signal(int) { request_cancel(); }

#if defined(__GLIBC__) && defined(MADV_HUGEPAGE) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
bool huge_heap_on = false;  // prefer_huge_pages() marked the brk heap

// malloc(bytes) from the brk heap: mmap off for this one allocation, then glibc's default
// back. False when malloc would not take the setting (nothing allocated).
bool brk_malloc(size_t bytes, void*& block) {
  if (mallopt(M_MMAP_MAX, 0) != 1) return false;
  block = std::malloc(bytes);
  mallopt(M_MMAP_MAX, 65536);  // glibc's default
  return true;
}

// Marks the heap from `block`'s first whole page to its top MADV_HUGEPAGE, when the block
// came from the brk heap (that span is at most `max_span`; not a fallback mapping elsewhere).
bool mark_huge_to_top(const void* block, uint64_t max_span) {
  const uintptr_t page = uintptr_t(sysconf(_SC_PAGESIZE));
  const uintptr_t lo = (uintptr_t(block) + page - 1) & ~(page - 1);
  const uintptr_t hi = uintptr_t(sbrk(0));
  if (!(hi > lo && hi - lo <= max_span)) return false;
  madvise(reinterpret_cast<void*>(lo), size_t(hi - lo), MADV_HUGEPAGE);
  return true;
}
#endif

// Memory kept back for destructors that allocate while an exception unwinds. OpenVDB's
// Tree::clear() (every tree's destructor) allocates node lists; when a read runs out of
// memory (bad_alloc under `ulimit -v` / `prlimit --as`), the half-read tree is destroyed during
// the unwinding, that allocation fails too and the second throw from a destructor was
// std::terminate (SIGABRT) instead of exit 3. The new-handler hands these blocks back one at
// a time to an allocation made while this thread unwinds (then operator new retries), and
// fails any other allocation as usual. Never touched: address space, not resident memory.
constexpr int kReserveBlocks = 4;
constexpr size_t kReserveBlockBytes = size_t(16) << 20;
std::atomic<void*> reserve[kReserveBlocks] = {};

void* reserve_block() {
#if defined(__GLIBC__)
  void* p = mmap(nullptr, kReserveBlockBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  return p == MAP_FAILED ? nullptr : p;
#else
  return std::malloc(kReserveBlockBytes);
#endif
}

void release_block(void* p) {
#if defined(__GLIBC__)
  munmap(p, kReserveBlockBytes);
#else
  std::free(p);
#endif
}

void on_out_of_memory() {
  if (std::uncaught_exceptions() > 0)
    for (auto& block : reserve)
      if (void* p = block.exchange(nullptr)) {
        release_block(p);
        return;  // operator new retries
      }
  throw std::bad_alloc();
}

}  // namespace

int run(const char* tool, const std::function<int()>& body) {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  // Over a file size limit (ulimit -f, set by some schedulers) write() fails with EFBIG
  // and the output's writer reports it; the default SIGXFSZ would kill without a word.
  std::signal(SIGXFSZ, SIG_IGN);
  for (auto& block : reserve)
    if (!block.load()) block.store(reserve_block());
  std::set_new_handler(on_out_of_memory);
  try {
    return body();
  } catch (const Cancelled&) {
    std::fprintf(stderr, "\n%s: interrupted; no output written\n", tool);
    return kExitInterrupted;
  } catch (const InputError& e) {
    std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
    return kExitBadInput;
  } catch (const RuntimeFailure& e) {
    std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
    return kExitRuntimeFailure;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: error: out of memory\n", tool);
    return kExitRuntimeFailure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
    return kExitRuntimeFailure;
  }
}

std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv, const char* tool) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    throw InputError(std::string(e.what()) + " (see " + tool + " --help)");
  }
  return std::nullopt;
}

std::function<void(const std::string&)> stderr_messages(const char* tool) {
  return [tool](const std::string& line) {
    if (!line.empty() && line[0] == ' ') std::fprintf(stderr, "%s\n", line.c_str());
    else std::fprintf(stderr, "%s: %s\n", tool, line.c_str());
  };
}

ThreadLimit::ThreadLimit(int threads) {
  if (threads < 0) throw InputError("--threads " + std::to_string(threads) + ": expected 0 (all cores) or a positive count");
  if (threads > 0)
    control_ = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, size_t(threads));
}

ThreadLimit::~ThreadLimit() = default;

int end_process(int code) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return code;
#else
  std::fflush(nullptr);
  std::_Exit(code);
#endif
}

void prefer_huge_pages() {
#if defined(__GLIBC__) && defined(MADV_HUGEPAGE) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  // One arena for all threads (measured: the load 0.139 -> 0.123 s, median of 5, the march
  // unchanged: it allocates almost nothing; and no per-thread fragmentation over frames).
  mallopt(M_ARENA_MAX, 1);
  constexpr size_t kPad = size_t(512) << 20, kMmapThreshold = size_t(32) << 20;
  // glibc's sysmalloc grows the brk heap by the request plus M_TOP_PAD: with mmap off for one
  // allocation, that reserves the pad now, and the heap's VMA (one mapping, extended in
  // place) gets MADV_HUGEPAGE; later blocks are carved from it. Virtual memory only: pages
  // are backed as they are touched. free() trims the top back to the pad, no further.
  // Under an address-space limit (ulimit -v, set by some schedulers) the pad would count
  // against it: leave malloc as it is.
  struct rlimit as {};
  if (getrlimit(RLIMIT_AS, &as) != 0 || as.rlim_cur != RLIM_INFINITY) return;
  void* probe = nullptr;
  if (mallopt(M_TOP_PAD, int(kPad)) != 1 || !brk_malloc(size_t(1) << 20, probe)) return;
  mallopt(M_MMAP_THRESHOLD, int(kMmapThreshold));
  if (!probe) return;
  huge_heap_on = mark_huge_to_top(probe, 2 * kPad);
  std::free(probe);
#endif
}

void ready_heap(uint64_t bytes) {
#if defined(__GLIBC__) && defined(MADV_HUGEPAGE) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  // The heap grows past the pad in new mappings that the kernel does not merge with the
  // huge-page one (their flags differ): a grid larger than the pad faulted in 4 KiB pages
  // beyond its first 512 MiB. So take `bytes` from the brk heap in one block now (growing
  // it in one step when its top holds less), mark the block, fault it in, and give it back
  // with trimming off: the grid's leaf buffers are then carved from resident huge pages.
  // The caller checked `bytes` against the memory limits: faulting them in early holds no
  // more than the load itself will.
  if (!huge_heap_on || bytes < (uint64_t(64) << 20) || bytes > (uint64_t(1) << 40)) return;
  void* raw = nullptr;
  if (mallopt(M_TRIM_THRESHOLD, -1) != 1 || !brk_malloc(size_t(bytes), raw)) return;
  if (!raw) return;  // no room (strict overcommit): malloc as it was
  char* block = static_cast<char*>(raw);
  const size_t page = size_t(sysconf(_SC_PAGESIZE));
  if (mark_huge_to_top(block, bytes + (uint64_t(1) << 30))) {
    // One write a page, 32 MiB a task: the kernel zeroes the pages on the workers.
    constexpr size_t kChunk = size_t(32) << 20;
    const size_t n = size_t(bytes);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, (n + kChunk - 1) / kChunk, 1), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t c = r.begin(); c < r.end(); ++c)
        for (size_t at = c * kChunk; at < std::min(n, (c + 1) * kChunk); at += page)
          reinterpret_cast<volatile char*>(block)[at] = 0;
    });
  }
  std::free(block);
#else
  (void)bytes;
#endif
}

int print_schema(const SchemaNode& node, const std::string& id, const std::string& title) {
  std::printf("%s\n", json_schema_document(node, id, title).dump(1).c_str());
  return kExitOk;
}

}  // namespace shaft::tool
