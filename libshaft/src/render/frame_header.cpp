#include "shaft/render/frame_header.h"

#include <ctime>
#include <filesystem>

#include "shaft/core/file_hash.h"
#include "shaft/core/params.h"
#include "shaft/core/version.h"
#include "shaft/io/image_io.h"
#include "shaft/sun05/sun05.h"

namespace shaft {
namespace {

std::string iso_time() {
  char buf[32];
  const std::time_t t = std::time(nullptr);
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

}  // namespace

std::string input_sha256_json(const std::vector<std::string>& inputs) {
  Json hashes = Json::object();
  for (const auto& in : inputs) hashes[std::filesystem::absolute(in).lexically_normal().string()] = file_sha256(in);
  return hashes.dump();
}

FrameHeader frame_header(const Scene& scene, const Frame& frame, const MediumInfo& medium,
                         const RenderFingerprint& fingerprint, const std::string& input_hashes,
                         const FrameHeaderRun& run) {
  const RenderStats& st = frame.stats;
  FrameHeader h;
  auto& attrs = h.attributes;
  attrs["shaft:scene"] = scene.resolved.dump();
  attrs["shaft:version"] = "shaft-render " + version();
  attrs["shaft:libraries"] = library_versions();
  attrs["shaft:seed"] = std::to_string(scene.render.seed);
  attrs["shaft:render_seconds"] = std::to_string(st.seconds);
  attrs["shaft:setup_seconds"] = std::to_string(st.setup_seconds);
  // The once-per-process Sun05 table build is part of the setup but no knob's cost
  // (bench/trade_study.py takes it out); it was built during setup iff the table is used.
  if (needs_direction(scene.model) && scene.render.sun05 == Sun05Mode::kTable)
    attrs["shaft:sun05_table_seconds"] = std::to_string(sun05::default_table_build_seconds());
  attrs["shaft:date"] = iso_time();
  attrs["shaft:volume"] = medium.path;
  attrs["shaft:scene_file"] =
      run.scene_file.empty() ? std::string() : std::filesystem::absolute(run.scene_file).lexically_normal().string();
  attrs["shaft:command_line"] = run.command_line;
  attrs["shaft:input_hashes"] = input_hashes;
  h.matrices = {{"worldToCamera", world_to_camera(scene.camera)}, {"worldToNDC", world_to_ndc(scene.camera)}};
  attrs["shaft:fingerprint"] = fingerprint.id;
  attrs["shaft:inputs"] = fingerprint.inputs;
  if (run.region) attrs["shaft:region"] = run.region->text();
  h.pixel_aspect = scene.camera.pixel_aspect;
  return h;
}

void write_frame_exr(const std::string& path, const Frame& frame, const FrameHeader& header) {
  write_exr(path, frame, header.attributes, header.matrices, header.pixel_aspect);
}

}  // namespace shaft
