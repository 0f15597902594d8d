// Versions of shaft and of the libraries it was built with, for metadata and --version.
#pragma once

#include <string>

namespace shaft {

/// "0.1.0".
std::string version();
/// "OpenVDB 10.0.1, OpenEXR 3.1.5, Embree 3.13.5, TBB 2021.8.0".
std::string library_versions();

}  // namespace shaft
