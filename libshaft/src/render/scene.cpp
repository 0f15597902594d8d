// Strict scene parsing (docs/render.md). Precedence of values, lowest first: built-in
// defaults, the preset named by render.preset, the scene file, --preset (which overrides
// the file's render keys), --set.
#include "shaft/render/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <glm/geometric.hpp>

#include "shaft/core/error.h"

namespace shaft {
namespace {

namespace fs = std::filesystem;

dvec3 v3(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }
Json j3(const dvec3& v) { return Json::array({v.x, v.y, v.z}); }

std::string resolve_path(const std::string& p, const std::string& base_dir) {
  fs::path path(p);
  if (path.is_relative()) path = fs::path(base_dir) / path;
  return path.lexically_normal().string();
}

// Positions and edges: Embree and the shadow maps work in float, and differences and
// squared distances of ±1e15 still fit (fuzz finding: [-1e308, ...] to [1e308, ...]
// made the camera's forward vector infinite, then NaN).
Range world_range() { return Range::closed(-1e15, 1e15); }

dvec3 unit_vector(ParamReader& r, const std::string& key, const dvec3& fallback, const char* doc) {
  const dvec3 v = v3(r.vec3(key, {fallback.x, fallback.y, fallback.z}, "", doc));
  // Scale by the largest component first: |v|² of [1e200, 1e200, 0] overflows to inf, and
  // v / inf is the zero vector.
  const double m = std::max({std::fabs(v.x), std::fabs(v.y), std::fabs(v.z)});
  if (!(m > 1e-300)) r.fail(key, "a non-zero vector");
  const dvec3 u = v / m;
  return u / glm::length(u);
}

Camera read_camera(ParamReader r, const Json& raw, ParamDocs* docs) {
  Camera c;
  c.from = v3(r.vec3("from", {0, -5, 1}, "world units", "camera position", world_range()));
  c.to = v3(r.vec3("to", {0, 0, 1}, "world units", "point the camera looks at", world_range()));
  c.up = v3(r.vec3("up", {0, 0, 1}, "", "up vector (Z up by convention)", world_range()));
  c.fov_deg = r.number("fov", 40.0, "degrees", "VERTICAL field of view", Range::open(0.0, 179.0));
  r.declare("resolution");
  if (docs) docs->push_back({r.path() + ".resolution", "array", "[640, 360]", "pixels", "image size [width, height]"});
  if (raw.is_object() && raw.contains("resolution")) {
    const Json& res = raw["resolution"];
    const std::string expected = "an array [width, height] of integers in [1, 16384]";
    if (!res.is_array() || res.size() != 2) r.fail("resolution", expected);
    for (int i = 0; i < 2; ++i) {
      const Json& e = res[size_t(i)];
      if (!e.is_number() || e.get<double>() != std::floor(e.get<double>()) || e.get<double>() < 1 ||
          e.get<double>() > 16384)
        r.fail("resolution", expected);
    }
    c.width = res[0].get<int>();
    c.height = res[1].get<int>();
  }
  c.pixel_aspect = r.number("pixel_aspect", 1.0, "", "pixel width / pixel height (Blender: pixel aspect X / Y)",
                            Range::closed(1e-3, 1e3));
  if (glm::length(c.to - c.from) < 1e-12) r.fail("to", "a point different from camera.from");
  const dvec3 fwd = glm::normalize(c.to - c.from);
  if (glm::length(glm::cross(fwd, c.up)) < 1e-9 * glm::length(c.up))
    r.fail("up", "a vector not parallel to the viewing direction");
  r.finish();
  return c;
}

Light read_light(ParamReader r) {
  Light l;
  const std::string type = r.choice("type", "spot", {"spot", "point", "directional", "ambient"}, "light type");
  l.type = type == "spot"          ? LightType::kSpot
           : type == "point"       ? LightType::kPoint
           : type == "directional" ? LightType::kDirectional
                                   : LightType::kAmbient;
  l.intensity = r.number("intensity", 1.0, "W/sr (point, spot), W/m² (directional), W/m²/sr (ambient)",
                         "radiant intensity; directional: the irradiance; ambient: the sky's radiance",
                         Range::non_negative());
  // One rule for colours (light colour, albedo): linear RGB fractions in [0, 1]; a light's
  // brightness is its intensity.
  l.color = v3(r.vec3("color", {1, 1, 1}, "", "linear RGB colour, each in [0, 1] (brightness: intensity)",
                      Range::non_negative()));
  if (l.color.x > 1 || l.color.y > 1 || l.color.z > 1) {
    const double m = std::max({l.color.x, l.color.y, l.color.z});
    char hint[160];
    std::snprintf(hint, sizeof hint, "[%.3g, %.3g, %.3g] with intensity × %.4g", l.color.x / m, l.color.y / m,
                  l.color.z / m, m);
    r.fail("color", std::string("an array of 3 numbers, each in [0, 1] (a colour; the brightness goes in intensity: ") +
                        "write " + hint + ")");
  }
  if (l.type == LightType::kAmbient) {
    r.finish();
    return l;
  }
  if (l.type != LightType::kDirectional)
    l.position = v3(r.vec3("position", {0, 0, 3}, "world units", "light position", world_range()));
  if (l.type != LightType::kPoint)
    l.direction = unit_vector(r, "direction", {0, 0, -1}, "spot axis / direction the light travels");
  if (l.type == LightType::kSpot) {
    l.cone_angle_deg = r.number("cone_angle", 30.0, "degrees", "half-angle of the cone's outer edge",
                                Range::left_open(0.0, 85.0));
    l.soft_edge_deg = r.number("soft_edge", 5.0, "degrees", "width of the smooth fall-off inside the edge",
                               Range::closed(0.0, 85.0));
    if (l.soft_edge_deg > l.cone_angle_deg) r.fail("soft_edge", "at most cone_angle");
    l.axis_cosine = r.boolean("axis_cosine", false,
                              "multiply the cone profile by the cosine of the angle to the axis (Blender 3.x Cycles spots)");
  }
  if (l.type == LightType::kDirectional)
    l.distance = r.number("distance", 100.0, "world units",
                          "D_sp of the Sun05 term (Eq. 9) for a light at infinity", Range::positive());
  r.finish();
  return l;
}

GeometryItem read_geometry(ParamReader r, const std::string& base_dir) {
  GeometryItem g;
  const std::string type = r.choice("type", "box", {"obj", "quad", "box"}, "geometry type");
  g.kind = type == "obj" ? GeometryKind::kObj : type == "quad" ? GeometryKind::kQuad : GeometryKind::kBox;
  g.albedo = v3(r.vec3("albedo", {0.5, 0.5, 0.5}, "", "diffuse albedo (linear RGB)", Range::closed(0, 1)));
  g.casts_shadow = r.boolean("casts_shadow", true, "occludes the lights (shadows the dust and surfaces)");
  g.visible = r.boolean("visible", true, "seen by camera rays (a receiving surface)");
  if (g.kind == GeometryKind::kObj) {
    g.path = resolve_path(r.required_string("path", "OBJ file, relative to the scene file"), base_dir);
    g.up_axis = r.choice("up_axis", "z", {"z", "y"},
                         "the file's up axis: z = world axes; y = Y-up (Blender's default OBJ export: "
                         "file (x, y, z) is world (x, -z, y))") == "y"
                    ? UpAxis::kY
                    : UpAxis::kZ;
  }
  if (g.kind == GeometryKind::kQuad) {
    g.corner = v3(r.vec3("corner", {0, 0, 0}, "world units", "quad: one corner", world_range()));
    g.edge_u = v3(r.vec3("u", {1, 0, 0}, "world units", "quad: first edge from the corner", world_range()));
    g.edge_v = v3(r.vec3("v", {0, 1, 0}, "world units", "quad: second edge from the corner", world_range()));
    if (glm::length(glm::cross(g.edge_u, g.edge_v)) < 1e-20) r.fail("v", "an edge not parallel to u");
  }
  if (g.kind == GeometryKind::kBox) {
    g.box_min = v3(r.vec3("min", {0, 0, 0}, "world units", "box: minimum corner (before rotation)", world_range()));
    g.box_max = v3(r.vec3("max", {1, 1, 1}, "world units", "box: maximum corner (before rotation)", world_range()));
    for (int i = 0; i < 3; ++i)
      if (!(g.box_max[i] > g.box_min[i])) r.fail("max", "a corner greater than min on every axis");
  }
  if (g.kind != GeometryKind::kQuad) {
    g.rotate_deg = v3(r.vec3("rotate", {0, 0, 0}, "degrees",
                             "rotation about X, then Y, then Z (box: about its centre; obj: about the origin)"));
    g.translate = v3(r.vec3("translate", {0, 0, 0}, "world units", "translation, applied last", world_range()));
    g.scale = v3(r.vec3("scale", {1, 1, 1}, "", "per-axis scale, applied first", Range::positive()));
  }
  r.finish();
  return g;
}

VolumeDesc read_volume(ParamReader r, const std::string& base_dir) {
  VolumeDesc v;
  v.path = resolve_path(r.required_string("path", ".vdb file written by shaft-bake, relative to the scene file"),
                        base_dir);
  v.density_grid = r.string("density_grid", "density", "name of the FloatGrid of d̄");
  v.direction_grid = r.string("direction_grid", "direction", "name of the Vec3SGrid of neighbour directions");
  v.translate = v3(r.vec3("translate", {0, 0, 0}, "world units", "moves the volume, applied after scale", world_range()));
  v.scale = r.number("scale", 1.0, "", "uniform scale of the volume about the origin", Range::positive());
  r.finish();
  return v;
}

// A coefficient that is a number (grey) or an RGB triple [r, g, b] (coloured dust).
dvec3 number_or_rgb(ParamReader& r, const Json& raw, const std::string& key, double fallback, const char* unit,
                    const char* doc, Range range) {
  if (raw.is_object() && raw.contains(key) && raw[key].is_array())
    return v3(r.vec3(key, {fallback, fallback, fallback}, unit, doc, range));
  return dvec3(r.number(key, fallback, unit, doc, range));
}

Json rgb_json(const dvec3& v) { return v.x == v.y && v.y == v.z ? Json(v.x) : j3(v); }

ModelParams read_model(ParamReader r, const Json& raw) {
  ModelParams m;
  const std::string name = r.choice("name", "shaft", {"shaft", "physical"},
                                    "the rendering model: the paper's, or single scattering (docs/physical.md)");
  m.kind = name == "physical" ? ModelKind::kPhysical : ModelKind::kShaft;
  // A preset knob of both models (the physical model ignores it).
  m.neighbours = int(r.integer("neighbours", 1, "", "neighbour particles per step (paper §5: first and second closest)", 1, 8));
  // Both models' keys are read whatever the name, so that one scene renders with either
  // (`--set model.name=physical`); each model uses its own.
  m.density_scale = number_or_rgb(r, raw, "density_scale", 1.0, "1/world unit",
                                  "physical: scattering coefficient σ_s = density_scale · d̄; a number or [r, g, b]",
                                  Range::non_negative());
  m.absorption = number_or_rgb(r, raw, "absorption", 0.0, "1/world unit",
                               "physical: absorption coefficient σ_a = absorption · d̄; a number or [r, g, b]",
                               Range::non_negative());
  m.g = r.number("g", 0.0, "", "physical: Henyey–Greenstein anisotropy (0 isotropic, > 0 forward)",
                 Range::open(-1.0, 1.0));
  m.unit = r.number("unit", 0.0, "world units",
                    "particle cell, the paper's unit space (0: the value the grid records, else its voxel size)",
                    Range::closed(0, 1e9));
  m.k_c = r.number("k_c", 7.0, "units", "neighbour distance scale, D_i = k_c (1 - d̄) (Eq. 3)", Range::non_negative());
  m.c1 = r.number("c1", 0.05, "", "β = ((1 - d̄) + c1) c2 (Eq. 5)", Range::non_negative());
  m.c2 = number_or_rgb(r, raw, "c2", 0.03, "1/unit",
                       "β = ((1 - d̄) + c1) c2 (Eq. 5); a number or [r, g, b] (coloured scattering)",
                       Range::non_negative());
  m.k_d = r.number("k_d", 1.0, "", "diffuse coefficient of the particle radiance L_p (Eq. 9)", Range::non_negative());
  m.k_s = r.number("k_s", 0.0, "", "specular coefficient of L_p (Eq. 8, dropped by the paper: 0)", Range::non_negative());
  m.phong_n = r.number("phong_n", 10.0, "", "Phong exponent of the specular lobe (Sun's G_n)", Range::closed(1, 1000));
  m.exponent = r.number("exponent", 0.4, "", "Eq. 1 weight 1 - (1 - d̄)^exponent", Range::positive());
  m.io_gain = r.number("io_gain", 1.0, "", "constant multiplying I_o (paper §7)", Range::non_negative());
  m.io_weight = r.choice("io_weight", "constant", {"constant", "density"},
                         "I_o times a constant (the paper) or times d̄ / io_reference (σ_s of the local dust)") ==
                        "density"
                    ? IoWeight::kDensity
                    : IoWeight::kConstant;
  m.io_reference = r.number("io_reference", 0.5, "", "io_weight density: the d̄ whose I_o weight is 1",
                            Range::left_open(0, 1));
  m.neighbour_occlusion = r.boolean("neighbour_occlusion", true,
                                    "a neighbour particle behind a shadow caster does not light R_i");
  m.is_gain = r.number("is_gain", 1.0, "", "constant multiplying I_s; 0 turns the term off", Range::non_negative());
  const std::string tsp = r.choice("t_sp", "paper", {"paper", "sun05"},
                                   "T_sp: paper App. A d̄/|C_i - R_i| (units) or Sun05 β D_sp");
  m.t_sp = tsp == "paper" ? TspForm::kPaper : TspForm::kSun05;
  m.t_sp_min = r.number("t_sp_min", 1e-2, "", "lower clamp of T_sp (the paper form → 0 as d̄ → 0)", Range::positive());
  m.t_sp_max = r.number("t_sp_max", 50.0, "", "upper clamp of T_sp (the paper form → ∞ as d̄ → 1)", Range::positive());
  if (m.t_sp_max < m.t_sp_min) r.fail("t_sp_max", "a value >= t_sp_min");
  r.finish();
  return m;
}

RenderParams read_render(ParamReader r, const Json& raw, ParamDocs* docs) {
  RenderParams p;
  p.preset = r.choice("preset", "preview", preset_names(), "the preset whose knobs are the defaults");
  p.step_voxels = r.number("step", 1.0, "voxels", "march step Δ", Range::closed(1e-3, 1e3));
  const std::string sh = r.choice("shadow", "shadow_map", {"auto", "shadow_map", "exact", "none"},
                                  "shadowing; auto = shadow_map; no casters = no shadow work");
  p.shadow = sh == "auto" ? ShadowMode::kAuto
             : sh == "shadow_map" ? ShadowMode::kShadowMap
             : sh == "exact" ? ShadowMode::kExact
                             : ShadowMode::kNone;
  p.shadow_map_size = int(r.integer("shadow_map_size", 1024, "texels", "shadow map edge (per cube face)", 16, 8192));
  p.shadow_pcf = int(r.integer("shadow_pcf", 1, "texels", "PCF filter radius (0: one bilinear tap)", 0, 8));
  p.spp = int(r.integer("spp", 1, "", "samples per pixel", 1, 4096));
  p.seed = uint64_t(r.integer("seed", 0, "", "seed of the samples (sub-pixel positions, march jitter)", 0, std::numeric_limits<int64_t>::max()));
  const std::string sun = r.choice("sun05", "table", {"table", "fine", "exact"},
                                   "Sun05 G0: default tables, 4x finer tables, or quadrature (ms per call)");
  p.sun05 = sun == "exact" ? Sun05Mode::kExact : sun == "fine" ? Sun05Mode::kFine : Sun05Mode::kTable;
  p.filter = r.choice("density_filter", "nearest", {"nearest", "trilinear"}, "density lookup") == "trilinear"
                 ? DensityFilter::kTrilinear
                 : DensityFilter::kNearest;
  p.tile_size = int(r.integer("tile_size", 16, "pixels", "edge of a parallel work tile", 1, 1024));
  // A number of stops, or "auto" (default): the 99th percentile of the luminance goes to
  // the tone curve's knee (docs/render.md "Preview").
  if (raw.is_object() && raw.contains("exposure") && raw["exposure"].is_string()) {
    r.declare("exposure");
    if (raw["exposure"] != "auto") r.fail("exposure", "a number of stops in [-64, 64] or \"auto\"");
    p.exposure_auto = true;
  } else if (raw.is_object() && raw.contains("exposure")) {
    p.exposure = r.number("exposure", 0.0, "stops", "", Range::closed(-64, 64));
    p.exposure_auto = false;
  } else {
    r.declare("exposure");
  }
  if (docs)
    docs->push_back({r.path() + ".exposure", "number", "\"auto\"", "stops",
                     "exposure of the --preview picture, or \"auto\": the 99th percentile of luminance at the tone "
                     "curve's knee (0.7)"});
  p.skip_dark = r.boolean("skip_dark", true,
                          "skip march samples that a shadow map proves dark within the neighbour reach (same image, faster)");
  p.light_cache = r.choice("light_cache", "off", {"off", "voxels"},
                           "paper model: I_o and diffuse I_s per voxel, computed once where needed and interpolated "
                           "(faster, slightly blurred; docs/render.md)") == "voxels";
  p.transmittance = r.choice("transmittance", "volume", {"volume", "march"},
                             "physical: medium transmittance toward the lights from a light-space volume, or marched") ==
                            "march"
                        ? LightTransmittance::kMarch
                        : LightTransmittance::kVolume;
  p.light_volume_cell = r.number("light_volume_cell", 1.0, "voxels",
                                 "physical: cell of the light-space transmittance volume (march: the shadow-ray step)",
                                 Range::closed(0.05, 64));
  p.min_transmittance = r.number("min_transmittance", 1e-4, "",
                                 "physical: a ray stops when its transmittance falls below this (0: never)",
                                 Range::closed(0, 0.5));
  r.finish();
  return p;
}

// Fills the render object with the preset's values where the file did not set them.
void merge_preset(Json& render, const std::string& preset, bool override_file) {
  const Json values = preset_values(preset);
  for (const auto& item : values.items())
    if (override_file || !render.contains(item.key())) render[item.key()] = item.value();
  render["preset"] = preset;
}

}  // namespace

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> names{"draft", "preview", "final", "reference"};
  return names;
}

Json preset_values(const std::string& name) {
  // Coarse to fine; docs/trade.md measures each against `reference` (the converged answer).
  // Values follow the measured trade study (docs/trade.md): trilinear density everywhere
  // (nearest is a different answer, not a coarser one: −65 % bias on sparse dust), small
  // shadow maps at low spp (PCF's blur is closer to the converged edge than a sharp map),
  // light volumes at 4/2/1 voxels (finer cells cost time below the march's own error), and
  // `final` spends its time on stratified samples and neighbours rather than on the step
  // (8 spp at step 1 beat 4 spp at step 0.5 on every scene; 1024² is the map for 8 spp).
  if (name == "draft")
    return {{"step", 2.0}, {"shadow", "shadow_map"}, {"shadow_map_size", 256}, {"shadow_pcf", 1},
            {"sun05", "table"}, {"density_filter", "trilinear"}, {"spp", 1}, {"neighbours", 1},
            {"light_cache", "off"}, {"transmittance", "volume"}, {"light_volume_cell", 4.0}, {"min_transmittance", 1e-2}};
  if (name == "preview")
    return {{"step", 1.0}, {"shadow", "shadow_map"}, {"shadow_map_size", 512}, {"shadow_pcf", 1},
            {"sun05", "table"}, {"density_filter", "trilinear"}, {"spp", 1}, {"neighbours", 2},
            {"light_cache", "off"}, {"transmittance", "volume"}, {"light_volume_cell", 2.0}, {"min_transmittance", 1e-3}};
  if (name == "final")
    return {{"step", 1.0}, {"shadow", "shadow_map"}, {"shadow_map_size", 1024}, {"shadow_pcf", 1},
            {"sun05", "table"}, {"density_filter", "trilinear"}, {"spp", 8}, {"neighbours", 4},
            {"light_cache", "off"}, {"transmittance", "volume"}, {"light_volume_cell", 1.0}, {"min_transmittance", 1e-4}};
  if (name == "reference")
    return {{"step", 0.25}, {"shadow", "exact"}, {"shadow_map_size", 4096}, {"shadow_pcf", 2},
            {"sun05", "fine"}, {"density_filter", "trilinear"}, {"spp", 64}, {"neighbours", 4},
            {"light_cache", "off"}, {"transmittance", "volume"}, {"light_volume_cell", 0.25}, {"min_transmittance", 1e-6}};
  const std::string near = nearest_word(name, preset_names());
  throw InputError("preset \"" + name + "\": expected one of draft, preview, final, reference" +
                   (near.empty() ? "" : " (did you mean \"" + near + "\"?)"));
}

Scene parse_scene(Json doc, const std::string& file, const std::string& base_dir, const SceneOptions& options) {
  if (!doc.is_object()) throw InputError(file + ": top level: expected an object");
  // "model": "physical" is short for "model": {"name": "physical"}.
  if (doc.contains("model") && doc["model"].is_string()) doc["model"] = Json{{"name", doc["model"]}};
  // Presets: "neighbours" is a model knob but belongs to the speed/accuracy trade.
  {
    Json& render = doc["render"];
    if (render.is_null()) render = Json::object();
    if (!render.is_object()) throw InputError(file + ": render: expected an object, found " + render.dump());
    std::string preset = "preview";
    if (render.contains("preset")) {
      if (!render["preset"].is_string()) throw InputError(file + ": render.preset: expected a string");
      preset = render["preset"].get<std::string>();
    }
    std::string source = file + ": render.preset";
    // --set render.preset=X picks the preset as --preset X does (its knobs override the file's).
    std::string set_preset;
    for (const auto& o : options.overrides)
      if (o.rfind("render.preset=", 0) == 0) set_preset = o;
    const bool cli = !options.preset.empty() || !set_preset.empty();
    if (!set_preset.empty()) {
      Json v;
      try {
        v = Json::parse(set_preset.substr(14));
      } catch (const Json::exception&) {
        v = set_preset.substr(14);
      }
      if (!v.is_string()) throw InputError("--set " + set_preset + ": render.preset: expected a preset name");
      preset = v.get<std::string>();
      source = "--set " + set_preset + ": render.preset";
    } else if (!options.preset.empty()) {
      preset = options.preset;
      source = "--preset " + options.preset;
    }
    Json neighbours_holder = Json::object();
    if (doc.contains("model") && doc["model"].is_object() && doc["model"].contains("neighbours"))
      neighbours_holder["neighbours"] = doc["model"]["neighbours"];
    try {
      (void)preset_values(preset);
    } catch (const InputError& e) {
      throw InputError(source + ": " + e.what());
    }
    merge_preset(render, preset, cli);
    if (!cli && neighbours_holder.contains("neighbours")) render["neighbours"] = neighbours_holder["neighbours"];
    if (doc.contains("model") && !doc["model"].is_object())
      throw InputError(file + ": model: expected an object, found " + doc["model"].dump());
    doc["model"]["neighbours"] = render["neighbours"];
    render.erase("neighbours");
  }
  // Shorthands work on the command line as in a file: --set model=physical sets model.name.
  std::vector<std::string> overrides;
  for (const auto& o : options.overrides) {
    const auto eq = o.find('=');
    const std::string key = eq == std::string::npos ? o : o.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : o.substr(eq + 1);
    const bool object_value = !value.empty() && value.front() == '{';
    overrides.push_back(key == "model" && eq != std::string::npos && !object_value ? "model.name=" + value : o);
  }
  for (const auto& o : overrides) apply_override(doc, o);
  if (doc.contains("model") && doc["model"].is_string()) doc["model"] = Json{{"name", doc["model"]}};
  // A --set that replaced the whole model object keeps the preset's neighbour count.
  if (doc.contains("model") && doc["model"].is_object() && !doc["model"].contains("neighbours") &&
      doc.contains("render") && doc["render"].is_object() && doc["render"].contains("preset") &&
      doc["render"]["preset"].is_string()) {
    const std::string p = doc["render"]["preset"].get<std::string>();
    if (std::find(preset_names().begin(), preset_names().end(), p) != preset_names().end())
      doc["model"]["neighbours"] = preset_values(p)["neighbours"];
  }

  Scene s;
  s.file = file;
  ParamReader root(doc, file, "", options.docs);
  root.attribute_overrides(overrides);
  const int64_t version = root.integer("version", 1, "", "scene format version (this is version 1)", 1, 1000);
  if (version != 1) root.fail("version", "1 (the only version this shaft-render reads)");
  const Json& cam = doc.contains("camera") ? doc["camera"] : Json::object();
  s.camera = read_camera(root.object("camera", "the pinhole camera"), cam, options.docs);
  for (auto& lr : root.object_array("lights", "light sources")) s.lights.push_back(read_light(lr));
  if (s.lights.empty()) root.fail("lights", "at least one light");
  for (auto& gr : root.object_array("geometry", "occluders and receiving surfaces"))
    s.geometry.push_back(read_geometry(gr, base_dir));
  s.volume = read_volume(root.object("volume", "the dust grids"), base_dir);
  s.model = read_model(root.object("model", "the rendering model and its constants"),
                       doc.contains("model") ? doc["model"] : Json::object());
  s.render = read_render(root.object("render", "render knobs (presets set most of them)"), doc["render"], options.docs);
  // Keyframes: tracks named by the value they animate, read here (not by ParamReader, whose
  // keys are fixed names); shaft-render --frames applies them per frame.
  root.declare("keys");
  if (options.docs) document_keys(*options.docs);
  if (doc.contains("keys")) s.keys = parse_keys(doc["keys"], file, s.lights.size());
  root.finish();
  s.resolved = scene_to_json(s);
  return s;
}

Scene load_scene(const std::string& path, const SceneOptions& options) {
  Json doc = read_json_file(path);
  const std::string dir = fs::absolute(fs::path(path)).parent_path().string();
  return parse_scene(std::move(doc), path, dir, options);
}

Json scene_to_json(const Scene& s) {
  Json j;
  j["version"] = 1;
  const Camera& c = s.camera;
  j["camera"] = {{"from", j3(c.from)}, {"to", j3(c.to)}, {"up", j3(c.up)}, {"fov", c.fov_deg},
                 {"resolution", {c.width, c.height}}, {"pixel_aspect", c.pixel_aspect}};
  j["lights"] = Json::array();
  for (const Light& l : s.lights) {
    Json lj;
    lj["type"] = l.type == LightType::kSpot          ? "spot"
                 : l.type == LightType::kPoint       ? "point"
                 : l.type == LightType::kDirectional ? "directional"
                                                     : "ambient";
    lj["intensity"] = l.intensity;
    lj["color"] = j3(l.color);
    if (l.type == LightType::kAmbient) {
      j["lights"].push_back(lj);
      continue;
    }
    if (l.type != LightType::kDirectional) lj["position"] = j3(l.position);
    if (l.type != LightType::kPoint) lj["direction"] = j3(l.direction);
    if (l.type == LightType::kSpot) {
      lj["cone_angle"] = l.cone_angle_deg;
      lj["soft_edge"] = l.soft_edge_deg;
      lj["axis_cosine"] = l.axis_cosine;
    }
    if (l.type == LightType::kDirectional) lj["distance"] = l.distance;
    j["lights"].push_back(lj);
  }
  j["geometry"] = Json::array();
  for (const GeometryItem& g : s.geometry) {
    Json gj;
    gj["type"] = g.kind == GeometryKind::kObj ? "obj" : g.kind == GeometryKind::kQuad ? "quad" : "box";
    gj["albedo"] = j3(g.albedo);
    gj["casts_shadow"] = g.casts_shadow;
    gj["visible"] = g.visible;
    if (g.kind == GeometryKind::kObj) {
      gj["path"] = g.path;
      gj["up_axis"] = g.up_axis == UpAxis::kY ? "y" : "z";
    }
    if (g.kind == GeometryKind::kQuad) {
      gj["corner"] = j3(g.corner);
      gj["u"] = j3(g.edge_u);
      gj["v"] = j3(g.edge_v);
    }
    if (g.kind == GeometryKind::kBox) {
      gj["min"] = j3(g.box_min);
      gj["max"] = j3(g.box_max);
    }
    if (g.kind != GeometryKind::kQuad) {
      gj["rotate"] = j3(g.rotate_deg);
      gj["translate"] = j3(g.translate);
      gj["scale"] = j3(g.scale);
    }
    j["geometry"].push_back(gj);
  }
  j["volume"] = {{"path", s.volume.path}, {"density_grid", s.volume.density_grid},
                 {"direction_grid", s.volume.direction_grid}, {"translate", j3(s.volume.translate)},
                 {"scale", s.volume.scale}};
  const ModelParams& m = s.model;
  j["model"] = {{"name", m.kind == ModelKind::kPhysical ? "physical" : "shaft"},
                {"unit", m.unit}, {"k_c", m.k_c}, {"c1", m.c1}, {"c2", rgb_json(m.c2)}, {"k_d", m.k_d},
                {"k_s", m.k_s}, {"phong_n", m.phong_n},
                {"exponent", m.exponent}, {"io_gain", m.io_gain},
                {"io_weight", m.io_weight == IoWeight::kDensity ? "density" : "constant"},
                {"io_reference", m.io_reference}, {"is_gain", m.is_gain},
                {"neighbour_occlusion", m.neighbour_occlusion},
                {"t_sp", m.t_sp == TspForm::kPaper ? "paper" : "sun05"}, {"t_sp_min", m.t_sp_min},
                {"t_sp_max", m.t_sp_max}, {"neighbours", m.neighbours},
                {"density_scale", rgb_json(m.density_scale)}, {"absorption", rgb_json(m.absorption)}, {"g", m.g}};
  const RenderParams& r = s.render;
  const char* shadow = r.shadow == ShadowMode::kAuto ? "auto"
                       : r.shadow == ShadowMode::kShadowMap ? "shadow_map"
                       : r.shadow == ShadowMode::kExact ? "exact"
                                                        : "none";
  j["render"] = {{"preset", r.preset}, {"step", r.step_voxels}, {"shadow", shadow},
                 {"shadow_map_size", r.shadow_map_size}, {"shadow_pcf", r.shadow_pcf}, {"spp", r.spp},
                 {"seed", r.seed}, {"sun05", r.sun05 == Sun05Mode::kExact ? "exact" : r.sun05 == Sun05Mode::kFine ? "fine" : "table"},
                 {"density_filter", r.filter == DensityFilter::kTrilinear ? "trilinear" : "nearest"},
                 {"tile_size", r.tile_size}, {"exposure", r.exposure_auto ? Json("auto") : Json(r.exposure)},
                 {"skip_dark", r.skip_dark}, {"light_cache", r.light_cache ? "voxels" : "off"},
                 {"transmittance", r.transmittance == LightTransmittance::kMarch ? "march" : "volume"},
                 {"light_volume_cell", r.light_volume_cell}, {"min_transmittance", r.min_transmittance}};
  return j;
}

std::array<double, 16> world_to_camera(const Camera& c) {
  const dvec3 fwd = glm::normalize(c.to - c.from);
  const dvec3 right = glm::normalize(glm::cross(fwd, c.up));
  const dvec3 up = glm::cross(right, fwd);
  const dvec3 axes[3] = {right, up, fwd};
  std::array<double, 16> m{};
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) m[size_t(i * 4 + j)] = axes[j][i];
    m[size_t(12 + j)] = -glm::dot(c.from, axes[j]);
  }
  m[15] = 1;
  return m;
}

std::array<double, 16> world_to_ndc(const Camera& c) {
  // The camera's pinhole as render() traces it: pixel x at u = (2x/w − 1)·tan(fov/2)·aspect.
  const double t = std::tan(c.fov_deg * 3.14159265358979323846 / 360.0);
  const double aspect = double(c.width) / double(c.height);
  double p[16] = {};
  p[0 * 4 + 0] = 0.5 / (t * aspect);  // X = x/(2 t a) + z/2 → X/z = ½ + u/2
  p[2 * 4 + 0] = 0.5;
  p[1 * 4 + 1] = -0.5 / t;            // Y = −y/(2t) + z/2: y down, as in the image
  p[2 * 4 + 1] = 0.5;
  p[3 * 4 + 2] = 1.0;                 // Z = 1 → 1/z after the division
  p[2 * 4 + 3] = 1.0;                 // W = z
  const std::array<double, 16> w = world_to_camera(c);
  std::array<double, 16> m{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) m[size_t(i * 4 + j)] += w[size_t(i * 4 + k)] * p[k * 4 + j];
  return m;
}

std::string scene_reference() {
  // A template with one element of each kind, so that every type's keys are documented.
  Json doc = {{"version", 1},
              {"lights", Json::array({{{"type", "spot"}}, {{"type", "point"}}, {{"type", "directional"}}, {{"type", "ambient"}}})},
              {"geometry", Json::array({{{"type", "obj"}, {"path", "mesh.obj"}}, {{"type", "quad"}}, {{"type", "box"}}})},
              {"volume", {{"path", "dust.vdb"}}}};
  ParamDocs docs;
  SceneOptions opt;
  opt.docs = &docs;
  parse_scene(doc, "(reference)", ".", opt);
  for (auto& d : docs) {
    for (const char* k : {"lights[", "geometry["}) {
      const auto p = d.path.find(k);
      if (p != std::string::npos) {
        const auto close = d.path.find(']', p);
        d.path.replace(p, close - p + 1, std::string(k) + "]");
      }
    }
  }
  // Collapse the array elements' duplicates, keeping the first occurrence; objects and
  // arrays are optional (their members have the defaults), except the lights and volume.
  ParamDocs unique;
  const Json preview = preset_values("preview");
  for (auto& d : docs) {
    // Required: the volume (its path) and at least one light; everything else has a default.
    if (d.path == "volume" || d.path == "lights") d.fallback = "";
    // A preset is always applied (render.preset, default "preview"): its value is what a
    // render gets, so that is the default shown, with every preset's value beside it.
    const std::string key = d.path.rfind("render.", 0) == 0 ? d.path.substr(7)
                            : d.path == "model.neighbours"  ? std::string("neighbours")
                                                            : std::string();
    if (!key.empty() && preview.contains(key)) {
      d.fallback = preview[key].dump();
      std::string list;
      for (const auto& p : preset_names()) list += (list.empty() ? "" : ", ") + p + " " + preset_values(p)[key].dump();
      d.doc += " (set by the preset: " + list + ")";
    }
    bool seen = false;
    for (const auto& u : unique) seen = seen || (u.path == d.path);
    if (!seen) unique.push_back(d);
  }
  return "Scene keys (shaft-render scene format, version 1). Paths are relative to the scene file.\n"
         "Lights: spot keys = type, intensity, color, position, direction, cone_angle, soft_edge, axis_cosine;\n"
         "point = type, intensity, color, position; directional = type, intensity, color, direction, distance;\n"
         "ambient = type, intensity (the uniform sky's radiance), color: unshadowed, lights surfaces (and the medium\n"
         "in the physical model).\n"
         "Geometry: obj = path, up_axis + rotate/translate/scale; quad = corner, u, v; box = min, max + rotate/translate/scale.\n"
         "Presets (render.preset or --preset): draft, preview, final, reference. A preset is always applied\n"
         "(default preview): the defaults below are preview's, and each preset's value is listed beside it.\n"
         "(required): the scene must give it.\n\n" +
         format_param_docs(unique);
}

}  // namespace shaft
