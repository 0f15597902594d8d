// Content hashes of input files, recorded in outputs so that a result can be traced to the
// exact inputs that made it.
#pragma once

#include <string>

namespace shaft {

/// "sha256:<64 hex digits>" of the file's bytes. Throws InputError when it cannot be read.
std::string file_sha256(const std::string& path);

}  // namespace shaft
