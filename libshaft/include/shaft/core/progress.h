// Progress and cancellation: the library reports through a Progress object that the tool
// wires to a terminal or log line; it never prints itself (docs/architecture.md).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>

namespace shaft {

/// Asks every running job to stop (async-signal-safe: a lock-free atomic store).
void request_cancel();
/// True once request_cancel() was called.
bool cancel_requested();
/// Clears the request (for tests that run several jobs in one process).
void reset_cancel();

/// The callback interface. Calls may come from any thread; implementations are thread-safe.
class Progress {
 public:
  virtual ~Progress() = default;
  /// A new phase of `total` work units begins ("baking", "rendering").
  virtual void begin(const std::string& /*phase*/, uint64_t /*total*/) {}
  /// `n` more units are done.
  virtual void advance(uint64_t /*n*/) {}
  /// The phase ended.
  virtual void end() {}
  /// Throws Cancelled when a stop was requested; long loops call it between work items.
  void check_cancel() const;
};

/// The progress that shows nothing (the library's default).
Progress& null_progress();

/// A progress line on a stream: on a terminal it redraws one line (at most 10 times a
/// second); otherwise (a log file) it prints a line every `log_step_percent`. Both show
/// the percentage, elapsed and estimated remaining time.
class StreamProgress : public Progress {
 public:
  explicit StreamProgress(std::FILE* stream, bool quiet = false, int log_step_percent = 10);
  void begin(const std::string& phase, uint64_t total) override;
  void advance(uint64_t n) override;
  void end() override;

 private:
  void draw(uint64_t done, bool final);

  std::FILE* stream_;
  bool quiet_;
  bool tty_;
  int log_step_;
  std::string phase_;
  uint64_t total_ = 0;
  std::atomic<uint64_t> done_{0};
  std::mutex mutex_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  int last_logged_ = -1;
};

/// Where a job's lines for the user go (a report, a note, a warning): one line per call,
/// without the tool's name or a newline; the tool prints them. A line that starts with a
/// space continues the one before (a summary's rows). Called from the thread that runs the
/// job.
using MessageSink = std::function<void(const std::string& line)>;

/// "1.2 s", "3 min 4 s", "2 h 5 min".
std::string format_duration(double seconds);
/// printf into a string of any length.
std::string format_text(const char* format, ...) __attribute__((format(printf, 1, 2)));

/// "12.3 MiB".
std::string format_bytes(double bytes);

}  // namespace shaft
