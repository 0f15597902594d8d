#include "shaft/core/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdarg>
#include <vector>

#include "shaft/core/error.h"

namespace shaft {
namespace {
std::atomic<bool> g_cancel{false};
static_assert(std::atomic<bool>::is_always_lock_free, "cancel flag must be signal-safe");
}  // namespace

std::string format_text(const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list again;
  va_copy(again, args);
  const int n = std::vsnprintf(nullptr, 0, format, args);
  va_end(args);
  std::string out;
  if (n > 0) {
    std::vector<char> buf(size_t(n) + 1);
    std::vsnprintf(buf.data(), buf.size(), format, again);
    out.assign(buf.data(), size_t(n));
  }
  va_end(again);
  return out;
}

void request_cancel() { g_cancel.store(true, std::memory_order_relaxed); }
bool cancel_requested() { return g_cancel.load(std::memory_order_relaxed); }
void reset_cancel() { g_cancel.store(false, std::memory_order_relaxed); }

void Progress::check_cancel() const {
  if (cancel_requested()) throw Cancelled();
}

Progress& null_progress() {
  static Progress p;
  return p;
}

std::string format_duration(double s) {
  char buf[64];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%.1f s", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof buf, "%d min %02d s", int(s / 60), int(std::fmod(s, 60)));
  } else {
    std::snprintf(buf, sizeof buf, "%d h %02d min", int(s / 3600), int(std::fmod(s, 3600) / 60));
  }
  return buf;
}

std::string format_bytes(double b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB"};
  int u = 0;
  while (b >= 1024 && u < 5) {
    b /= 1024;
    ++u;
  }
  char buf[64];
  std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.1f %s", b, units[u]);
  return buf;
}

StreamProgress::StreamProgress(std::FILE* stream, bool quiet, int log_step_percent)
    : stream_(stream), quiet_(quiet), tty_(stream && isatty(fileno(stream))),
      log_step_(log_step_percent > 0 ? log_step_percent : 10) {}

void StreamProgress::begin(const std::string& phase, uint64_t total) {
  std::lock_guard<std::mutex> lock(mutex_);
  phase_ = phase;
  total_ = total;
  done_ = 0;
  last_logged_ = -1;
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

void StreamProgress::advance(uint64_t n) {
  const uint64_t done = done_.fetch_add(n, std::memory_order_relaxed) + n;
  if (quiet_ || !stream_) return;
  std::unique_lock<std::mutex> lock(mutex_, std::try_to_lock);
  if (lock.owns_lock()) draw(done, false);
}

void StreamProgress::end() {
  if (quiet_ || !stream_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  draw(total_, true);
}

void StreamProgress::draw(uint64_t done, bool final) {
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = total_ ? std::min(1.0, double(done) / double(total_)) : 1.0;
  const int percent = int(frac * 100.0);
  // Short phases stay silent: nothing is drawn before half a second has passed.
  if (elapsed < 0.5 && last_logged_ < 0) return;
  if (tty_) {
    if (!final && now - last_draw_ < std::chrono::milliseconds(100)) return;
  } else {
    const int bucket = percent / log_step_;
    if (!final && bucket == last_logged_ / log_step_ && last_logged_ >= 0) return;
    if (final && last_logged_ == 100) return;
  }
  last_draw_ = now;
  last_logged_ = percent;
  const double remaining = frac > 0 ? elapsed * (1.0 - frac) / frac : NAN;
  if (tty_) {
    std::fprintf(stream_, "\r%s: %3d%%  elapsed %s  remaining %s\033[K%s", phase_.c_str(), percent,
                 format_duration(elapsed).c_str(), final ? "0.0 s" : format_duration(remaining).c_str(),
                 final ? "\n" : "");
  } else {
    std::fprintf(stream_, "%s: %3d%%  elapsed %s  remaining %s\n", phase_.c_str(), percent,
                 format_duration(elapsed).c_str(), final ? "0.0 s" : format_duration(remaining).c_str());
  }
  std::fflush(stream_);
}

}  // namespace shaft
