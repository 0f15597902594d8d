#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>

#include <memory>

#include <tbb/global_control.h>

#include "common.h"
#include "shaft/core/error.h"
#include "shaft/render/geometry.h"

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

// The two threads the jobs of the process run on, renders on one and bakes on the other,
// as every frame of a shaft-render (or shaft-bake) process runs on its main thread. Not a
// thread per job: the floating-point mode of a
// thread in TBB's arena is set by the libraries' arena observers when it enters (Embree
// flushes denormals to zero there), so a fresh thread per job would march with another
// mode than the last one and tiny values (1e-45 against 0) would differ between renders
// and from shaft-render's; and a bake on the render thread would not be shaft-bake's.
class JobThread {
 public:
  /// The thread of renders (an Embree device is made there first, as shaft-render makes
  /// its geometry first) or of bakes (none, as in shaft-bake). Never destroyed: they
  /// outlive the interpreter's exit.
  static JobThread& get(bool render) {
    static JobThread* r = new JobThread(true);
    static JobThread* b = new JobThread(false);
    return render ? *r : *b;
  }
  void post(std::function<void()> f) {
    std::lock_guard<std::mutex> lock(mutex_);
    task_ = std::move(f);
    cv_.notify_all();
  }

 private:
  explicit JobThread(bool render) { std::thread([this, render] { loop(render); }).detach(); }
  [[noreturn]] void loop(bool render) {
    // As in shaft-render, where the Embree geometry is built before any parallel work: an
    // Embree device exists (and is kept) before this thread first enters TBB's arena, so the
    // thread and TBB's workers run every job with the mode Embree's observer sets (denormals
    // flushed), whatever the first job is (a bake would otherwise enter the arena first).
    if (render) {
      try {
        static const Geometry* keep = new Geometry(std::vector<GeometryItem>{});
        (void)keep;
      } catch (...) {
      }
    }
    for (;;) {
      std::function<void()> f;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return bool(task_); });
        f = std::move(task_);
        task_ = nullptr;
      }
      f();
    }
  }
  std::mutex mutex_;
  std::condition_variable cv_;
  std::function<void()> task_;
};

}  // namespace

void run_job(int threads, const py::object& callback, const std::function<void(Progress&)>& work, bool render) {
  using clock = std::chrono::steady_clock;
  // One job at a time in the process (they share the job thread and the cancel flag); a
  // job started from a progress callback of another would wait for itself.
  static thread_local bool in_job = false;
  if (in_job) throw py::value_error("shaft: a bake or render is running in this thread (called from its progress callback?)");
  static std::mutex busy;
  std::unique_lock<std::mutex> slot(busy, std::defer_lock);
  {
    py::gil_scoped_release release;
    slot.lock();
  }
  in_job = true;
  struct Leave {
    ~Leave() { in_job = false; }
  } leave;
  JobProgress progress;
  std::mutex mutex;
  std::condition_variable done_cv;
  bool finished = false;
  std::exception_ptr error;
  reset_cancel();
  JobThread::get(render).post([&] {
    try {
      // The thread count as the tools set it (tool::ThreadLimit): a limit on TBB's arena
      // while the job runs.
      std::unique_ptr<tbb::global_control> limit;
      if (threads > 0)
        limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, size_t(threads));
      work(progress);
    } catch (...) {
      error = std::current_exception();
    }
    std::lock_guard<std::mutex> lock(mutex);
    finished = true;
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
  reset_cancel();
  if (pending.set()) pending.raise();
  if (error) std::rethrow_exception(error);
  report(true);
  if (pending.set()) pending.raise();
}

}  // namespace shaft::python
