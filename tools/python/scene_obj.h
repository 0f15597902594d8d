// shaft.Scene's state, shared by scene.cpp (the bindings) and renderer.cpp (which reads it).
#pragma once

#include <string>

#include "shaft/core/params.h"
#include "shaft/render/scene.h"

namespace shaft::python {

struct SceneObj {
  Json doc;              ///< the document as the user gave it, with every change applied
  std::string file;      ///< the scene file, or "(scene dict)"; names the source in messages
  bool from_file = false;
  std::string base_dir;  ///< where relative paths are resolved
  SceneOptions options;  ///< --preset / --set that could not be folded into doc (normally empty)
  Scene scene;           ///< parsed and validated by the library
};

}  // namespace shaft::python
