// shaft.Scene: a scene parsed, resolved and validated by the library (render/scene.h), with
// dict-style access to every key of the resolved scene and re-validation on each change.
#include <filesystem>
#include <memory>

#include <pybind11/stl.h>

#include "common.h"
#include "scene_obj.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/schema.h"

namespace shaft::python {
namespace {

namespace fs = std::filesystem;

// "lights[0].intensity" / "lights.0.intensity" → {"lights", "0", "intensity"}.
std::vector<std::string> split_key(const std::string& key) {
  const std::string path = override_key_path(key + "=0");
  std::vector<std::string> parts;
  std::string cur;
  for (char c : path) {
    if (c == '.' || c == '[' || c == ']') {
      if (!cur.empty()) parts.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) parts.push_back(cur);
  return parts;
}

void leaf_keys(const Json& j, const std::string& prefix, std::vector<std::string>& out) {
  if (j.is_object()) {
    for (const auto& it : j.items()) leaf_keys(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key(), out);
  } else if (j.is_array() && !j.empty() && j.front().is_object()) {
    for (size_t i = 0; i < j.size(); ++i) leaf_keys(j[i], prefix + "[" + std::to_string(i) + "]", out);
  } else {
    out.push_back(prefix);
  }
}

// The value at `key` in the resolved scene; KeyError naming the nearest key otherwise.
const Json& lookup(const SceneObj& s, const std::string& key) {
  const Json* j = &s.scene.resolved;
  for (const std::string& part : split_key(key)) {
    const Json* next = nullptr;
    if (j->is_object() && j->contains(part)) next = &(*j)[part];
    if (j->is_array() && !part.empty() && part.find_first_not_of("0123456789") == std::string::npos &&
        std::stoull(part) < j->size())
      next = &(*j)[std::stoull(part)];
    if (!next) {
      std::vector<std::string> keys;
      leaf_keys(s.scene.resolved, "", keys);
      const std::string near = nearest_word(key, keys);
      throw py::key_error(key + ": not a key of the resolved scene" +
                          (near.empty() ? std::string() : " (did you mean " + near + "?)"));
    }
    j = next;
  }
  return *j;
}

// --preset NAME folded into a document: the preset's knobs replace the file's, as the
// command line's --preset and --set render.preset do (render/scene.cpp).
void fold_preset(Json& doc, const std::string& name) {
  const Json values = preset_values(name);
  if (!doc.contains("render") || !doc["render"].is_object()) doc["render"] = Json::object();
  for (const auto& it : values.items()) doc["render"].erase(it.key());
  doc["render"]["preset"] = name;
  if (doc.contains("model") && doc["model"].is_object()) doc["model"].erase("neighbours");
}

// Applies one assignment (the form of --set) to a document.
void assign(Json& doc, const std::string& assignment) {
  const auto eq = assignment.find('=');
  const std::string key = override_key_path(assignment), value = assignment.substr(eq + 1);
  Json v;
  try {
    v = Json::parse(value);
  } catch (const Json::exception&) {
    v = value;
  }
  if (key == "render.preset" && v.is_string()) {
    fold_preset(doc, v.get<std::string>());
  } else if (key == "model" && v.is_string()) {
    // The shorthand model=physical sets model.name (the other model keys stay).
    if (!doc.contains("model") || !doc["model"].is_object()) doc["model"] = Json::object();
    doc["model"]["name"] = v;
  } else {
    apply_override(doc, assignment);
  }
}

std::shared_ptr<SceneObj> make_scene(const py::handle& source, const std::string& preset,
                                     const std::vector<std::string>& overrides, const py::handle& base_dir) {
  auto s = std::make_shared<SceneObj>();
  if (py::isinstance<py::dict>(source)) {
    s->doc = to_json(source, "scene");
    s->file = "(scene dict)";
    s->base_dir = base_dir.is_none() ? fs::current_path().string() : path_arg(base_dir, "base_dir");
  } else {
    s->file = path_arg(source, "scene");
    s->from_file = true;
    s->doc = read_json_file(s->file);
    s->base_dir = base_dir.is_none() ? fs::absolute(fs::path(s->file)).parent_path().string()
                                     : path_arg(base_dir, "base_dir");
  }
  // As shaft-render reads it (its messages for a bad --preset or --set) ...
  s->options.preset = preset;
  s->options.overrides = overrides;
  s->scene = parse_scene(s->doc, s->file, s->base_dir, s->options);
  if (preset.empty() && overrides.empty()) return s;
  // ... then the options folded into the document, so that later changes of the same keys
  // win; kept as options in the rare case the folded document resolves differently.
  Json folded = s->doc;
  if (!preset.empty()) fold_preset(folded, preset);
  for (const auto& o : overrides) assign(folded, o);
  try {
    Scene again = parse_scene(folded, s->file, s->base_dir, {});
    if (again.resolved == s->scene.resolved) {
      s->doc = std::move(folded);
      s->options = {};
      s->scene = std::move(again);
    }
  } catch (const InputError&) {
  }
  return s;
}

py::object value_of(const SceneObj& s, const std::string& key) { return from_json(lookup(s, key)); }

void set_values(SceneObj& s, const std::vector<std::pair<std::string, py::object>>& changes) {
  Json doc = s.doc;
  for (const auto& [key, value] : changes) {
    if (key.empty() || key.find('=') != std::string::npos) raise_input_error("scene key \"" + key + "\": expected a key path such as model.k_c");
    assign(doc, key + "=" + to_json(value, key).dump());
  }
  Scene parsed = parse_scene(doc, s.file, s.base_dir, s.options);
  s.doc = std::move(doc);
  s.scene = std::move(parsed);
}

}  // namespace

void bind_scene(py::module_& m) {
  py::class_<SceneObj, std::shared_ptr<SceneObj>>(m, "Scene", R"(A shaft-render scene, parsed and validated by the library.

Scene(source, preset=None, overrides=[]) reads a dict or a scene file (JSON), with the
command line's --preset and --set. Every key of the resolved scene (defaults filled in)
reads as scene["model.k_c"] or scene.model.k_c; assigning re-validates the whole scene and
raises InputError (with shaft-render's message) without changing it when the value is bad.)")
      .def(py::init([](const py::handle& source, const py::object& preset, const std::vector<std::string>& overrides,
                       const py::handle& base_dir) {
             return make_scene(source, preset.is_none() ? std::string() : preset.cast<std::string>(), overrides, base_dir);
           }),
           py::arg("source"), py::arg("preset") = py::none(), py::arg("overrides") = std::vector<std::string>{},
           py::arg("base_dir") = py::none())
      .def("__getitem__", [](const SceneObj& s, const std::string& key) { return value_of(s, key); })
      .def("__setitem__", [](SceneObj& s, const std::string& key, const py::object& v) { set_values(s, {{key, v}}); })
      .def("__contains__", [](const SceneObj& s, const std::string& key) {
        try {
          lookup(s, key);
          return true;
        } catch (const py::key_error&) {
          return false;
        }
      })
      .def("update", [](SceneObj& s, const py::dict& changes) {
        std::vector<std::pair<std::string, py::object>> list;
        for (const auto& it : changes) list.emplace_back(py::str(it.first).cast<std::string>(), py::reinterpret_borrow<py::object>(it.second));
        set_values(s, list);
      }, py::arg("changes"), "Sets several keys at once ({key: value}), validated together.")
      .def("keys", [](const SceneObj& s) {
        std::vector<std::string> keys;
        leaf_keys(s.scene.resolved, "", keys);
        return keys;
      }, "The key paths of the resolved scene's values (lights[0].intensity, ...).")
      .def("copy", [](const SceneObj& s) { return std::make_shared<SceneObj>(s); })
      .def_property_readonly("resolved", [](const SceneObj& s) { return from_json(s.scene.resolved); },
                             "The scene with every default filled in (what the EXR header records).")
      .def_property_readonly("document", [](const SceneObj& s) { return from_json(s.doc); },
                             "The document with the changes applied (what a scene file would hold).")
      .def_property_readonly("file", [](const SceneObj& s) { return s.from_file ? py::object(py::str(s.file)) : py::object(py::none()); })
      .def_property_readonly("base_dir", [](const SceneObj& s) { return s.base_dir; })
      .def("_get", [](const SceneObj& s, const std::string& key) { return value_of(s, key); })
      .def("__repr__", [](const SceneObj& s) { return "<shaft.Scene " + s.file + ">"; });
  m.def("scene_reference", &scene_reference, "The scene key reference (shaft-render --help-scene).");
  m.def("scene_schema", [] { return from_json(json_schema_document(scene_schema(), "urn:shaft:scene:1", "shaft-render scene")); },
        "The JSON Schema of scene files (shaft-render --schema), from the library's declarations.");
  m.def("recipe_schema", [] { return from_json(json_schema_document(recipe_schema(), "urn:shaft:recipe:1", "shaft-bake recipe")); },
        "The JSON Schema of recipes (shaft-bake --schema), from the library's declarations.");
  m.def("preset_names", &preset_names);
}

}  // namespace shaft::python
