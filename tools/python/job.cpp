#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>

#include <tbb/task_arena.h>

#include "common.h"
#include "shaft/core/error.h"

namespace shaft::python {
namespace {

// Progress as the library reports it (from any thread), read by the waiting Python thread.
class JobProgress : public Progress {
 public:
  void begin(const std::string& phase, uint64_t total) override {
    std::lock_guard<std::mutex> lock(mutex_);
    phase_ = phase;
    total_ = total;
    done_ = 0;
    ++changes_;
  }
  void advance(uint64_t n) override {
    done_ += n;
    ++changes_;
  }
  void end() override {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = total_.load();
    ++changes_;
  }
  struct Snapshot {
    std::string phase;
    uint64_t done = 0, total = 0, changes = 0;
  };
  Snapshot snapshot() {
    std::lock_guard<std::mutex> lock(mutex_);
    return {phase_, done_.load(), total_.load(), changes_.load()};
  }

 private:
  std::mutex mutex_;
  std::string phase_;
  std::atomic<uint64_t> done_{0}, total_{0}, changes_{0};
};

// A pending Python exception, held (with the GIL) until the work has stopped.
struct PendingError {
  PyObject *type = nullptr, *value = nullptr, *trace = nullptr;
  bool set() const { return type != nullptr; }
  void fetch() { PyErr_Fetch(&type, &value, &trace); }
  [[noreturn]] void raise() {
    // Ctrl-C through Python's default handler: the KeyboardInterrupt becomes shaft.Cancelled
    // (a KeyboardInterrupt too) saying what was stopped. Other exceptions (a callback's, a
    // custom SIGINT handler's) go up as they were raised.
    if (PyErr_GivenExceptionMatches(type, PyExc_KeyboardInterrupt) &&
        !PyErr_GivenExceptionMatches(type, exceptions().cancelled)) {
      Py_XDECREF(type);
      Py_XDECREF(value);
      Py_XDECREF(trace);
      PyErr_SetString(exceptions().cancelled, "interrupted");
    } else {
      PyErr_Restore(type, value, trace);
    }
    type = value = trace = nullptr;
    throw py::error_already_set();
  }
};

}  // namespace

void run_job(int threads, const py::object& callback, const std::function<void(Progress&)>& work) {
  using clock = std::chrono::steady_clock;
  JobProgress progress;
  std::mutex mutex;
  std::condition_variable done_cv;
  bool finished = false;
  std::exception_ptr error;
  reset_cancel();
  std::thread worker([&] {
    try {
      if (threads > 0) {
        tbb::task_arena arena(threads);
        arena.execute([&] { work(progress); });
      } else {
        work(progress);
      }
    } catch (...) {
      error = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(mutex);
      finished = true;
    }
    done_cv.notify_all();
  });
  PendingError pending;
  uint64_t reported = 0;
  auto last_call = clock::now() - std::chrono::seconds(1);
  auto report = [&](bool final) {
    if (callback.is_none() || pending.set()) return;
    const JobProgress::Snapshot s = progress.snapshot();
    if (s.changes == reported || s.phase.empty()) return;
    if (!final && clock::now() - last_call < std::chrono::milliseconds(100)) return;
    reported = s.changes;
    last_call = clock::now();
    try {
      callback(s.phase, s.done, s.total);
    } catch (py::error_already_set& e) {
      e.restore();
      pending.fetch();
      request_cancel();
    }
  };
  for (;;) {
    {
      py::gil_scoped_release release;
      std::unique_lock<std::mutex> lock(mutex);
      done_cv.wait_for(lock, std::chrono::milliseconds(20), [&] { return finished; });
      if (finished) break;
    }
    // Signal handlers run in the main thread only; elsewhere this returns 0.
    if (!pending.set() && PyErr_CheckSignals() != 0) {
      pending.fetch();
      request_cancel();
    }
    report(false);
  }
  {
    py::gil_scoped_release release;
    worker.join();
  }
  reset_cancel();
  if (pending.set()) pending.raise();
  if (error) std::rethrow_exception(error);
  report(true);
  if (pending.set()) pending.raise();
}

}  // namespace shaft::python
