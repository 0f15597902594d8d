// Typed errors: two channels, the user's input (exit 2) and the work (exit 3). The library
// throws these and never prints or exits; the tools map them to exit codes in one place
// (tools/common/tool_common.cpp).
#pragma once

#include <stdexcept>
#include <string>

namespace shaft {

/// Base of every error the library throws on purpose.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The user's input is wrong: a file, a key, a value, an option. Exit code 2.
class InputError : public Error {
 public:
  using Error::Error;
};

/// The input was fine but the work failed: I/O, memory, a library error. Exit code 3.
class RuntimeFailure : public Error {
 public:
  using Error::Error;
};

/// The run was interrupted (SIGINT/SIGTERM, or a progress callback asked to stop). Exit 130.
class Cancelled : public Error {
 public:
  Cancelled() : Error("interrupted") {}
};

/// Documented exit codes of every shaft tool.
enum ExitCode : int {
  kExitOk = 0,
  kExitBadInput = 2,
  kExitRuntimeFailure = 3,
  kExitInterrupted = 130,
};

}  // namespace shaft
