// The fingerprint of a render: a digest of everything that determines its pixels — the
// resolved scene (every key, seed included), the content of every input file (the .vdb,
// OBJ meshes) and the versions of shaft and its libraries. Tiles of one frame carry the
// same fingerprint; shaft-merge refuses tiles whose fingerprints differ.
#pragma once

#include <string>

#include "shaft/render/scene.h"

namespace shaft {

struct RenderFingerprint {
  std::string id;      ///< 32 hex digits (two 64-bit digests of the text below)
  std::string inputs;  ///< "PATH SIZE:HASH" per input file, "; "-separated
};

/// Reads every input file of the scene once (throws InputError when one is unreadable).
RenderFingerprint fingerprint(const Scene& scene);

}  // namespace shaft
