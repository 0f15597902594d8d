// libFuzzer target: the recipe parser (JSON syntax, then every key's validation).
// Any input must end in a Recipe or an InputError: never a crash, hang or other exception.
#include <cstddef>
#include <cstdint>
#include <string>

#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/params.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const shaft::Json doc = shaft::parse_json_text(text, "fuzz.json");
    const shaft::Recipe r = shaft::parse_recipe(doc, "/tmp/fuzz/recipe.json");
    (void)r.resolved.dump();
  } catch (const shaft::InputError&) {
  }
  return 0;
}
