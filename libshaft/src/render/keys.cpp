#include "shaft/render/keys.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "shaft/render/scene.h"

namespace shaft {
namespace {

// The fields of a geometry item a track may key: its transform (obj and box items). Their
// values are read back through geometry_schema(), which declares and checks them.
const std::vector<std::string>& geometry_fields() {
  static const std::vector<std::string> f{"translate", "rotate", "scale"};
  return f;
}

// Splits "PREFIXN.field" into the index N (< count) and the field; false (with `why`) when
// N is not a valid index.
bool split_indexed(const std::string& target, const std::string& prefix, size_t count, const char* what, size_t& index,
                   std::string& field, std::string& why) {
  const size_t dot = target.find('.', prefix.size());
  const std::string n = target.substr(prefix.size(), dot == std::string::npos ? std::string::npos : dot - prefix.size());
  field = dot == std::string::npos ? "" : target.substr(dot + 1);
  if (n.empty() || n.find_first_not_of("0123456789") != std::string::npos || n.size() > 6 || std::stoul(n) >= count) {
    why = std::string("a") + what + " index in [0, " + std::to_string(count) + ")";
    return false;
  }
  index = std::stoul(n);
  return true;
}

// The arity of a geometry.N.field target (0 with `why` when it is not one): the field must
// be one of geometry_fields() and apply to item N's type.
int geometry_arity(const std::string& target, const std::vector<GeometryItem>* geometry, std::string& why) {
  size_t index = 0;
  std::string field;
  if (!split_indexed(target, "geometry.", geometry ? geometry->size() : 0, " geometry", index, field, why)) return 0;
  const auto& fields = geometry_fields();
  if (std::find(fields.begin(), fields.end(), field) == fields.end()) {
    why = "geometry.N.translate, geometry.N.rotate or geometry.N.scale";
    return 0;
  }
  const Json item = geometry_schema().write((*geometry)[index]);
  if (!geometry_schema().find(field)->applies(item)) {
    why = "a transform of an obj or box item (geometry[" + std::to_string(index) + "] is a " +
          item["type"].get<std::string>() + ")";
    return 0;
  }
  return 3;
}

// The targets and their arity.
int arity_of(const std::string& target, size_t light_count, const std::vector<GeometryItem>* geometry,
             std::string& why) {
  if (target == "camera.from" || target == "camera.to") return 3;
  if (target == "camera.fov") return 1;
  if (target.compare(0, 9, "geometry.") == 0) return geometry_arity(target, geometry, why);
  const std::string prefix = "lights.";
  if (target.compare(0, prefix.size(), prefix) == 0) {
    size_t index = 0;
    std::string field;
    if (!split_indexed(target, prefix, light_count, " light", index, field, why)) return 0;
    if (field == "intensity") return 1;
    if (field == "position" || field == "direction" || field == "color") return 3;
    why = "lights.N.intensity, lights.N.position, lights.N.direction or lights.N.color";
    return 0;
  }
  why = "camera.from, camera.to, camera.fov, lights.N.{intensity,position,direction,color} or "
        "geometry.N.{translate,rotate,scale}";
  return 0;
}

// Sets the field of the item a geometry.N.field track animates to v, read back through
// geometry_schema() (its ranges and checks; `where` names the track and time in the error).
void set_geometry(std::vector<GeometryItem>& items, const std::string& target, const std::vector<double>& v,
                  const std::string& where) {
  size_t index = 0;
  std::string field, why;
  split_indexed(target, "geometry.", items.size(), " geometry", index, field, why);  // parse_keys checked it
  for (double x : v)
    if (!std::isfinite(x) || std::fabs(x) > 1e15)
      throw InputError(where + ": the keyed value " + std::to_string(x) + " is not within [-1e15, 1e15]");
  Json item = geometry_schema().write(items[index]);
  item[field] = v;
  ReadContext ctx;
  ctx.resolve_paths = false;  // the item's path is resolved already
  items[index] = geometry_schema().parse(ParamReader(item, where, "geometry[" + std::to_string(index) + "]"), ctx);
}

double smoothstep(double x) { return x * x * (3.0 - 2.0 * x); }

// Sets the field of the light a lights.N.field track animates to its value v (checked;
// `where` names the track and frame in the error).
void set_light(std::vector<Light>& lights, const std::string& target, const std::vector<double>& v, const std::string& where) {
  const dvec3 v3 = v.size() == 3 ? dvec3(v[0], v[1], v[2]) : dvec3(0.0);
  size_t index = 0;
  std::string field, why;
  split_indexed(target, "lights.", lights.size(), " light", index, field, why);  // parse_keys checked it
  Light& l = lights[index];
  if (field == "intensity") {
    if (!(v[0] >= 0)) throw InputError(where + ": intensity " + std::to_string(v[0]) + " is negative");
    l.intensity = v[0];
  } else if (field == "position") {
    l.position = v3;
  } else if (field == "color") {
    if (!(v3.x >= 0 && v3.y >= 0 && v3.z >= 0)) throw InputError(where + ": a negative colour component");
    l.color = v3;
  } else {
    const double n = glm::length(v3);
    if (!(n > 1e-12)) throw InputError(where + ": the direction is (nearly) zero");
    l.direction = v3 / n;
  }
}

}  // namespace

std::vector<double> KeyTrack::at(double time) const {
  if (time <= points.front().time) return points.front().value;
  if (time >= points.back().time) return points.back().value;
  size_t i = 0;
  while (points[i + 1].time < time) ++i;
  const KeyPoint &a = points[i], &b = points[i + 1];
  double f = (time - a.time) / (b.time - a.time);
  if (a.smooth) f = smoothstep(f);
  std::vector<double> v(a.value.size());
  for (size_t k = 0; k < v.size(); ++k) v[k] = a.value[k] + (b.value[k] - a.value[k]) * f;
  return v;
}

Keys parse_keys(const Json& keys, const std::string& file, size_t light_count, const std::vector<GeometryItem>* geometry) {
  Keys out;
  if (!keys.is_object()) throw InputError(file + ": keys: expected an object of tracks (see --help-scene)");
  auto number = [&](const std::string& where, const Json& j) {
    if (!j.is_number() || !std::isfinite(j.get<double>())) throw InputError(file + ": " + where + ": expected a finite number, found " + j.dump());
    return j.get<double>();
  };
  if (keys.contains("fps")) {
    out.fps = number("keys.fps", keys["fps"]);
    if (!(out.fps > 0 && out.fps <= 1e6)) throw InputError(file + ": keys.fps: expected a number in (0, 1e6], found " + keys["fps"].dump());
  }
  if (keys.contains("start_frame")) {
    const double f = number("keys.start_frame", keys["start_frame"]);
    if (f != std::floor(f) || std::fabs(f) > 1e9) throw InputError(file + ": keys.start_frame: expected an integer frame");
    out.start_frame = int64_t(f);
  }
  for (const auto& item : keys.items()) {
    const std::string& target = item.key();
    if (target == "fps" || target == "start_frame") continue;
    const std::string where = "keys." + target;
    std::string why;
    const int arity = arity_of(target, light_count, geometry, why);
    if (arity == 0) throw InputError(file + ": " + where + ": unknown key target; expected " + why);
    const Json& list = item.value();
    if (!list.is_array() || list.empty())
      throw InputError(file + ": " + where + ": expected a list of keys [{\"frame\": F, \"value\": V}, ...]");
    KeyTrack track;
    track.target = target;
    for (size_t i = 0; i < list.size(); ++i) {
      const Json& k = list[i];
      const std::string kw = where + "[" + std::to_string(i) + "]";
      if (!k.is_object()) throw InputError(file + ": " + kw + ": expected {\"frame\" or \"time\", \"value\", \"interpolation\"}");
      for (const auto& f : k.items())
        if (f.key() != "frame" && f.key() != "time" && f.key() != "value" && f.key() != "interpolation")
          throw InputError(file + ": " + kw + "." + f.key() + ": unknown key; expected frame, time, value or interpolation");
      KeyPoint p;
      if (k.contains("frame") == k.contains("time"))
        throw InputError(file + ": " + kw + ": expected exactly one of \"frame\" and \"time\" (seconds)");
      p.time = k.contains("time") ? number(kw + ".time", k["time"])
                                  : (number(kw + ".frame", k["frame"]) - double(out.start_frame)) / out.fps;
      if (!k.contains("value")) throw InputError(file + ": " + kw + ": missing \"value\"");
      const Json& v = k["value"];
      if (arity == 1) {
        if (!v.is_number()) throw InputError(file + ": " + kw + ".value: expected a number for " + target + ", found " + v.dump());
        p.value = {number(kw + ".value", v)};
      } else {
        if (!v.is_array() || v.size() != 3)
          throw InputError(file + ": " + kw + ".value: expected [x, y, z] for " + target + ", found " + v.dump());
        for (int a = 0; a < 3; ++a) p.value.push_back(number(kw + ".value", v[a]));
      }
      if (k.contains("interpolation")) {
        const Json& m = k["interpolation"];
        if (!m.is_string() || (m != "linear" && m != "smooth"))
          throw InputError(file + ": " + kw + ".interpolation: expected \"linear\" or \"smooth\", found " + m.dump());
        p.smooth = m == "smooth";
      }
      if (!track.points.empty() && !(p.time > track.points.back().time))
        throw InputError(file + ": " + kw + ": keys out of order (each key's frame/time must be after the previous one's)");
      track.points.push_back(std::move(p));
    }
    out.tracks.push_back(std::move(track));
  }
  return out;
}

void document_keys(ParamDocs& docs) {
  docs.push_back({"keys", "object", "{}", "", "keyframed values for shaft-render --frames (docs/animation.md)"});
  docs.push_back({"keys.fps", "number", "24", "frames/s", "frame f is at time (f - start_frame)/fps"});
  docs.push_back({"keys.start_frame", "integer", "1", "", "the frame at time 0"});
  docs.push_back({"keys.TARGET", "array", "none", "",
                  "[{\"frame\": F | \"time\": T, \"value\": V, \"interpolation\": \"linear\" | \"smooth\"}, ...] in "
                  "increasing order; held before the first key and after the last; TARGET: camera.from, camera.to "
                  "(vectors), camera.fov (degrees), lights.N.intensity, lights.N.position, lights.N.direction, "
                  "lights.N.color, geometry.N.translate, geometry.N.rotate, geometry.N.scale (vectors; obj and box items, "
                  "as the item's own keys)"});
}

bool Keys::moves_geometry() const {
  for (const KeyTrack& k : tracks)
    if (k.target.compare(0, 9, "geometry.") == 0) return true;
  return false;
}

bool Keys::moves_camera() const {
  for (const KeyTrack& k : tracks)
    if (k.target.compare(0, 7, "camera.") == 0) return true;
  return false;
}

Camera camera_at(const Scene& s, double shutter) {
  Camera c = s.camera;
  if (!s.keys.applied) return c;
  const double t = s.keys.time_of(s.keys.frame) + shutter / s.keys.fps;
  for (const KeyTrack& k : s.keys.tracks) {
    if (k.target.compare(0, 7, "camera.") != 0) continue;
    const std::vector<double> v = k.at(t);
    if (k.target == "camera.from") c.from = dvec3(v[0], v[1], v[2]);
    else if (k.target == "camera.to") c.to = dvec3(v[0], v[1], v[2]);
    else c.fov_deg = v[0];
  }
  return c;
}

std::vector<Light> lights_at(const Scene& s, double shutter) {
  if (!s.keys.applied) return s.lights;
  std::vector<Light> lights = s.lights;
  const double t = s.keys.time_of(s.keys.frame) + shutter / s.keys.fps;
  for (const KeyTrack& k : s.keys.tracks) {
    if (k.target.compare(0, 7, "lights.") != 0) continue;
    const std::vector<double> v = k.at(t);
    for (double x : v)
      if (!std::isfinite(x) || std::fabs(x) > 1e15)
        throw InputError(s.file + ": keys." + k.target + " at shutter " + std::to_string(shutter) + ": the keyed value " +
                         std::to_string(x) + " is not within [-1e15, 1e15]");
    set_light(lights, k.target, v, s.file + ": keys." + k.target + " at shutter " + std::to_string(shutter));
  }
  return lights;
}

std::vector<GeometryItem> geometry_at(const Scene& s, double shutter) {
  std::vector<GeometryItem> items = s.geometry;
  if (!s.keys.applied) return items;
  const double t = s.keys.time_of(s.keys.frame) + shutter / s.keys.fps;
  for (const KeyTrack& k : s.keys.tracks)
    if (k.target.compare(0, 9, "geometry.") == 0)
      set_geometry(items, k.target, k.at(t), s.file + ": keys." + k.target + " at shutter " + std::to_string(shutter));
  return items;
}

void apply_keys(Scene& s, int64_t frame) {
  if (s.keys.empty()) return;
  s.keys.frame = frame;
  s.keys.applied = true;
  const double t = s.keys.time_of(frame);
  for (const KeyTrack& k : s.keys.tracks) {
    const std::vector<double> v = k.at(t);
    const dvec3 v3 = v.size() == 3 ? dvec3(v[0], v[1], v[2]) : dvec3(0.0);
    const std::string where = s.file + ": keys." + k.target + " at frame " + std::to_string(frame);
    // Interpolating finite keys can overflow (keys of ±1e308); positions must lie where the
    // scene's own do (±1e15: Embree and the shadow maps work in float). Fuzz finding.
    for (double x : v)
      if (!std::isfinite(x) || std::fabs(x) > 1e15)
        throw InputError(where + ": the keyed value " + std::to_string(x) + " is not within [-1e15, 1e15]");
    if (k.target == "camera.from") s.camera.from = v3;
    else if (k.target == "camera.to") s.camera.to = v3;
    else if (k.target == "camera.fov") {
      if (!(v[0] > 0 && v[0] < 180)) throw InputError(where + ": fov " + std::to_string(v[0]) + " is not in (0, 180) degrees");
      s.camera.fov_deg = v[0];
    } else if (k.target.compare(0, 9, "geometry.") == 0) {
      set_geometry(s.geometry, k.target, v, where);
    } else {
      set_light(s.lights, k.target, v, where);
    }
  }
  const dvec3 fwd = s.camera.to - s.camera.from;
  if (!(glm::length(fwd) > 0) || glm::length(glm::cross(glm::normalize(fwd), s.camera.up)) < 1e-9 * glm::length(s.camera.up))
    throw InputError(s.file + ": keys at frame " + std::to_string(frame) +
                     ": camera.from and camera.to coincide or look along camera.up");
  s.resolved = scene_to_json(s);
}

}  // namespace shaft
