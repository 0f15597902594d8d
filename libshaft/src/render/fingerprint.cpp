#include "shaft/render/fingerprint.h"

#include "shaft/core/file_digest.h"
#include "shaft/core/version.h"

namespace shaft {

RenderFingerprint fingerprint(const Scene& scene) {
  RenderFingerprint fp;
  std::string text = "shaft " + version() + "\n" + library_versions() + "\n" + scene.resolved.dump() + "\nseed " +
                     std::to_string(scene.render.seed) + "\n";
  auto add = [&](const std::string& path) {
    const FileDigest d = digest_file(path);
    fp.inputs += (fp.inputs.empty() ? "" : "; ") + path + " " + d.text();
    text += d.text() + "\n";  // content, not path: the same files mounted elsewhere agree
  };
  add(scene.volume.path);
  for (const GeometryItem& g : scene.geometry)
    if (g.kind == GeometryKind::kObj) add(g.path);
  fp.id = hex64(digest_bytes(text.data(), text.size(), 1)) + hex64(digest_bytes(text.data(), text.size(), 2));
  return fp;
}

}  // namespace shaft
