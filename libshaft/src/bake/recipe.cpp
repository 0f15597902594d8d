#include "shaft/bake/recipe.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "shaft/core/error.h"
#include "shaft/core/schema.h"

namespace fs = std::filesystem;

namespace shaft {
namespace {

constexpr int64_t kMaxSeed = int64_t(1) << 53;  // exactly representable in JSON numbers

const char* kVoxels = "voxels";
const char* kWorld = "world units";
const char* kPerWorld = "1/world unit";

// A unit vector. One already of unit length (within rounding: a resolved recipe's) is kept
// as written, so that parsing the resolved recipe gives it back bit for bit.
Vec3 normalized(ParamReader& r, const std::string& key, const Vec3& v) {
  const double n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  if (std::fabs(n2 - 1.0) <= 1e-15) return v;
  const double n = std::sqrt(n2);
  if (!(n > 1e-12)) r.fail(key, "a non-zero vector");
  return {v[0] / n, v[1] / n, v[2] / n};
}

const Schema<GaborParams>& gabor_schema() {
  static const Schema<GaborParams> s = [] {
    Schema<GaborParams> g("Gabor noise parameters");
    g.number("frequency", &GaborParams::frequency, 2.0, "cycles/world unit", "F0, the kernel's frequency",
             Range::non_negative());
    g.number("bandwidth", &GaborParams::bandwidth, 1.0, kPerWorld, "a, envelope exp(-pi a^2 r^2) width",
             Range::positive());
    g.number("impulses_per_cell", &GaborParams::impulses_per_cell, 16.0, "", "mean Poisson impulse count per cell",
             Range::left_open(0, 1e4));
    g.boolean("isotropic", &GaborParams::isotropic, true, "random orientation per impulse (false: fixed orientation)");
    g.vec3<Vec3>("orientation", &GaborParams::orientation, {0, 0, 1}, "", "omega0, the anisotropic orientation",
                 Range::any(), [](ParamReader& r, const Vec3& v) { return normalized(r, "orientation", v); });
    g.number("truncation", &GaborParams::truncation, 0.05, "", "t, kernel cut-off relative to its peak",
             Range::open(0, 1));
    return g;
  }();
  return s;
}

const Schema<DriverSpec>& driver_schema() {
  using T = DriverSpec::Type;
  static const Schema<DriverSpec> s = [] {
    Schema<DriverSpec> d("a field u(p) in [0, 1]");
    d.choice<T>("type", &DriverSpec::type,
                {{"white", T::kWhite}, {"gabor", T::kGabor}, {"gradient", T::kGradient}, {"radial", T::kRadial},
                 {"grid", T::kGrid}},
                "white", "what drives u(p)");
    d.flatten(&DriverSpec::gabor, gabor_schema()).when("type", {"gabor"});
    d.number("contrast", &DriverSpec::contrast, 1.0, "", "u = clamp(0.5 + contrast*N/(6 sigma_N))",
             Range::non_negative())
        .when("type", {"gabor"});
    d.vec3("from", &DriverSpec::from, {0, 0, -1}, kWorld, "point where u = value_from").when("type", {"gradient"});
    d.vec3("to", &DriverSpec::to, {0, 0, 1}, kWorld, "point where u = value_to").when("type", {"gradient"});
    d.vec3("center", &DriverSpec::center, {0, 0, 0}, kWorld, "point where u = value_from").when("type", {"radial"});
    d.number("radius", &DriverSpec::radius, 1.0, kWorld, "distance where u reaches value_to", Range::positive())
        .when("type", {"radial"});
    d.path("file", &DriverSpec::file, "a .vdb holding a scalar grid (relative to the recipe)").when("type", {"grid"});
    d.string("grid", &DriverSpec::grid_name, "density", "name of the float grid in that file").when("type", {"grid"});
    d.number("min", &DriverSpec::grid_min, 0.0, "grid value", "grid value mapped to u = 0").when("type", {"grid"});
    d.number("max", &DriverSpec::grid_max, 1.0, "grid value", "grid value mapped to u = 1").when("type", {"grid"});
    d.number("value_from", &DriverSpec::value_from, 1.0, "", "u at the start", Range::closed(0, 1))
        .when("type", {"gradient", "radial"});
    d.number("value_to", &DriverSpec::value_to, 0.0, "", "u at the end", Range::closed(0, 1))
        .when("type", {"gradient", "radial"});
    d.choice<DriverSpec::Falloff>("falloff", &DriverSpec::falloff,
                                  {{"linear", DriverSpec::Falloff::kLinear},
                                   {"smooth", DriverSpec::Falloff::kSmooth},
                                   {"gaussian", DriverSpec::Falloff::kGaussian}},
                                  "linear", "profile between the two values")
        .when("type", {"gradient", "radial"});
    d.check([](ParamReader& r, const DriverSpec& v) {
      if (v.type == T::kGradient) {
        const double dx = v.to[0] - v.from[0], dy = v.to[1] - v.from[1], dz = v.to[2] - v.from[2];
        if (!(dx * dx + dy * dy + dz * dz > 0)) r.fail("to", "a point different from `from`");
      }
      if (v.type == T::kGrid && !(v.grid_max > v.grid_min))
        r.fail("max", "a value above min (" + std::to_string(v.grid_min) + ")");
    });
    return d;
  }();
  return s;
}

const Schema<DomainSpec>& domain_schema() {
  using S = DomainSpec::Shape;
  static const Schema<DomainSpec> s = [] {
    Schema<DomainSpec> d("where the grids are active");
    d.number("voxel_size", &DomainSpec::voxel_size, 0.02, kWorld,
             "edge of one voxel (an accuracy knob once unit is fixed)", Range::left_open(0, 1e9));
    d.number("unit", &DomainSpec::unit, kDefaultUnit, kWorld,
             "particle cell, the paper's unit space: white driver and hashed directions belong to the cell, "
             "interpolated between cell centres (a length: changing voxel_size keeps the look)",
             Range::left_open(0, 1e9));
    d.number("falloff", &DomainSpec::falloff, 0.0, kWorld,
             "soft boundary: width over which d and the paper model's I_o ramp to 0 toward the domain's surface (0: "
             "a hard edge)",
             Range::closed(0, 1e9));
    d.choice<S>("shape", &DomainSpec::shape, {{"box", S::kBox}, {"sphere", S::kSphere}, {"cone", S::kCone}}, "box",
                "region whose voxels are active");
    d.vec3("min", &DomainSpec::min, {-1, -1, -1}, kWorld, "box minimum corner").when("shape", {"box"});
    d.vec3("max", &DomainSpec::max, {1, 1, 1}, kWorld, "box maximum corner").when("shape", {"box"});
    d.vec3("center", &DomainSpec::center, {0, 0, 0}, kWorld, "sphere centre").when("shape", {"sphere"});
    d.number("radius", &DomainSpec::radius, 1.0, kWorld, "sphere radius", Range::positive()).when("shape", {"sphere"});
    d.vec3("apex", &DomainSpec::apex, {0, 0, 2}, kWorld, "cone apex (the light's position)").when("shape", {"cone"});
    d.vec3<Vec3>("axis", &DomainSpec::axis, {0, 0, -1}, "", "cone axis (normalised)", Range::any(),
                 [](ParamReader& r, const Vec3& v) { return normalized(r, "axis", v); })
        .when("shape", {"cone"});
    d.number("half_angle", &DomainSpec::half_angle_deg, 20.0, "degrees", "cone half angle", Range::open(0, 89.9))
        .when("shape", {"cone"});
    d.number("length", &DomainSpec::length, 4.0, kWorld, "cone length along its axis", Range::positive())
        .when("shape", {"cone"});
    // The neighbour reach is k_c = 7 particle cells: 7 voxels when unit is the voxel size.
    d.number(
         "dilate", &DomainSpec::dilate_voxels, [](const DomainSpec& v) { return 7.0 * v.unit_voxels(); },
         "7 units", kVoxels, "margin around the cone (default: the neighbour reach k_c = 7 units)",
         Range::non_negative())
        .when("shape", {"cone"});
    d.check([](ParamReader& r, const DomainSpec& v) {
      if (v.unit / v.voxel_size > 1e6 || v.voxel_size / v.unit > 1e6)
        r.fail("unit", "a particle cell within 1e6 of voxel_size (" + std::to_string(v.voxel_size) + ")");
      if (v.shape == S::kBox)
        for (int i = 0; i < 3; ++i)
          if (!(v.max[i] > v.min[i])) r.fail("max", "each component above min's");
    });
    return d;
  }();
  return s;
}

const Schema<DensitySpec>& density_schema() {
  using M = DensitySpec::Model;
  using C = DensitySpec::Combine;
  static const Schema<DensitySpec> s = [] {
    Schema<DensitySpec> d("particle density d (paper Eq. 2)");
    d.choice<M>("model", &DensitySpec::model, {{"lognormal", M::kLogNormal}, {"gabor", M::kGabor}}, "lognormal",
                "density model (paper Eq. 2, or Gabor noise)");
    d.number("mu", &DensitySpec::mu, 0.5, "ln(driver)", "mu of the log-normal CDF (paper Eq. 2)",
             Range::closed(-1e6, 1e6))
        .when("model", {"lognormal"});
    // σ = 0 is refused (bad input); a tiny σ is the step limit.
    d.number("sigma", &DensitySpec::sigma, 0.5, "ln(driver)", "sigma of the log-normal CDF (tiny: a step at e^mu)",
             Range::left_open(0, 1e300))
        .when("model", {"lognormal"});
    d.number("x_min", &DensitySpec::x_min, 0.0, "", "driver value x at u = 0", Range::closed(-1e300, 1e300))
        .when("model", {"lognormal"});
    d.number("x_max", &DensitySpec::x_max, 10.0, "", "driver value x at u = 1", Range::closed(-1e300, 1e300))
        .when("model", {"lognormal"});
    d.choice<C>("combine", &DensitySpec::combine,
                {{"multiply", C::kMultiply}, {"min", C::kMin}, {"max", C::kMax}, {"mean", C::kMean}}, "multiply",
                "how several drivers' u combine")
        .when("model", {"lognormal"});
    d.array("drivers", &DensitySpec::drivers, driver_schema(),
            "fields u(p) in [0,1], combined (default: one white driver)", 1, "at least one driver",
            Json::array({{{"type", "white"}}}))
        .when("model", {"lognormal"});
    d.object("gabor", &DensitySpec::gabor, gabor_schema(), "Gabor noise parameters").when("model", {"gabor"});
    d.number("contrast", &DensitySpec::contrast, 1.0, "", "d = clamp(0.5 + contrast*N/(6 sigma_N) + offset, 0, 1)",
             Range::non_negative())
        .when("model", {"gabor"});
    d.number("offset", &DensitySpec::offset, 0.0, "", "added to d before clamping", Range::closed(-1, 1))
        .when("model", {"gabor"});
    d.check([](ParamReader& r, const DensitySpec& v) {
      if (v.model == M::kLogNormal && !(v.x_max > v.x_min))
        r.fail("x_max", "a value above x_min (" + std::to_string(v.x_min) + ")");
    });
    return d;
  }();
  return s;
}

const Schema<DirectionSpec>& direction_schema() {
  using M = DirectionSpec::Model;
  static const Schema<DirectionSpec> s = [] {
    Schema<DirectionSpec> d("neighbour direction field (paper Eq. 4)");
    d.choice<M>("model", &DirectionSpec::model,
                {{"uniform", M::kUniform}, {"fibonacci", M::kFibonacci}, {"gabor", M::kGabor}, {"none", M::kNone}},
                "uniform", "direction field (paper Eq. 4)");
    d.integer("count", &DirectionSpec::count, 64, "", "number of equidistributed directions", 1, 1 << 24)
        .when("model", {"fibonacci"});
    d.object("gabor", &DirectionSpec::gabor, gabor_schema(), "Gabor noise for the three components")
        .when("model", {"gabor"});
    using St = DirectionSpec::Store;
    d.choice<St>("store", &DirectionSpec::store,
                 {{"auto", St::kAuto}, {"grid", St::kGrid}, {"hashed", St::kHashed}, {"octahedral", St::kOctahedral}},
                 "auto",
                 "how the file holds the directions: grid (Vec3f, 12 B/voxel), hashed (none: recomputed from seed and "
                 "cell; still uniform/fibonacci), octahedral (2x16-bit Int32 grid, 4 B/voxel, error < 6.5e-5 rad); "
                 "auto: hashed where it can when the domain's box holds over 2^23 voxels, else grid")
        .when("model", {"uniform", "fibonacci", "gabor"});
    return d;
  }();
  return s;
}

const Schema<OutputSpec>& output_schema() {
  using C = OutputSpec::Compression;
  static const Schema<OutputSpec> s = [] {
    Schema<OutputSpec> o("grid names and file options");
    o.string("density_grid", &OutputSpec::density_name, "density", "name of the density grid");
    o.string("direction_grid", &OutputSpec::direction_name, "direction", "name of the direction grid");
    o.boolean("half_float", &OutputSpec::half_float, false, "save grids as 16-bit floats");
    o.choice<C>("compression", &OutputSpec::compression, {{"none", C::kNone}, {"zip", C::kZip}, {"blosc", C::kBlosc}},
                "none", "file compression (random dust barely compresses; blosc is fast, zip slow)");
    o.check([](ParamReader& r, const OutputSpec& v) {
      if (v.density_name.empty()) r.fail("density_grid", "a non-empty name");
      if (v.direction_name.empty() || v.direction_name == v.density_name)
        r.fail("direction_grid", "a non-empty name different from density_grid");
    });
    return o;
  }();
  return s;
}

const Schema<MotionSpec>& turbulence_schema() {
  static const Schema<MotionSpec> s = [] {
    Schema<MotionSpec> t("divergence-free curl-noise flow added to the wind");
    t.number("amplitude", &MotionSpec::turbulence, 0.0, "world units/s", "RMS speed of the turbulent flow (0: none)",
             Range::closed(0, 1e6));
    t.number("length_scale", &MotionSpec::length_scale, 0.5, kWorld, "size of the eddies", Range::left_open(0, 1e9));
    t.number("time_scale", &MotionSpec::time_scale, 2.0, "s", "time over which the eddies renew",
             Range::left_open(0, 1e9));
    return t;
  }();
  return s;
}

const Schema<MotionSpec>& motion_schema() {
  static const Schema<MotionSpec> s = [] {
    Schema<MotionSpec> m("dust over time: wind, settle, turbulence (docs/bake.md)");
    m.number("fps", &MotionSpec::fps, 24.0, "frames/s", "frames per second: frame f is at t = (f - start_frame)/fps",
             Range::left_open(0, 1e6));
    m.integer("start_frame", &MotionSpec::start_frame, 1, "", "the frame at t = 0 (the still field)", -1000000000,
              1000000000);
    m.vec3("wind", &MotionSpec::wind, {0, 0, 0}, "world units/s", "uniform wind carrying the dust",
           Range::closed(-1e6, 1e6));
    m.number("settle", &MotionSpec::settle, 0.0, "world units/s", "slow downward (-z) drift of the dust",
             Range::closed(-1e6, 1e6));
    m.group("turbulence", turbulence_schema(), "divergence-free curl-noise flow added to the wind");
    m.number("step", &MotionSpec::step, 0.0, "s", "back-trace step (0: min(time_scale, length_scale/amplitude)/8)",
             Range::closed(0, 1e9));
    m.number("checkpoint", &MotionSpec::checkpoint, 0.0, "s",
             "turbulence: interval of the flow-map checkpoints a frame traces back to (0: the back-trace step; "
             "longer than the shot: every frame traces to t = 0)",
             Range::closed(0, 1e9));
    m.custom(
        "trace_spacing", "integer", 0, kVoxels,
        "turbulence: positions traced every N voxels, interpolated between (1, 2, 4, 8; 0: the largest with N <= "
        "length_scale/(10 voxels))",
        {{"enum", Json::array({0, 1, 2, 4, 8})}},
        [](ParamReader& r, MotionSpec& v, const ReadContext&) {
          const int64_t spacing = r.integer("trace_spacing", 0, kVoxels, "", 0, 8);
          if (spacing != 0 && 8 % spacing != 0)
            r.fail("trace_spacing", "0, 1, 2, 4 or 8 (0 or a divisor of the 8-voxel leaf)");
          v.trace_spacing = double(spacing);
        },
        [](const MotionSpec& v) { return Json(int64_t(v.trace_spacing)); });
    m.boolean("velocity", &MotionSpec::velocity, false,
              "also write a `velocity` Vec3SGrid (world units/s, Blender's motion blur)");
    return m;
  }();
  return s;
}

const Schema<Recipe>& root_schema() {
  static const Schema<Recipe> s = [] {
    Schema<Recipe> r("a shaft-bake recipe");
    r.custom(
        "version", "integer", kRecipeVersion, "", "recipe format version", integer_schema(1, kRecipeVersion),
        [](ParamReader& p, Recipe& rec, const ReadContext&) {
          rec.version = int(p.integer("version", kRecipeVersion, "", "", 1, 1 << 20));
          if (rec.version > kRecipeVersion)
            throw InputError(p.where("version") + ": recipe version " + std::to_string(rec.version) +
                             " is newer than this shaft-bake understands (" + std::to_string(kRecipeVersion) +
                             "); upgrade shaft");
        },
        [](const Recipe& rec) { return Json(int64_t(rec.version)); });
    r.integer("seed", &Recipe::seed, 0, "", "seed of every random draw", 0, kMaxSeed);
    r.object("domain", &Recipe::domain, domain_schema(), "where the grids are active");
    r.object("density", &Recipe::density, density_schema(), "particle density d (paper Eq. 2)");
    r.object("direction", &Recipe::direction, direction_schema(), "neighbour direction field (paper Eq. 4)");
    r.object("output", &Recipe::output, output_schema(), "grid names and file options");
    // Only a recipe that has the section moves (and records it): one without bakes, and
    // describes itself, exactly as a still recipe.
    r.optional_object("motion", &Recipe::motion, &MotionSpec::enabled, motion_schema(),
                      "dust over time: wind, settle, turbulence (docs/bake.md)");
    r.check([](ParamReader& p, const Recipe& v) {
      const bool hashable = v.direction.model == DirectionSpec::Model::kUniform ||
                            v.direction.model == DirectionSpec::Model::kFibonacci;
      if (v.direction.store == DirectionSpec::Store::kHashed && (!hashable || v.motion.enabled))
        p.fail("direction.store", std::string("grid, octahedral or auto: hashed directions need a still bake ") +
                                      "(no motion section) with direction.model uniform or fibonacci");
    });
    return r;
  }();
  return s;
}

}  // namespace

const SchemaNode& recipe_schema() { return root_schema(); }

DirectionSpec::Store effective_direction_store(const Recipe& r) {
  if (r.direction.store != DirectionSpec::Store::kAuto) return r.direction.store;
  const bool hashable =
      r.direction.model == DirectionSpec::Model::kUniform || r.direction.model == DirectionSpec::Model::kFibonacci;
  if (!hashable || r.motion.enabled) return DirectionSpec::Store::kGrid;
  // A small bake keeps the Vec3f grid: its 12 bytes a voxel are little, and a stored
  // direction is cheaper to look up than a recomputed one (the same bits either way).
  return domain_bound_voxels(r.domain) > kAutoHashedVoxels ? DirectionSpec::Store::kHashed
                                                           : DirectionSpec::Store::kGrid;
}

void domain_world_bounds(const DomainSpec& d, Vec3& lo, Vec3& hi) {
  switch (d.shape) {
    case DomainSpec::Shape::kBox:
      lo = d.min;
      hi = d.max;
      return;
    case DomainSpec::Shape::kSphere:
      for (int i = 0; i < 3; ++i) {
        lo[i] = d.center[i] - d.radius;
        hi[i] = d.center[i] + d.radius;
      }
      return;
    case DomainSpec::Shape::kCone: {
      const double r = d.length * std::tan(d.half_angle_deg * M_PI / 180.0), margin = d.dilate_voxels * d.voxel_size;
      for (int i = 0; i < 3; ++i) {
        const double base = d.apex[i] + d.axis[i] * d.length;
        const double ext = r * std::sqrt(std::max(0.0, 1.0 - d.axis[i] * d.axis[i]));
        lo[i] = std::min(d.apex[i], base - ext) - margin;
        hi[i] = std::max(d.apex[i], base + ext) + margin;
      }
      return;
    }
  }
}

double domain_bound_voxels(const DomainSpec& d) {
  Vec3 lo, hi;
  domain_world_bounds(d, lo, hi);
  double n = 1;
  for (int i = 0; i < 3; ++i) n *= std::max(0.0, hi[i] - lo[i]) / d.voxel_size;
  return n;
}

std::vector<std::string> Recipe::inputs() const {
  std::vector<std::string> out;
  if (source.empty() || source.front() != '(') out.push_back(source);
  for (const auto& d : density.drivers)
    if (d.type == DriverSpec::Type::kGrid) out.push_back(d.file);
  return out;
}

Recipe parse_recipe(const Json& doc, const std::string& file, const std::vector<std::string>& overrides) {
  Recipe rec;
  rec.source = file;
  ParamReader r(doc, file);
  r.attribute_overrides(overrides);
  // Relative paths are relative to the recipe; a built-in recipe "(...)" has none.
  const bool built_in = file.empty() || file.front() == '(';
  root_schema().read(r, rec, ReadContext{fs::path(file).parent_path().string(), !built_in});
  // Each noise's seed: the recipe's, decorrelated per use.
  rec.density.gabor.seed = rec.seed;
  for (size_t k = 0; k < rec.density.drivers.size(); ++k) rec.density.drivers[k].gabor.seed = rec.seed + 0x9E37 * k;
  rec.direction.gabor.seed = rec.seed ^ 0xD1B54A32D192ED03ull;
  rec.resolved = root_schema().write(rec);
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
  return parse_recipe(doc, path.empty() ? "(built-in default)" : path, overrides);
}

std::string recipe_reference() {
  ParamDocs docs;
  root_schema().document("", docs);
  return "Recipe keys (shaft-bake recipe format, version " + std::to_string(kRecipeVersion) +
         "). A key marked (model ...), (shape ...) or\n(type ...) exists for those values of its object's choice only. "
         "The same declarations as JSON Schema: --schema.\n\n" +
         format_param_docs(docs);
}

}  // namespace shaft
