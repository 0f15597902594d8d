// The fingerprint of a render: a digest of everything that determines its pixels — the
// resolved scene (every key, seed included), the content of every input file (the .vdb,
// OBJ meshes) and the versions of shaft and its libraries. Tiles of one frame carry the
// same fingerprint; shaft-merge refuses tiles whose fingerprints differ.
#pragma once

#include <exception>
#include <string>
#include <vector>

#include <tbb/task_group.h>

#include "shaft/render/scene.h"

namespace shaft {

struct RenderFingerprint {
  std::string id;      ///< 32 hex digits (two 64-bit digests of the text below)
  std::string inputs;  ///< "PATH SIZE:HASH" per input file, "; "-separated
};

/// Reads every input file of the scene once (throws InputError when one is unreadable).
RenderFingerprint fingerprint(const Scene& scene);

/// The fingerprint and the SHA-256 of every input (shaft:input_hashes, JSON: absolute path →
/// "sha256:…") of one frame, computed as TBB tasks beside the load and the render: they
/// come from one read of each input, shared by the two and cached across processes while
/// the file is unchanged (core/file_digests.h), and need nothing of the load (with one
/// thread the tasks run in turn when waited for). Errors are kept and rethrown by the
/// accessor that needs the value, so the caller decides their order (a load's error names a
/// missing or broken input better). The destructor waits: no task reads after the frame.
class InputDigests {
 public:
  InputDigests(const Scene& scene, const std::vector<std::string>& inputs);
  InputDigests(const InputDigests&) = delete;
  InputDigests& operator=(const InputDigests&) = delete;
  ~InputDigests();
  /// Waits for both tasks; their errors stay for the accessors.
  void wait();
  const RenderFingerprint& fingerprint();
  const std::string& hashes();

 private:
  tbb::task_group group_;
  bool waited_ = false;
  RenderFingerprint fp_;
  std::string hashes_;
  std::exception_ptr fp_error_, hash_error_;
};

}  // namespace shaft
