// libFuzzer target: the small parsers of sequences and farms, and keyframe evaluation.
// The first byte picks the parser, the rest is its text:
//   'f'  a --frames list (parse_frames) and '#' file-name patterns (frame_path);
//   'r'  a --region "X0,Y0,X1,Y1" and 't' a --tile "I/N" on a frame whose size is taken
//        from the next two bytes (1..256 each);
//   else a scene with `keys` (parse_scene), evaluated at a few frames (apply_keys).
// Any input must end in a result or an InputError (never a crash, hang or other exception),
// and an accepted result must be usable: frames in range and distinct, regions inside the
// frame, keyed cameras and lights finite with unit directions and a fov in (0, 180).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "specs_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    shaft_fuzz::run_specs(std::string(reinterpret_cast<const char*>(data), size));
  } catch (const shaft_fuzz::SpecsViolation& e) {
    std::fprintf(stderr, "fuzz_specs: %s\n", e.what());
    std::abort();
  }
  return 0;
}
