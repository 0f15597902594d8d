#include "shaft/core/schema.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

namespace shaft {
namespace {

// A JSON number for a bound; JSON has no infinity, so an infinite bound is left out.
void put_bound(Json& s, const char* inclusive, const char* exclusive, double v, bool open) {
  if (std::isinf(v)) return;
  s[open ? exclusive : inclusive] = v;
}

// The help's "type" column for a field.
std::string doc_type(const FieldInfo& f) { return f.kind == "boolean" ? "bool" : f.kind; }

std::string quoted_list(const std::vector<std::string>& v) {
  std::string list;
  for (const auto& a : v) list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
  return list;
}

}  // namespace

std::vector<std::string> feeds_names(unsigned feeds) {
  std::vector<std::string> out;
  if (feeds & kFeedsGrids) out.push_back("grids");
  if (feeds & kFeedsGeometry) out.push_back("geometry");
  if (feeds & kFeedsShadows) out.push_back("shadows");
  if (feeds & kFeedsLightVolume) out.push_back("light_volume");
  if (feeds & kFeedsLightCache) out.push_back("light_cache");
  return out;
}

bool FieldInfo::applies(const Json& object) const {
  if (when_key.empty()) return true;
  if (!object.is_object()) return false;
  const auto it = object.find(when_key);
  if (it == object.end() || !it->is_string()) return false;
  return std::find(when_values.begin(), when_values.end(), it->get<std::string>()) != when_values.end();
}

std::string resolve_path(const std::string& p, const ReadContext& ctx) {
  namespace fs = std::filesystem;
  if (!ctx.resolve_paths || p.empty()) return p;
  fs::path path(p);
  if (path.is_relative()) path = fs::path(ctx.base_dir) / path;
  return path.lexically_normal().string();
}

Json number_schema(const Range& r) {
  Json s = {{"type", "number"}};
  put_bound(s, "minimum", "exclusiveMinimum", r.lo, r.lo_open);
  put_bound(s, "maximum", "exclusiveMaximum", r.hi, r.hi_open);
  return s;
}

Json integer_schema(int64_t lo, int64_t hi) { return {{"type", "integer"}, {"minimum", lo}, {"maximum", hi}}; }

Json vec3_schema(const Range& r) {
  return {{"type", "array"}, {"items", number_schema(r)}, {"minItems", 3}, {"maxItems", 3}};
}

FieldInfo& SchemaNode::add(const std::string& key, const std::string& kind, Json fallback, const char* unit,
                           const char* doc) {
  FieldInfo f;
  f.key = key;
  f.kind = kind;
  f.fallback = std::move(fallback);
  f.unit = unit ? unit : "";
  f.doc = doc ? doc : "";
  f.feeds = default_feeds_;
  fields_.push_back(std::move(f));
  return fields_.back();
}

const FieldInfo* SchemaNode::find(const std::string& key) const {
  for (const auto& f : fields_)
    if (f.key == key) return &f;
  return nullptr;
}

namespace {

// The JSON Schema of one field's value, with its annotations.
Json field_schema(const FieldInfo& f) {
  Json s;
  if (f.kind == "object" && f.child) {
    s = f.child->json_schema();
  } else if (f.kind == "array" && f.child) {
    s = f.schema;
    s["items"] = f.child->json_schema();
  } else {
    s = f.schema;
  }
  if (!f.alternative.is_null()) s = {{"anyOf", Json::array({f.alternative, s})}};
  if (!f.doc.empty()) s["description"] = f.doc;
  if (!f.fallback.is_null()) s["default"] = f.fallback;
  if (!f.unit.empty()) s["unit"] = f.unit;
  if (!f.presets.empty()) {
    Json presets = Json::object();
    for (const auto& [name, v] : f.presets) presets[name] = v;
    s["presets"] = presets;
  }
  if (f.feeds) s["feeds"] = feeds_names(f.feeds);
  return s;
}

// Adds one field (or a flattened struct's fields) to `properties` / `required` / `all_of`.
void add_to(const FieldInfo& f, Json& properties, Json& required, Json& all_of) {
  if (f.kind == "flatten") {
    const Json sub = f.child->json_schema();
    for (auto& item : sub["properties"].items()) properties[item.key()] = item.value();
    if (sub.contains("required"))
      for (const auto& r : sub["required"]) required.push_back(r);
    if (sub.contains("allOf"))
      for (const auto& a : sub["allOf"]) all_of.push_back(a);
    return;
  }
  properties[f.key] = field_schema(f);
  if (f.required) required.push_back(f.key);
}

}  // namespace

Json SchemaNode::json_schema() const {
  Json properties = Json::object(), required = Json::array(), all_of = Json::array();
  // Conditional fields grouped by their condition, in declaration order.
  std::vector<std::pair<std::pair<std::string, std::vector<std::string>>, std::vector<const FieldInfo*>>> groups;
  for (const auto& f : fields_) {
    if (f.when_key.empty()) {
      add_to(f, properties, required, all_of);
      continue;
    }
    const auto cond = std::make_pair(f.when_key, f.when_values);
    auto it = std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.first == cond; });
    if (it == groups.end()) {
      groups.push_back({cond, {}});
      it = groups.end() - 1;
    }
    it->second.push_back(&f);
  }
  for (const auto& [cond, members] : groups) {
    Json props = Json::object(), req = Json::array(), nested = Json::array();
    for (const FieldInfo* f : members) add_to(*f, props, req, nested);
    Json when = {{"properties", {{cond.first, {{"enum", cond.second}}}}}};
    // The condition holds for a missing key only when the key's default satisfies it.
    const FieldInfo* chooser = find(cond.first);
    const bool default_matches = chooser && chooser->fallback.is_string() &&
                                 std::find(cond.second.begin(), cond.second.end(),
                                           chooser->fallback.get<std::string>()) != cond.second.end();
    if (!default_matches) when["required"] = Json::array({cond.first});
    Json then = {{"properties", props}};
    if (!req.empty()) then["required"] = req;
    if (!nested.empty()) then["allOf"] = nested;
    all_of.push_back({{"if", when}, {"then", then}});
  }
  Json s = {{"type", "object"}, {"properties", properties}, {"unevaluatedProperties", false}};
  if (!doc_.empty()) s["description"] = doc_;
  if (!required.empty()) s["required"] = required;
  if (!all_of.empty()) s["allOf"] = all_of;
  return s;
}

Json json_schema_document(const SchemaNode& node, const std::string& id, const std::string& title) {
  Json s = node.json_schema();
  s["$schema"] = "https://json-schema.org/draft/2020-12/schema";
  s["$id"] = id;
  s["title"] = title;
  return s;
}

void SchemaNode::document(const std::string& prefix, ParamDocs& out) const {
  for (const auto& f : fields_) {
    if (f.kind == "flatten") {
      f.child->document(prefix, out);
      continue;
    }
    const std::string path = prefix.empty() ? f.key : prefix + "." + f.key;
    if (std::any_of(out.begin(), out.end(), [&](const ParamDoc& d) { return d.path == path; })) continue;
    ParamDoc d;
    d.path = path;
    d.type = doc_type(f);
    d.unit = f.unit;
    d.doc = f.doc;
    if (f.kind == "choice") d.doc += ": " + quoted_list(f.values);
    if (!f.when_key.empty()) {
      std::string list;
      for (const auto& v : f.when_values) list += (list.empty() ? "" : ", ") + v;
      d.doc += " (" + f.when_key + " " + list + ")";
    }
    if (f.required) {
      d.fallback = "";
    } else if (!f.fallback_text.empty()) {
      d.fallback = f.fallback_text;
    } else {
      d.fallback = f.fallback.dump();
    }
    if (!f.presets.empty()) {
      // A preset is always applied (render.preset, default preview): its value is what a
      // render gets, so that is the default shown, with every preset's value beside it.
      for (const auto& [name, v] : f.presets)
        if (name == "preview") d.fallback = v.dump();
      std::string list;
      for (const auto& [name, v] : f.presets) list += (list.empty() ? "" : ", ") + name + " " + v.dump();
      d.doc += " (set by the preset: " + list + ")";
    }
    out.push_back(d);
    if (f.kind == "object" && f.child) f.child->document(path, out);
    if (f.kind == "array" && f.child) f.child->document(path + "[]", out);
  }
}

Json SchemaNode::key(const Json& resolved, unsigned feeds) const {
  if (!resolved.is_object()) return Json();
  Json out = Json::object();
  for (const auto& f : fields_) {
    if (f.kind == "flatten") {
      if (f.feeds & feeds) {
        for (const auto& cf : f.child->fields())
          if (resolved.contains(cf.key)) out[cf.key] = resolved[cf.key];
      } else {
        const Json sub = f.child->key(resolved, feeds);
        if (!sub.is_null())
          for (auto& item : sub.items()) out[item.key()] = item.value();
      }
      continue;
    }
    const auto it = resolved.find(f.key);
    if (it == resolved.end()) continue;
    if (f.feeds & feeds) {
      out[f.key] = *it;
    } else if (f.kind == "object" && f.child) {
      const Json sub = f.child->key(*it, feeds);
      if (!sub.is_null()) out[f.key] = sub;
    } else if (f.kind == "array" && f.child && it->is_array()) {
      Json arr = Json::array();
      bool any = false;
      for (const auto& e : *it) {
        arr.push_back(f.child->key(e, feeds));
        any = any || !arr.back().is_null();
      }
      if (any) out[f.key] = arr;
    }
  }
  return out.empty() ? Json() : out;
}

}  // namespace shaft
