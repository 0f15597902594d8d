#include "shaft/render/fingerprint.h"

#include <filesystem>

#include "shaft/core/file_digest.h"
#include "shaft/core/file_hash.h"
#include "shaft/core/params.h"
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

namespace {

template <class F>
void capture(std::exception_ptr& error, F&& f) {
  try {
    f();
  } catch (...) {
    error = std::current_exception();
  }
}

}  // namespace

InputDigests::InputDigests(const Scene& scene, const std::vector<std::string>& inputs) {
  group_.run([this, &scene] { capture(fp_error_, [&] { fp_ = shaft::fingerprint(scene); }); });
  group_.run([this, &inputs] {
    capture(hash_error_, [&] {
      Json hashes = Json::object();
      for (const auto& in : inputs) hashes[std::filesystem::absolute(in).lexically_normal().string()] = file_sha256(in);
      hashes_ = hashes.dump();
    });
  });
}

InputDigests::~InputDigests() { wait(); }

void InputDigests::wait() {
  if (!waited_) group_.wait();
  waited_ = true;
}

const RenderFingerprint& InputDigests::fingerprint() {
  wait();
  if (fp_error_) std::rethrow_exception(fp_error_);
  return fp_;
}

const std::string& InputDigests::hashes() {
  wait();
  if (hash_error_) std::rethrow_exception(hash_error_);
  return hashes_;
}

}  // namespace shaft
