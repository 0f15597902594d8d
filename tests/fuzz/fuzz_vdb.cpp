// libFuzzer target: loading .vdb files the way both tools do (grid listing, then reading
// and validating a float grid). Any bytes must end in grids or an InputError.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/dev/shm/shaft-fuzz-" + std::to_string(getpid()) + ".vdb";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    (void)shaft::read_grid_infos(path);
    (void)shaft::read_float_grid(path, "density");
  } catch (const shaft::InputError&) {
  }
  return 0;
}
