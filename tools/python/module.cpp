// The `shaft` Python module (docs/python.md): the library's bake, grids, scenes and renders,
// in process. A front end like the tools: it parses nothing the library does not, and its
// errors are the library's, with the same one-line messages as the CLI.
#include <cstdlib>
#include <new>
#include <string>

#include "common.h"
#include "shaft/core/error.h"
#include "shaft/core/version.h"
#include "shaft/io/vdb_io.h"
#include "tool_common.h"

namespace shaft::python {

void bind_grids(py::module_& m);
void bind_scene(py::module_& m);
void bind_renderer(py::module_& m);

Exceptions& exceptions() {
  static Exceptions e;
  return e;
}

void raise_input_error(const std::string& message) {
  PyErr_SetString(exceptions().input_error, message.c_str());
  throw py::error_already_set();
}

Json to_json(const py::handle& value, const std::string& what) {
  const py::module_ json = py::module_::import("json");
  std::string text;
  try {
    text = py::cast<std::string>(json.attr("dumps")(value, py::arg("allow_nan") = false));
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_TypeError) || e.matches(PyExc_ValueError))
      raise_input_error(what + ": " + py::str(e.value()).cast<std::string>());
    throw;
  }
  return parse_json_text(text, what);
}

py::object from_json(const Json& value) {
  return py::module_::import("json").attr("loads")(value.dump());
}

std::string path_arg(const py::handle& value, const std::string& what) {
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  if (py::isinstance<py::bytes>(value)) return value.cast<std::string>();
  const py::module_ os = py::module_::import("os");
  if (py::isinstance(value, os.attr("PathLike"))) return py::str(os.attr("fspath")(value)).cast<std::string>();
  const std::string type = py::str(py::type::handle_of(value).attr("__name__")).cast<std::string>();
  if (py::hasattr(value, "read") || py::hasattr(value, "write")) {
    const bool closed = py::hasattr(value, "closed") && py::bool_(value.attr("closed"));
    throw py::type_error(what + ": expected a path (str or os.PathLike), found a" +
                         std::string(closed ? " closed" : "n open") + " file object (" + type +
                         "); pass its name instead");
  }
  throw py::type_error(what + ": expected a path (str or os.PathLike), found " + type);
}

int threads_arg(const py::handle& value) {
  if (value.is_none()) return 0;
  if (!py::isinstance<py::int_>(value) || py::isinstance<py::bool_>(value))
    throw py::type_error("threads: expected None (all cores) or a positive integer, found " +
                         py::str(py::type::handle_of(value).attr("__name__")).cast<std::string>());
  const long long n = value.cast<long long>();
  if (n < 1 || n > 4096)
    raise_input_error("threads " + std::to_string(n) + ": expected None (all cores) or a positive count");
  return int(n);
}

}  // namespace shaft::python

PYBIND11_MODULE(_shaft, m) {
  namespace sp = shaft::python;
  namespace py = pybind11;
  // shaft-render's heap: one malloc arena on transparent huge pages (tool::prefer_huge_pages),
  // set before the job threads exist so that they allocate from it. Without it a fresh
  // process's first frame loaded the default grids in about 0.4 s instead of 0.04 s (page
  // faults of the leaf buffers, in the job thread's own arena).
  // SHAFT_HEAP=system leaves the host process's malloc as it is.
  const char* heap = std::getenv("SHAFT_HEAP");
  const std::string heap_value = heap ? heap : "huge";
  if (heap_value != "huge" && heap_value != "system")
    throw py::import_error("SHAFT_HEAP: expected huge (the default) or system, found '" + heap_value + "'");
  if (heap_value == "huge") shaft::tool::prefer_huge_pages();
  m.doc() = "shaft: dust in a shaft of light (bake, grids, scenes, renders), in process";
  auto& e = sp::exceptions();
  e.error = PyErr_NewExceptionWithDoc("shaft.Error", "Base of the errors shaft raises on purpose.", PyExc_Exception,
                                      nullptr);
  {
    py::tuple bases = py::make_tuple(py::handle(e.error), py::handle(PyExc_ValueError));
    e.input_error = PyErr_NewExceptionWithDoc(
        "shaft.InputError", "The input is wrong (a file, a key, a value): exit code 2 of the tools.", bases.ptr(),
        nullptr);
  }
  {
    py::tuple bases = py::make_tuple(py::handle(e.error), py::handle(PyExc_RuntimeError));
    e.runtime_failure = PyErr_NewExceptionWithDoc(
        "shaft.RuntimeFailure", "The input was fine but the work failed (I/O, memory): exit code 3 of the tools.",
        bases.ptr(), nullptr);
  }
  e.cancelled = PyErr_NewExceptionWithDoc(
      "shaft.Cancelled", "The work was interrupted (Ctrl-C, or a progress callback raised): a KeyboardInterrupt.",
      PyExc_KeyboardInterrupt, nullptr);
  m.attr("Error") = py::handle(e.error);
  m.attr("InputError") = py::handle(e.input_error);
  m.attr("RuntimeFailure") = py::handle(e.runtime_failure);
  m.attr("Cancelled") = py::handle(e.cancelled);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const shaft::InputError& x) {
      PyErr_SetString(sp::exceptions().input_error, x.what());
    } catch (const shaft::RuntimeFailure& x) {
      PyErr_SetString(sp::exceptions().runtime_failure, x.what());
    } catch (const shaft::Cancelled& x) {
      PyErr_SetString(sp::exceptions().cancelled, x.what());
    } catch (const py::builtin_exception&) {
      throw;  // pybind11's own (TypeError, ...): its default translator
    } catch (const py::error_already_set&) {
      throw;
    } catch (const std::bad_alloc&) {
      throw;  // MemoryError
    } catch (const std::exception& x) {
      // As the tools: anything else the library lets through is a runtime failure (exit 3).
      PyErr_SetString(sp::exceptions().runtime_failure, x.what());
    }
  });
  m.attr("__version__") = shaft::version();
  m.def("library_versions", &shaft::library_versions, "The versions of shaft's libraries (as --version prints).");
  shaft::init_openvdb();
  sp::bind_grids(m);
  sp::bind_scene(m);
  sp::bind_renderer(m);
}
