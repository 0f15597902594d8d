// Keyframes (`keys` in a scene): what a shot animates — camera from/to/fov, light
// intensity/position/direction/color, a geometry item's translate/rotate/scale — as tracks
// of (frame or time → value) with linear or smooth (ease in/out) interpolation.
// shaft-render --frames evaluates them per frame; an open shutter samples them over it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "shaft/core/params.h"

namespace shaft {

struct KeyPoint {
  double time = 0;             ///< seconds
  std::vector<double> value;   ///< 1 (number) or 3 (vector) components
  bool smooth = false;         ///< the segment from this key to the next eases in and out
};

struct KeyTrack {
  std::string target;          ///< e.g. "camera.from", "lights.0.intensity"
  std::vector<KeyPoint> points;  ///< strictly increasing times
  /// The value at `time`: held before the first and after the last key.
  std::vector<double> at(double time) const;
};

struct Keys {
  double fps = 24.0;           ///< frames per second: frame f is at (f − start_frame)/fps
  int64_t start_frame = 1;
  std::vector<KeyTrack> tracks;
  /// The frame apply_keys evaluated the tracks at (set by it; motion blur samples the
  /// camera tracks around it).
  int64_t frame = 0;
  bool applied = false;
  bool empty() const { return tracks.empty(); }
  /// True when a track animates the camera (camera.from, camera.to or camera.fov).
  bool moves_camera() const;
  /// True when a track animates a geometry item's transform (geometry.N.*).
  bool moves_geometry() const;
  double time_of(int64_t frame) const { return double(frame - start_frame) / fps; }
};

struct GeometryItem;

/// Parses the `keys` object of scene `file` (its `lights` count bounds light indices, its
/// `geometry` items the geometry indices and which of them have a transform).
/// Throws InputError naming the key path: unknown targets, wrong value types, keys out of
/// order, fps ≤ 0.
Keys parse_keys(const Json& keys, const std::string& file, size_t light_count,
                const std::vector<GeometryItem>* geometry = nullptr);

/// Reference lines for --help-scene.
void document_keys(ParamDocs& docs);

}  // namespace shaft
