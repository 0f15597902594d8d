#include "shaft/bake/recipe.h"

#include <cmath>
#include <filesystem>

#include "shaft/core/error.h"

namespace fs = std::filesystem;

namespace shaft {
namespace {

constexpr int64_t kMaxSeed = int64_t(1) << 53;  // exactly representable in JSON numbers

const char* kVoxels = "voxels";
const char* kWorld = "world units";
const char* kPerWorld = "1/world unit";

Vec3 normalized(const Vec3& v, ParamReader& r, const std::string& key) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (!(n > 1e-12)) r.fail(key, "a non-zero vector");
  return {v[0] / n, v[1] / n, v[2] / n};
}

void read_gabor(ParamReader& r, GaborParams& g, uint64_t seed) {
  g.frequency = r.number("frequency", 2.0, "cycles/world unit", "F0, the kernel's frequency", Range::non_negative());
  g.bandwidth = r.number("bandwidth", 1.0, kPerWorld, "a, envelope exp(-pi a^2 r^2) width", Range::positive());
  g.impulses_per_cell =
      r.number("impulses_per_cell", 16.0, "", "mean Poisson impulse count per cell", Range::left_open(0, 1e4));
  g.isotropic = r.boolean("isotropic", true, "random orientation per impulse (false: fixed orientation)");
  g.orientation = normalized(r.vec3("orientation", {0, 0, 1}, "", "omega0, the anisotropic orientation"), r,
                             "orientation");
  g.truncation = r.number("truncation", 0.05, "", "t, kernel cut-off relative to its peak", Range::open(0, 1));
  g.seed = seed;
}

DriverSpec::Falloff read_falloff(ParamReader& r) {
  const std::string f = r.choice("falloff", "linear", {"linear", "smooth", "gaussian"}, "profile between the two values");
  if (f == "smooth") return DriverSpec::Falloff::kSmooth;
  if (f == "gaussian") return DriverSpec::Falloff::kGaussian;
  return DriverSpec::Falloff::kLinear;
}

std::string resolve_path(const std::string& path, const std::string& recipe_file) {
  if (path.empty() || fs::path(path).is_absolute()) return path;
  const fs::path base = fs::path(recipe_file).parent_path();
  if (recipe_file.empty() || recipe_file.front() == '(') return path;
  return (base / path).lexically_normal().string();
}

DriverSpec read_driver(ParamReader& r, uint64_t seed, const std::string& file) {
  DriverSpec d;
  const std::string type = r.choice("type", "white", {"white", "gabor", "gradient", "radial", "grid"},
                                    "what drives u(p)");
  if (type == "white") {
    d.type = DriverSpec::Type::kWhite;
  } else if (type == "gabor") {
    d.type = DriverSpec::Type::kGabor;
    read_gabor(r, d.gabor, seed);
    d.contrast = r.number("contrast", 1.0, "", "u = clamp(0.5 + contrast*N/(6 sigma_N))", Range::non_negative());
  } else if (type == "gradient") {
    d.type = DriverSpec::Type::kGradient;
    d.from = r.vec3("from", {0, 0, -1}, kWorld, "point where u = value_from");
    d.to = r.vec3("to", {0, 0, 1}, kWorld, "point where u = value_to");
    const double dx = d.to[0] - d.from[0], dy = d.to[1] - d.from[1], dz = d.to[2] - d.from[2];
    if (!(dx * dx + dy * dy + dz * dz > 0)) r.fail("to", "a point different from `from`");
  } else if (type == "radial") {
    d.type = DriverSpec::Type::kRadial;
    d.center = r.vec3("center", {0, 0, 0}, kWorld, "point where u = value_from");
    d.radius = r.number("radius", 1.0, kWorld, "distance where u reaches value_to", Range::positive());
  } else {
    d.type = DriverSpec::Type::kGrid;
    d.file = resolve_path(r.required_string("file", "a .vdb holding a scalar grid (relative to the recipe)"), file);
    d.grid_name = r.string("grid", "density", "name of the float grid in that file");
    d.grid_min = r.number("min", 0.0, "grid value", "grid value mapped to u = 0");
    d.grid_max = r.number("max", 1.0, "grid value", "grid value mapped to u = 1");
    if (!(d.grid_max > d.grid_min)) r.fail("max", "a value above min (" + std::to_string(d.grid_min) + ")");
  }
  if (d.type == DriverSpec::Type::kGradient || d.type == DriverSpec::Type::kRadial) {
    d.value_from = r.number("value_from", 1.0, "", "u at the start", Range::closed(0, 1));
    d.value_to = r.number("value_to", 0.0, "", "u at the end", Range::closed(0, 1));
    d.falloff = read_falloff(r);
  }
  r.finish();
  return d;
}

void read_domain(ParamReader r, DomainSpec& d) {
  d.voxel_size = r.number("voxel_size", 0.02, kWorld, "edge of one voxel (an accuracy knob once unit is fixed)",
                          Range::left_open(0, 1e9));
  d.unit = r.number("unit", kDefaultUnit, kWorld,
                    "particle cell, the paper's unit space: white driver and hashed directions belong to the cell, "
                    "interpolated between cell centres (a length: changing voxel_size keeps the look)",
                    Range::left_open(0, 1e9));
  if (d.unit / d.voxel_size > 1e6 || d.voxel_size / d.unit > 1e6)
    r.fail("unit", "a particle cell within 1e6 of voxel_size (" + std::to_string(d.voxel_size) + ")");
  d.falloff = r.number("falloff", 0.0, kWorld,
                       "soft boundary: width over which d and the paper model's I_o ramp to 0 toward the domain's "
                       "surface (0: a hard edge)",
                       Range::closed(0, 1e9));
  const std::string shape = r.choice("shape", "box", {"box", "sphere", "cone"}, "region whose voxels are active");
  if (shape == "box") {
    d.shape = DomainSpec::Shape::kBox;
    d.min = r.vec3("min", {-1, -1, -1}, kWorld, "box minimum corner");
    d.max = r.vec3("max", {1, 1, 1}, kWorld, "box maximum corner");
    for (int i = 0; i < 3; ++i)
      if (!(d.max[i] > d.min[i])) r.fail("max", "each component above min's");
  } else if (shape == "sphere") {
    d.shape = DomainSpec::Shape::kSphere;
    d.center = r.vec3("center", {0, 0, 0}, kWorld, "sphere centre");
    d.radius = r.number("radius", 1.0, kWorld, "sphere radius", Range::positive());
  } else {
    d.shape = DomainSpec::Shape::kCone;
    d.apex = r.vec3("apex", {0, 0, 2}, kWorld, "cone apex (the light's position)");
    d.axis = normalized(r.vec3("axis", {0, 0, -1}, "", "cone axis (normalised)"), r, "axis");
    d.half_angle_deg = r.number("half_angle", 20.0, "degrees", "cone half angle", Range::open(0, 89.9));
    d.length = r.number("length", 4.0, kWorld, "cone length along its axis", Range::positive());
    // The neighbour reach is k_c = 7 particle cells: 7 voxels when unit is the voxel size.
    d.dilate_voxels = r.number("dilate", 7.0 * d.unit_voxels(), kVoxels,
                               "margin around the cone (default: the neighbour reach k_c = 7 units)",
                               Range::non_negative());
  }
  r.finish();
}

void read_density(ParamReader r, DensitySpec& d, uint64_t seed, const std::string& file) {
  const std::string model = r.choice("model", "lognormal", {"lognormal", "gabor"}, "density model (paper Eq. 2, or Gabor noise)");
  if (model == "lognormal") {
    d.model = DensitySpec::Model::kLogNormal;
    d.mu = r.number("mu", 0.5, "ln(driver)", "mu of the log-normal CDF (paper Eq. 2)", Range::closed(-1e6, 1e6));
    // σ = 0 is refused (the issue's "σ ≤ 0" is bad input); tiny σ is the step limit.
    d.sigma = r.number("sigma", 0.5, "ln(driver)", "sigma of the log-normal CDF (tiny: a step at e^mu)",
                       Range::left_open(0, 1e300));
    d.x_min = r.number("x_min", 0.0, "", "driver value x at u = 0", Range::closed(-1e300, 1e300));
    d.x_max = r.number("x_max", 10.0, "", "driver value x at u = 1", Range::closed(-1e300, 1e300));
    if (!(d.x_max > d.x_min)) r.fail("x_max", "a value above x_min (" + std::to_string(d.x_min) + ")");
    const std::string combine =
        r.choice("combine", "multiply", {"multiply", "min", "max", "mean"}, "how several drivers' u combine");
    d.combine = combine == "min"    ? DensitySpec::Combine::kMin
                : combine == "max"  ? DensitySpec::Combine::kMax
                : combine == "mean" ? DensitySpec::Combine::kMean
                                    : DensitySpec::Combine::kMultiply;
    if (r.has("drivers")) {
      auto list = r.object_array("drivers", "fields u(p) in [0,1], combined (default: one white driver)");
      if (list.empty()) r.fail("drivers", "at least one driver");
      uint64_t k = 0;
      for (auto& dr : list) d.drivers.push_back(read_driver(dr, seed + 0x9E37 * k++, file));
    } else {
      r.object_array("drivers", "fields u(p) in [0,1], combined (default: one white driver)");
      d.drivers.push_back(DriverSpec{});
    }
  } else {
    d.model = DensitySpec::Model::kGabor;
    ParamReader g = r.object("gabor", "Gabor noise parameters");
    read_gabor(g, d.gabor, seed);
    g.finish();
    d.contrast = r.number("contrast", 1.0, "", "d = clamp(0.5 + contrast*N/(6 sigma_N) + offset, 0, 1)",
                          Range::non_negative());
    d.offset = r.number("offset", 0.0, "", "added to d before clamping", Range::closed(-1, 1));
  }
  r.finish();
}

void read_direction(ParamReader r, DirectionSpec& d, uint64_t seed) {
  const std::string model =
      r.choice("model", "uniform", {"uniform", "fibonacci", "gabor", "none"}, "direction field (paper Eq. 4)");
  if (model == "uniform") {
    d.model = DirectionSpec::Model::kUniform;
  } else if (model == "fibonacci") {
    d.model = DirectionSpec::Model::kFibonacci;
    d.count = uint32_t(r.integer("count", 64, "", "number of equidistributed directions", 1, 1 << 24));
  } else if (model == "gabor") {
    d.model = DirectionSpec::Model::kGabor;
    ParamReader g = r.object("gabor", "Gabor noise for the three components");
    read_gabor(g, d.gabor, seed ^ 0xD1B54A32D192ED03ull);
    g.finish();
  } else {
    d.model = DirectionSpec::Model::kNone;
  }
  r.finish();
}

void read_output(ParamReader r, OutputSpec& o) {
  o.density_name = r.string("density_grid", "density", "name of the density grid");
  o.direction_name = r.string("direction_grid", "direction", "name of the direction grid");
  if (o.density_name.empty()) r.fail("density_grid", "a non-empty name");
  if (o.direction_name.empty() || o.direction_name == o.density_name)
    r.fail("direction_grid", "a non-empty name different from density_grid");
  o.half_float = r.boolean("half_float", false, "save grids as 16-bit floats");
  const std::string c = r.choice("compression", "none", {"none", "zip", "blosc"}, "file compression (random dust barely compresses; blosc is fast, zip slow)");
  o.compression = c == "none" ? OutputSpec::Compression::kNone
                  : c == "blosc" ? OutputSpec::Compression::kBlosc
                                 : OutputSpec::Compression::kZip;
  r.finish();
}

void read_motion(ParamReader r, MotionSpec& m) {
  m.enabled = true;
  m.fps = r.number("fps", 24.0, "frames/s", "frames per second: frame f is at t = (f - start_frame)/fps",
                   Range::left_open(0, 1e6));
  m.start_frame = r.integer("start_frame", 1, "", "the frame at t = 0 (the still field)", -1000000000, 1000000000);
  m.wind = r.vec3("wind", {0, 0, 0}, "world units/s", "uniform wind carrying the dust", Range::closed(-1e6, 1e6));
  m.settle = r.number("settle", 0.0, "world units/s", "slow downward (-z) drift of the dust", Range::closed(-1e6, 1e6));
  ParamReader t = r.object("turbulence", "divergence-free curl-noise flow added to the wind");
  m.turbulence = t.number("amplitude", 0.0, "world units/s", "RMS speed of the turbulent flow (0: none)",
                          Range::closed(0, 1e6));
  m.length_scale = t.number("length_scale", 0.5, kWorld, "size of the eddies", Range::left_open(0, 1e9));
  m.time_scale = t.number("time_scale", 2.0, "s", "time over which the eddies renew", Range::left_open(0, 1e9));
  t.finish();
  m.step = r.number("step", 0.0, "s", "back-trace step (0: min(time_scale, length_scale/amplitude)/8)",
                    Range::closed(0, 1e9));
  const int64_t spacing = r.integer("trace_spacing", 0, kVoxels,
                                    "turbulence: positions traced every N voxels, interpolated between (1, 2, 4, 8; "
                                    "0: the largest with N <= length_scale/(10 voxels))", 0, 8);
  if (spacing != 0 && 8 % spacing != 0) r.fail("trace_spacing", "0, 1, 2, 4 or 8 (0 or a divisor of the 8-voxel leaf)");
  m.trace_spacing = double(spacing);
  m.velocity = r.boolean("velocity", false, "also write a `velocity` Vec3SGrid (world units/s, Blender's motion blur)");
  r.finish();
}

}  // namespace

std::vector<std::string> Recipe::inputs() const {
  std::vector<std::string> out;
  if (source.empty() || source.front() != '(') out.push_back(source);
  for (const auto& d : density.drivers)
    if (d.type == DriverSpec::Type::kGrid) out.push_back(d.file);
  return out;
}

Recipe parse_recipe(const Json& doc, const std::string& file, ParamDocs* docs,
                    const std::vector<std::string>& overrides) {
  Recipe rec;
  rec.source = file;
  rec.resolved = Json::object();
  // The default driver is written out, so that --print-recipe and the file's stored
  // recipe show what was used (one white driver, as if the recipe had said so).
  Json full = doc;
  if (full.is_object() && (!full.contains("density") || full["density"].is_object())) {
    Json& dens = full["density"];
    if (dens.is_null()) dens = Json::object();
    const bool lognormal = !dens.contains("model") || dens["model"] == "lognormal";
    if (lognormal && !dens.contains("drivers")) dens["drivers"] = Json::array({{{"type", "white"}}});
  }
  ParamReader r(full, file, "", docs, &rec.resolved);
  r.attribute_overrides(overrides);
  rec.version = int(r.integer("version", kRecipeVersion, "", "recipe format version", 1, 1 << 20));
  if (rec.version > kRecipeVersion)
    throw InputError(r.where("version") + ": recipe version " + std::to_string(rec.version) +
                     " is newer than this shaft-bake understands (" + std::to_string(kRecipeVersion) +
                     "); upgrade shaft");
  rec.seed = uint64_t(r.integer("seed", 0, "", "seed of every random draw", 0, kMaxSeed));
  read_domain(r.object("domain", "where the grids are active"), rec.domain);
  read_density(r.object("density", "particle density d (paper Eq. 2)"), rec.density, rec.seed, file);
  read_direction(r.object("direction", "neighbour direction field (paper Eq. 4)"), rec.direction, rec.seed);
  read_output(r.object("output", "grid names and file options"), rec.output);
  // Only a recipe that has the section moves (and records it): one without bakes, and
  // describes itself, exactly as before motion existed.
  if (r.has("motion") || docs) read_motion(r.object("motion", "dust over time: wind, settle, turbulence (docs/bake.md)"), rec.motion);
  r.finish();
  return rec;
}

Recipe load_recipe(const std::string& path, const std::vector<std::string>& overrides, const uint64_t* seed_override) {
  Json doc = path.empty() ? Json::object() : read_json_file(path);
  for (const auto& o : overrides) apply_override(doc, o);
  if (seed_override) {
    if (*seed_override > uint64_t(kMaxSeed)) throw InputError("--seed: expected an integer in [0, 2^53]");
    if (!doc.is_object()) doc = Json::object();
    doc["seed"] = *seed_override;
  }
  return parse_recipe(doc, path.empty() ? "(built-in default)" : path, nullptr, overrides);
}

std::string recipe_reference() {
  // Parse exemplars that visit every branch, gathering the declarations as we go.
  ParamDocs docs;
  const char* exemplars[] = {
      R"({"density": {"drivers": [{"type": "white"}, {"type": "gabor"}, {"type": "gradient"},
                                 {"type": "radial"}, {"type": "grid", "file": "in.vdb"}]}})",
      R"({"domain": {"shape": "sphere"}, "density": {"model": "gabor"}, "direction": {"model": "fibonacci"}})",
      R"({"domain": {"shape": "cone"}, "direction": {"model": "gabor"}})",
  };
  for (const char* e : exemplars) parse_recipe(Json::parse(e), "(reference)", &docs);
  return format_param_docs(docs);
}

}  // namespace shaft
