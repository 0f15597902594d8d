// One declaration per parameter struct. A Schema<T> lists T's keys once — key, member, type,
// default, unit, doc, allowed values, per-preset values and what the value feeds — and
// everything else is generated from that list:
//   - reading a JSON object into T, strictly (ParamReader: unknown keys are errors);
//   - writing T back as its resolved JSON (every default filled in: EXR/VDB headers, replay);
//   - the `--help-*` reference (format_param_docs) and a JSON Schema 2020-12 document with
//     units and presets as annotations (`--schema`), which the Python module and the Blender
//     add-on read instead of re-typing key names;
//   - cache keys: the resolved values of exactly the keys that declare a Feeds bit.
// A field can depend on a choice read before it (`when`): a light's `cone_angle` exists for
// spots only. Reading stops at the first bad value with the message ParamReader gives.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "shaft/core/params.h"

namespace shaft {

/// What a parameter's value feeds. A cache built from some of a scene's values keys on the
/// resolved values of the fields that carry its bit (Schema::key), never on a list kept by
/// hand, so that a new field cannot silently reuse a stale cache.
enum Feeds : unsigned {
  kFeedsNothing = 0,
  kFeedsGrids = 1u << 0,        ///< the loaded grids (file, names, transform)
  kFeedsGeometry = 1u << 1,     ///< the Embree scene of occluders and receivers
  kFeedsShadows = 1u << 2,      ///< the lights' shadowing (shadow maps, their fit)
  kFeedsLightVolume = 1u << 3,  ///< the physical model's light-space transmittance volume
  kFeedsLightCache = 1u << 4,   ///< the paper model's per-voxel diffuse I_s (render.light_cache)
};

/// The names of the Feeds bits, for the schema dump ("grids", "geometry", ...).
std::vector<std::string> feeds_names(unsigned feeds);

class SchemaNode;

/// What is known about one declared key, independent of the struct it is read into.
struct FieldInfo {
  std::string key;
  /// number, integer, boolean, string, choice, vec3, rgb (a number or [r, g, b]), object,
  /// array (of objects), flatten (a nested struct's keys at this level), custom.
  std::string kind;
  Json fallback;              ///< the default as JSON (null: none, see `required`)
  std::string fallback_text;  ///< for --help, when the default is not a constant ("voxel_size")
  std::string unit;
  std::string doc;
  std::vector<std::string> values;  ///< choice: the allowed strings
  bool required = false;
  /// The field exists only when the choice `when_key` (declared before it) is one of these.
  std::string when_key;
  std::vector<std::string> when_values;
  std::vector<std::pair<std::string, Json>> presets;  ///< preset name → the value it sets, coarse to fine
  unsigned feeds = kFeedsNothing;
  Json schema;                          ///< JSON Schema of the value (without annotations)
  Json alternative;                     ///< another JSON Schema the value may take (a shorthand)
  const SchemaNode* child = nullptr;    ///< object, array, flatten: the nested declaration

  FieldInfo& when(std::string key_, std::vector<std::string> values_) {
    when_key = std::move(key_);
    when_values = std::move(values_);
    return *this;
  }
  FieldInfo& feeding(unsigned bits) {
    feeds |= bits;
    return *this;
  }
  FieldInfo& preset(std::vector<std::pair<std::string, Json>> by_preset) {
    presets = std::move(by_preset);
    return *this;
  }
  bool applies(const Json& object) const;  ///< `when` holds for this resolved object
};

/// The declaration of one struct's keys, without the struct's type: walked by the help,
/// the JSON Schema dump, presets and cache keys.
class SchemaNode {
 public:
  explicit SchemaNode(std::string doc = "") : doc_(std::move(doc)) {}
  const std::deque<FieldInfo>& fields() const { return fields_; }
  const FieldInfo* find(const std::string& key) const;
  const std::string& doc() const { return doc_; }

  /// The JSON Schema (2020-12) of an object of this struct.
  Json json_schema() const;
  /// The --help lines of this struct's keys under `prefix` ("lights[]" for an array element).
  void document(const std::string& prefix, ParamDocs& out) const;
  /// The values of the fields of `resolved` (this struct's resolved JSON) that carry one of
  /// the `feeds` bits, nested objects and arrays included; null when none does.
  Json key(const Json& resolved, unsigned feeds) const;

 protected:
  FieldInfo& add(const std::string& key, const std::string& kind, Json fallback, const char* unit, const char* doc);
  std::deque<FieldInfo> fields_;  // a deque: FieldInfo& handed out stay valid
  std::string doc_;
  unsigned default_feeds_ = kFeedsNothing;
};

/// A whole JSON Schema 2020-12 document of `node` (`--schema`): "$schema", "$id", "title",
/// and per key "description", "default", "unit", "presets" (preset → value) and "feeds".
Json json_schema_document(const SchemaNode& node, const std::string& id, const std::string& title);

/// Context of a read: where relative paths are anchored.
struct ReadContext {
  std::string base_dir;       ///< relative paths are relative to this folder ("": the working one)
  bool resolve_paths = true;  ///< false: paths stay as written (a built-in document)
};

/// Joins a relative `path` to ctx.base_dir, lexically normal; absolute paths unchanged.
std::string resolve_path(const std::string& path, const ReadContext& ctx);

/// JSON Schema fragments of the basic kinds, shared by Schema<T> and custom fields.
Json number_schema(const Range& r);
Json integer_schema(int64_t lo, int64_t hi);
Json vec3_schema(const Range& r);

template <class T>
class Schema : public SchemaNode {
 public:
  using Reader = std::function<void(ParamReader&, T&, const ReadContext&)>;
  using Writer = std::function<Json(const T&)>;
  using Check = std::function<void(ParamReader&, const T&)>;

  explicit Schema(std::string doc = "") : SchemaNode(std::move(doc)) {}

  /// Every field declared after this call feeds `bits` (a light: its shadows).
  Schema& feeds_all(unsigned bits) {
    default_feeds_ = bits;
    return *this;
  }

  FieldInfo& number(const char* key, double T::*m, double def, const char* unit, const char* doc,
                    Range range = Range::any()) {
    FieldInfo& f = add(key, "number", def, unit, doc);
    f.schema = number_schema(range);
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext&) { t.*m = r.number(k, def, unit, doc, range); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  /// A number whose default is computed from the fields read before it.
  FieldInfo& number(const char* key, double T::*m, std::function<double(const T&)> def, const char* def_text,
                    const char* unit, const char* doc, Range range = Range::any()) {
    FieldInfo& f = add(key, "number", Json(), unit, doc);
    f.fallback_text = def_text;
    f.schema = number_schema(range);
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext&) { t.*m = r.number(k, def(t), unit, doc, range); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  template <class M>
  FieldInfo& integer(const char* key, M T::*m, int64_t def, const char* unit, const char* doc, int64_t lo, int64_t hi) {
    FieldInfo& f = add(key, "integer", def, unit, doc);
    f.schema = integer_schema(lo, hi);
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext&) { t.*m = M(r.integer(k, def, unit, doc, lo, hi)); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  FieldInfo& boolean(const char* key, bool T::*m, bool def, const char* doc) {
    FieldInfo& f = add(key, "boolean", def, "", doc);
    f.schema = {{"type", "boolean"}};
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext&) { t.*m = r.boolean(k, def, doc); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  FieldInfo& string(const char* key, std::string T::*m, const std::string& def, const char* doc) {
    FieldInfo& f = add(key, "string", def, "", doc);
    f.schema = {{"type", "string"}};
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext&) { t.*m = r.string(k, def, doc); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  /// A required, non-empty path, resolved against ReadContext::base_dir.
  FieldInfo& path(const char* key, std::string T::*m, const char* doc) {
    FieldInfo& f = add(key, "string", Json(), "", doc);
    f.required = true;
    f.schema = {{"type", "string"}, {"minLength", 1}, {"format", "path"}};  // "path": editors offer a file picker
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext& ctx) { t.*m = resolve_path(r.required_string(k, doc), ctx); },
         [=](const T& t) { return Json(t.*m); });
    return f;
  }
  /// One of the named values; M is the member's type (an enum, a bool, a string).
  template <class M>
  FieldInfo& choice(const char* key, M T::*m, std::vector<std::pair<std::string, M>> options, const std::string& def,
                    const char* doc) {
    std::vector<std::string> names;
    for (const auto& o : options) names.push_back(o.first);
    FieldInfo& f = add(key, "choice", def, "", doc);
    f.values = names;
    f.schema = {{"type", "string"}, {"enum", names}};
    const std::string k = key;
    bind(
        [=](ParamReader& r, T& t, const ReadContext&) {
          const std::string s = r.choice(k, def, names, doc);
          for (const auto& o : options)
            if (o.first == s) t.*m = o.second;
        },
        [=](const T& t) {
          for (const auto& o : options)
            if (o.second == t.*m) return Json(o.first);
          return Json(def);
        });
    return f;
  }
  /// Three numbers. M: glm::dvec3 or std::array<double, 3>. `finish` post-processes the
  /// value read (normalising, cross-checks) and may fail through the reader.
  template <class M>
  FieldInfo& vec3(const char* key, M T::*m, const std::array<double, 3>& def, const char* unit, const char* doc,
                  Range range = Range::any(), std::function<M(ParamReader&, const M&)> finish = nullptr) {
    FieldInfo& f = add(key, "vec3", Json(def), unit, doc);
    f.schema = vec3_schema(range);
    const std::string k = key;
    bind(
        [=](ParamReader& r, T& t, const ReadContext&) {
          const std::array<double, 3> a = r.vec3(k, def, unit, doc, range);
          M v{};
          v[0] = a[0], v[1] = a[1], v[2] = a[2];
          t.*m = finish ? finish(r, v) : v;
        },
        [=](const T& t) { return Json::array({(t.*m)[0], (t.*m)[1], (t.*m)[2]}); });
    return f;
  }
  /// A number (equal channels) or [r, g, b]; written as a number when the channels agree.
  template <class M>
  FieldInfo& rgb(const char* key, M T::*m, double def, const char* unit, const char* doc, Range range) {
    FieldInfo& f = add(key, "rgb", def, unit, doc);
    f.schema = {{"anyOf", Json::array({number_schema(range), vec3_schema(range)})}};
    const std::string k = key;
    bind(
        [=](ParamReader& r, T& t, const ReadContext&) {
          if (r.has(k) && r.json()[k].is_array()) {
            const std::array<double, 3> a = r.vec3(k, {def, def, def}, unit, doc, range);
            t.*m = M(a[0], a[1], a[2]);
          } else {
            t.*m = M(r.number(k, def, unit, doc, range));
          }
        },
        [=](const T& t) {
          const M& v = t.*m;
          return v[0] == v[1] && v[1] == v[2] ? Json(v[0]) : Json::array({v[0], v[1], v[2]});
        });
    return f;
  }
  /// A nested object read into the sub-struct that `get` selects (missing: its defaults).
  template <class S>
  FieldInfo& object(const char* key, S T::*m, const Schema<S>& sub, const char* doc) {
    FieldInfo& f = add(key, "object", Json::object(), "", doc);
    f.child = &sub;
    const std::string k = key;
    bind([=, &sub](ParamReader& r, T& t, const ReadContext& ctx) { sub.read(r.object(k, doc), t.*m, ctx); },
         [=, &sub](const T& t) { return sub.write(t.*m); });
    return f;
  }
  /// A nested object whose keys are members of T itself (motion.turbulence.*).
  FieldInfo& group(const char* key, const Schema<T>& sub, const char* doc) {
    FieldInfo& f = add(key, "object", Json::object(), "", doc);
    f.child = &sub;
    const std::string k = key;
    bind([=, &sub](ParamReader& r, T& t, const ReadContext& ctx) { sub.read(r.object(k, doc), t, ctx); },
         [=, &sub](const T& t) { return sub.write(t); });
    return f;
  }
  /// A nested object read only when present; `enabled` says whether it was (written only then).
  template <class S>
  FieldInfo& optional_object(const char* key, S T::*m, bool S::*enabled, const Schema<S>& sub, const char* doc) {
    FieldInfo& f = add(key, "object", Json(), "", doc);
    f.fallback_text = "(none)";
    f.child = &sub;
    const std::string k = key;
    bind(
        [=, &sub](ParamReader& r, T& t, const ReadContext& ctx) {
          r.declare(k);
          if (!r.has(k)) return;
          (t.*m).*enabled = true;
          sub.read(r.object(k, doc), t.*m, ctx);
        },
        [=, &sub](const T& t) { return (t.*m).*enabled ? sub.write(t.*m) : Json(); });
    return f;
  }
  /// The keys of a nested struct at this object's level (a Gabor driver's noise keys).
  template <class S>
  FieldInfo& flatten(S T::*m, const Schema<S>& sub) {
    FieldInfo& f = add("", "flatten", Json(), "", "");
    f.child = &sub;
    bind([=, &sub](ParamReader& r, T& t, const ReadContext& ctx) { sub.read_fields(r, t.*m, ctx); },
         [=, &sub](const T& t) { return sub.write(t.*m); });
    return f;
  }
  /// An array of objects; `fallback` (elements as JSON) is read when the key is missing;
  /// fewer than `min_items` elements fail with "expected <min_text>".
  template <class S>
  FieldInfo& array(const char* key, std::vector<S> T::*m, const Schema<S>& sub, const char* doc, size_t min_items = 0,
                   const char* min_text = "", Json fallback = Json::array()) {
    FieldInfo& f = add(key, "array", fallback, "", doc);
    f.child = &sub;
    f.required = min_items > 0 && fallback.empty();
    f.schema = {{"type", "array"}};
    if (min_items > 0) f.schema["minItems"] = min_items;
    const std::string k = key;
    const std::string min_msg = min_text;
    bind(
        [=, &sub](ParamReader& r, T& t, const ReadContext& ctx) {
          (t.*m).clear();
          if (!r.has(k) && !fallback.empty()) {
            r.declare(k);
            ParamReader holder(Json{{k, fallback}}, r.file(), r.path());
            for (auto& e : holder.object_array(k, doc)) (t.*m).push_back(sub.parse(e, ctx));
            return;
          }
          for (auto& e : r.object_array(k, doc)) (t.*m).push_back(sub.parse(e, ctx));
          if ((t.*m).size() < min_items) r.fail(k, min_msg);
        },
        [=, &sub](const T& t) {
          Json a = Json::array();
          for (const S& s : t.*m) a.push_back(sub.write(s));
          return a;
        });
    return f;
  }
  /// A key with its own reading, writing and JSON Schema (a resolution pair, "auto" or stops).
  FieldInfo& custom(const char* key, const std::string& kind, Json fallback, const char* unit, const char* doc,
                    Json schema, Reader read, Writer write) {
    FieldInfo& f = add(key, kind, std::move(fallback), unit, doc);
    f.schema = std::move(schema);
    const std::string k = key;
    bind([=](ParamReader& r, T& t, const ReadContext& ctx) {
      r.declare(k);
      read(r, t, ctx);
    }, std::move(write));
    return f;
  }
  /// A cross-field rule, checked after every field is read (soft_edge ≤ cone_angle).
  Schema& check(Check c) {
    checks_.push_back(std::move(c));
    return *this;
  }

  /// Reads this struct's fields from `r` without the unknown-key check.
  void read_fields(ParamReader& r, T& out, const ReadContext& ctx) const {
    Json chosen = Json::object();  // the choices read so far, for `when`
    for (size_t i = 0; i < fields_.size(); ++i) {
      const FieldInfo& f = fields_[i];
      if (!f.applies(chosen)) continue;
      readers_[i](r, out, ctx);
      if (f.kind == "choice") chosen[f.key] = writers_[i](out);
    }
    for (const auto& c : checks_) c(r, out);
  }
  /// Reads all of `r` into `out`: every field, the checks, then unknown keys are errors.
  void read(ParamReader r, T& out, const ReadContext& ctx) const {
    read_fields(r, out, ctx);
    r.finish();
  }
  /// Reads a new T from its defaults.
  T parse(ParamReader r, const ReadContext& ctx) const {
    T t{};
    read(r, t, ctx);
    return t;
  }
  /// The resolved JSON of `t`: every field that applies, defaults included.
  Json write(const T& t) const {
    Json out = Json::object();
    for (size_t i = 0; i < fields_.size(); ++i) {
      const FieldInfo& f = fields_[i];
      if (!f.applies(out)) continue;
      Json v = writers_[i](t);
      if (f.kind == "flatten") {
        for (auto& item : v.items()) out[item.key()] = item.value();
      } else if (!v.is_null()) {
        out[f.key] = std::move(v);
      }
    }
    return out;
  }

 private:
  void bind(Reader r, Writer w) {
    readers_.push_back(std::move(r));
    writers_.push_back(std::move(w));
  }
  std::vector<Reader> readers_;
  std::vector<Writer> writers_;
  std::vector<Check> checks_;
};

}  // namespace shaft
