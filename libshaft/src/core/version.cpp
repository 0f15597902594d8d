#include "shaft/core/version.h"

#include <OpenEXR/OpenEXRConfig.h>
#include <embree3/rtcore_config.h>
#include <openvdb/version.h>
#include <tbb/version.h>

namespace shaft {

std::string version() { return SHAFT_VERSION; }

std::string library_versions() {
  return std::string("OpenVDB ") + openvdb::getLibraryAbiVersionString() + ", OpenEXR " +
         OPENEXR_VERSION_STRING + ", Embree " + RTC_VERSION_STRING + ", TBB " + TBB_VERSION_STRING;
}

}  // namespace shaft
