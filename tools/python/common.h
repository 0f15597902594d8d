// Shared pieces of the `shaft` Python module: the exception types, JSON <-> Python,
// paths from Python objects, and the job runner that runs library work with the GIL
// released, on a TBB arena of a chosen size, with a Python progress callback and Ctrl-C.
#pragma once

#include <functional>
#include <string>

#include <pybind11/pybind11.h>

#include "shaft/core/params.h"
#include "shaft/core/progress.h"

namespace shaft::python {

namespace py = pybind11;

/// The module's exception types (created in module.cpp).
struct Exceptions {
  PyObject* error = nullptr;            ///< shaft.Error(Exception)
  PyObject* input_error = nullptr;      ///< shaft.InputError(Error, ValueError)
  PyObject* runtime_failure = nullptr;  ///< shaft.RuntimeFailure(Error, RuntimeError)
  PyObject* cancelled = nullptr;        ///< shaft.Cancelled(KeyboardInterrupt)
};
Exceptions& exceptions();

/// Raises shaft.InputError with `message` (throws py::error_already_set).
[[noreturn]] void raise_input_error(const std::string& message);

/// A Python object (dict, list, number, ...) as JSON, through Python's json module
/// (allow_nan=False: NaN and infinity are a ValueError). `what` names it in messages.
Json to_json(const py::handle& value, const std::string& what);
/// JSON as Python objects.
py::object from_json(const Json& value);

/// A path from a str, bytes or os.PathLike; a file object (open or closed) or anything
/// else is a TypeError naming `what`.
std::string path_arg(const py::handle& value, const std::string& what);

/// The thread count argument: None (all cores) or a positive integer.
int threads_arg(const py::handle& value);

/// Runs `work` on a worker thread with TBB limited to `threads` (0: all cores; a process-wide
/// limit while the work runs, as the tools' --threads), with the GIL released. The calling thread waits, waking every 20 ms to run Python's signal
/// handlers (Ctrl-C: KeyboardInterrupt cancels the work through the library's cancel flag,
/// and shaft.Cancelled is raised) and to call `callback(phase, done, total)` at most 10
/// times a second. An exception from the callback cancels the work and is re-raised.
/// Library exceptions from `work` are re-thrown here (the module's translator maps them).
/// `render`: the work renders (it runs on the process's render thread, else on its bake
/// thread: each thread's floating-point mode is that of the tool's main thread, job.cpp).
void run_job(int threads, const py::object& callback, const std::function<void(Progress&)>& work, bool render);

}  // namespace shaft::python
