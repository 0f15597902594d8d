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
#include "shaft/core/math.h"
#include "shaft/core/schema.h"

namespace shaft {
namespace {

namespace fs = std::filesystem;

// Positions and edges: Embree and the shadow maps work in float, and differences and
// squared distances of ±1e15 still fit (fuzz finding: [-1e308, ...] to [1e308, ...]
// made the camera's forward vector infinite, then NaN).
Range world_range() { return Range::closed(-1e15, 1e15); }

// A unit vector. One already of unit length (within rounding: a resolved scene's) is kept
// as written, so that parsing the resolved scene gives it back bit for bit.
dvec3 unit_vector(ParamReader& r, const std::string& key, const dvec3& v) {
  if (std::fabs(glm::dot(v, v) - 1.0) <= 1e-15) return v;
  // Scale by the largest component first: |v|² of [1e200, 1e200, 0] overflows to inf, and
  // v / inf is the zero vector.
  const double m = std::max({std::fabs(v.x), std::fabs(v.y), std::fabs(v.z)});
  if (!(m > 1e-300)) r.fail(key, "a non-zero vector");
  const dvec3 u = v / m;
  return u / glm::length(u);
}

// Per-preset values, coarse to fine (docs/trade.md measures each against `reference`, the
// converged answer).
using PresetValues = std::vector<std::pair<std::string, Json>>;
PresetValues presets(Json draft, Json preview, Json final_, Json reference) {
  return {{"draft", std::move(draft)}, {"preview", std::move(preview)}, {"final", std::move(final_)},
          {"reference", std::move(reference)}};
}

}  // namespace

const Schema<Camera>& camera_schema() {
  static const Schema<Camera> s = [] {
    Schema<Camera> c("the camera: a pinhole, or a thin lens");
    c.vec3("from", &Camera::from, {0, -5, 1}, "world units", "camera position", world_range());
    c.vec3("to", &Camera::to, {0, 0, 1}, "world units", "point the camera looks at", world_range());
    c.vec3("up", &Camera::up, {0, 0, 1}, "", "up vector (Z up by convention)", world_range());
    c.number("fov", &Camera::fov_deg, 40.0, "degrees", "VERTICAL field of view", Range::open(0.0, 179.0));
    c.custom(
        "resolution", "array", Json::array({640, 360}), "pixels", "image size [width, height]",
        {{"type", "array"}, {"items", integer_schema(1, 16384)}, {"minItems", 2}, {"maxItems", 2}},
        [](ParamReader& r, Camera& cam, const ReadContext&) {
          if (!r.has("resolution")) return;
          const Json& res = r.json()["resolution"];
          const std::string expected = "an array [width, height] of integers in [1, 16384]";
          if (!res.is_array() || res.size() != 2) r.fail("resolution", expected);
          for (int i = 0; i < 2; ++i) {
            const Json& e = res[size_t(i)];
            if (!e.is_number() || e.get<double>() != std::floor(e.get<double>()) || e.get<double>() < 1 ||
                e.get<double>() > 16384)
              r.fail("resolution", expected);
          }
          cam.width = res[0].get<int>();
          cam.height = res[1].get<int>();
        },
        [](const Camera& cam) { return Json::array({cam.width, cam.height}); });
    c.number("pixel_aspect", &Camera::pixel_aspect, 1.0, "", "pixel width / pixel height (Blender: pixel aspect X / Y)",
             Range::closed(1e-3, 1e3));
    c.number("aperture", &Camera::aperture, 0.0, "world units",
             "thin lens: radius of the aperture (0: pinhole; focal length F at f-stop N: F / (2N))",
             Range::closed(0.0, 1e6));
    c.number("focus_distance", &Camera::focus_distance, 0.0, "world units",
             "thin lens: distance to the plane in focus along the view (0: the distance to camera.to)",
             Range::closed(0.0, 1e15));
    c.custom(
        "shutter", "array", Json::array({0.0, 0.0}), "frames",
        "[open, close] around the frame (Blender: centred, length L is [-L/2, L/2]); camera, light and geometry "
        "keys and the volume's velocity grid are sampled over it; equal ends: no motion blur",
        {{"type", "array"}, {"items", number_schema(Range::closed(-1, 1))}, {"minItems", 2}, {"maxItems", 2}},
        [](ParamReader& r, Camera& cam, const ReadContext&) {
          if (!r.has("shutter")) return;
          const Json& v = r.json()["shutter"];
          const std::string expected = "an array [open, close] of frames in [-1, 1] with open <= close";
          if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number()) r.fail("shutter", expected);
          const double a = v[0].get<double>(), b = v[1].get<double>();
          if (!(a >= -1 && a <= b && b <= 1)) r.fail("shutter", expected);
          cam.shutter_open = a;
          cam.shutter_close = b;
        },
        [](const Camera& cam) { return Json::array({cam.shutter_open, cam.shutter_close}); })
        .feeding(kFeedsGrids);  // an open shutter loads the velocity grid
    c.check([](ParamReader& r, const Camera& cam) {
      if (glm::length(cam.to - cam.from) < 1e-12) r.fail("to", "a point different from camera.from");
      const dvec3 fwd = glm::normalize(cam.to - cam.from);
      if (glm::length(glm::cross(fwd, cam.up)) < 1e-9 * glm::length(cam.up))
        r.fail("up", "a vector not parallel to the viewing direction");
    });
    return c;
  }();
  return s;
}

const Schema<Light>& light_schema() {
  static const Schema<Light> s = [] {
    Schema<Light> l("a light source");
    // Everything a light states shapes its shadowing, the light volume and the light cache.
    l.feeds_all(kFeedsShadows | kFeedsLightVolume | kFeedsLightCache);
    l.choice<LightType>("type", &Light::type,
                        {{"spot", LightType::kSpot}, {"point", LightType::kPoint},
                         {"directional", LightType::kDirectional}, {"ambient", LightType::kAmbient}},
                        "spot", "light type");
    l.number("intensity", &Light::intensity, 1.0, "W/sr (point, spot), W/m² (directional), W/m²/sr (ambient)",
             "radiant intensity; directional: the irradiance; ambient: the sky's radiance", Range::non_negative());
    // One rule for colours (light colour, albedo): linear RGB fractions in [0, 1]; a light's
    // brightness is its intensity.
    l.vec3<dvec3>("color", &Light::color, {1, 1, 1}, "", "linear RGB colour, each in [0, 1] (brightness: intensity)",
                  Range::non_negative(), [](ParamReader& r, const dvec3& c) {
                    if (c.x > 1 || c.y > 1 || c.z > 1) {
                      const double m = std::max({c.x, c.y, c.z});
                      char hint[160];
                      std::snprintf(hint, sizeof hint, "[%.3g, %.3g, %.3g] with intensity × %.4g", c.x / m, c.y / m,
                                    c.z / m, m);
                      r.fail("color", std::string("an array of 3 numbers, each in [0, 1] (a colour; the brightness "
                                                  "goes in intensity: ") +
                                          "write " + hint + ")");
                    }
                    return c;
                  });
    l.vec3("position", &Light::position, {0, 0, 3}, "world units", "light position", world_range())
        .when("type", {"spot", "point"});
    l.vec3<dvec3>("direction", &Light::direction, {0, 0, -1}, "", "spot axis / direction the light travels",
                  Range::any(), [](ParamReader& r, const dvec3& v) { return unit_vector(r, "direction", v); })
        .when("type", {"spot", "directional"});
    l.number("cone_angle", &Light::cone_angle_deg, 30.0, "degrees", "half-angle of the cone's outer edge",
             Range::left_open(0.0, 85.0))
        .when("type", {"spot"});
    l.number("soft_edge", &Light::soft_edge_deg, 5.0, "degrees", "width of the smooth fall-off inside the edge",
             Range::closed(0.0, 85.0))
        .when("type", {"spot"});
    l.boolean("axis_cosine", &Light::axis_cosine, false,
              "multiply the cone profile by the cosine of the angle to the axis (Blender 3.x Cycles spots)")
        .when("type", {"spot"});
    l.number("distance", &Light::distance, 100.0, "world units",
             "D_sp of the Sun05 term (Eq. 9) for a light at infinity", Range::positive())
        .when("type", {"directional"});
    l.check([](ParamReader& r, const Light& light) {
      if (light.type == LightType::kSpot && light.soft_edge_deg > light.cone_angle_deg)
        r.fail("soft_edge", "at most cone_angle");
    });
    return l;
  }();
  return s;
}

const Schema<GeometryItem>& geometry_schema() {
  static const Schema<GeometryItem> s = [] {
    Schema<GeometryItem> g("an occluder or receiving surface");
    g.feeds_all(kFeedsGeometry | kFeedsLightCache);  // casters block neighbour segments (the light cache)
    g.choice<GeometryKind>("type", &GeometryItem::kind,
                           {{"obj", GeometryKind::kObj}, {"quad", GeometryKind::kQuad}, {"box", GeometryKind::kBox}},
                           "box", "geometry type");
    g.vec3("albedo", &GeometryItem::albedo, {0.5, 0.5, 0.5}, "", "diffuse albedo (linear RGB)", Range::closed(0, 1));
    g.boolean("casts_shadow", &GeometryItem::casts_shadow, true, "occludes the lights (shadows the dust and surfaces)");
    g.boolean("visible", &GeometryItem::visible, true, "seen by camera rays (a receiving surface)");
    g.path("path", &GeometryItem::path, "OBJ file, relative to the scene file").when("type", {"obj"});
    g.choice<UpAxis>("up_axis", &GeometryItem::up_axis, {{"z", UpAxis::kZ}, {"y", UpAxis::kY}}, "z",
                     "the file's up axis: z = world axes; y = Y-up (Blender's default OBJ export: "
                     "file (x, y, z) is world (x, -z, y))")
        .when("type", {"obj"});
    g.vec3("corner", &GeometryItem::corner, {0, 0, 0}, "world units", "quad: one corner", world_range())
        .when("type", {"quad"});
    g.vec3("u", &GeometryItem::edge_u, {1, 0, 0}, "world units", "quad: first edge from the corner", world_range())
        .when("type", {"quad"});
    g.vec3("v", &GeometryItem::edge_v, {0, 1, 0}, "world units", "quad: second edge from the corner", world_range())
        .when("type", {"quad"});
    g.vec3("min", &GeometryItem::box_min, {0, 0, 0}, "world units", "box: minimum corner (before rotation)",
           world_range())
        .when("type", {"box"});
    g.vec3("max", &GeometryItem::box_max, {1, 1, 1}, "world units", "box: maximum corner (before rotation)",
           world_range())
        .when("type", {"box"});
    g.vec3("rotate", &GeometryItem::rotate_deg, {0, 0, 0}, "degrees",
           "rotation about X, then Y, then Z (box: about its centre; obj: about the origin)")
        .when("type", {"obj", "box"});
    g.vec3("translate", &GeometryItem::translate, {0, 0, 0}, "world units", "translation, applied last", world_range())
        .when("type", {"obj", "box"});
    g.vec3("scale", &GeometryItem::scale, {1, 1, 1}, "", "per-axis scale, applied first", Range::positive())
        .when("type", {"obj", "box"});
    g.check([](ParamReader& r, const GeometryItem& item) {
      if (item.kind == GeometryKind::kQuad && glm::length(glm::cross(item.edge_u, item.edge_v)) < 1e-20)
        r.fail("v", "an edge not parallel to u");
      if (item.kind == GeometryKind::kBox)
        for (int i = 0; i < 3; ++i)
          if (!(item.box_max[i] > item.box_min[i])) r.fail("max", "a corner greater than min on every axis");
    });
    return g;
  }();
  return s;
}

const Schema<VolumeDesc>& volume_schema() {
  static const Schema<VolumeDesc> s = [] {
    Schema<VolumeDesc> v("the dust grids");
    v.feeds_all(kFeedsGrids | kFeedsLightVolume | kFeedsLightCache);
    v.path("path", &VolumeDesc::path, ".vdb file written by shaft-bake, relative to the scene file");
    v.string("density_grid", &VolumeDesc::density_grid, "density", "name of the FloatGrid of d̄");
    v.string("direction_grid", &VolumeDesc::direction_grid, "direction", "name of the Vec3SGrid of neighbour directions");
    v.string("velocity_grid", &VolumeDesc::velocity_grid, "velocity",
             "name of the Vec3SGrid of velocities (world units/s, shaft-bake --velocity) moving the dust over "
             "camera.shutter; read only with the shutter open; not in the file: the dust is still");
    v.vec3("translate", &VolumeDesc::translate, {0, 0, 0}, "world units", "moves the volume, applied after scale",
           world_range());
    v.number("scale", &VolumeDesc::scale, 1.0, "", "uniform scale of the volume about the origin", Range::positive());
    return v;
  }();
  return s;
}

const Schema<ModelParams>& model_schema() {
  static const Schema<ModelParams> s = [] {
    Schema<ModelParams> m("the rendering model and its constants");
    m.choice<ModelKind>("name", &ModelParams::kind, {{"shaft", ModelKind::kShaft}, {"physical", ModelKind::kPhysical}},
                        "shaft", "the rendering model: the paper's, or single scattering (docs/physical.md)")
        .feeding(kFeedsLightCache);
    // A knob of the paper's model that belongs to the speed/accuracy trade, so the presets
    // set it (the physical model ignores it).
    m.integer("neighbours", &ModelParams::neighbours, 1, "",
              "neighbour particles per step (paper §5: first and second closest)", 1, 8)
        .preset(presets(1, 2, 4, 4))
        .feeding(kFeedsLightCache);
    // Both models' keys are read whatever the name, so that one scene renders with either
    // (`--set model.name=physical`); each model uses its own.
    m.rgb("density_scale", &ModelParams::density_scale, 1.0, "1/world unit",
          "physical: scattering coefficient σ_s = density_scale · d̄; a number or [r, g, b]", Range::non_negative())
        .feeding(kFeedsLightVolume | kFeedsLightCache);  // the paper model's radiometric units scale I_s by it
    m.rgb("absorption", &ModelParams::absorption, 0.0, "1/world unit",
          "physical: absorption coefficient σ_a = absorption · d̄; a number or [r, g, b]", Range::non_negative())
        .feeding(kFeedsLightVolume);
    m.number("g", &ModelParams::g, 0.0, "", "physical: Henyey–Greenstein anisotropy (0 isotropic, > 0 forward)",
             Range::open(-1.0, 1.0));
    m.number("unit", &ModelParams::unit, 0.0, "world units",
             "particle cell, the paper's unit space (0: the value the grid records, else its voxel size)",
             Range::closed(0, 1e9))
        .feeding(kFeedsLightCache);
    m.number("k_c", &ModelParams::k_c, 7.0, "units", "neighbour distance scale, D_i = k_c (1 - d̄) (Eq. 3)",
             Range::non_negative())
        .feeding(kFeedsLightCache);
    m.number("c1", &ModelParams::c1, 0.05, "", "β = ((1 - d̄) + c1) c2 (Eq. 5)", Range::non_negative())
        .feeding(kFeedsLightCache);
    m.rgb("c2", &ModelParams::c2, 0.03, "1/unit",
          "β = ((1 - d̄) + c1) c2 (Eq. 5); a number or [r, g, b] (coloured scattering)", Range::non_negative())
        .feeding(kFeedsLightCache);
    m.number("k_d", &ModelParams::k_d, 1.0, "", "diffuse coefficient of the particle radiance L_p (Eq. 9)",
             Range::non_negative())
        .feeding(kFeedsLightCache);
    m.number("k_s", &ModelParams::k_s, 0.0, "", "specular coefficient of L_p (Eq. 8, dropped by the paper: 0)",
             Range::non_negative());
    m.number("phong_n", &ModelParams::phong_n, 10.0, "", "Phong exponent of the specular lobe (Sun's G_n)",
             Range::closed(1, 1000));
    m.number("exponent", &ModelParams::exponent, 0.4, "", "Eq. 1 weight 1 - (1 - d̄)^exponent", Range::positive())
        .feeding(kFeedsLightCache);
    m.number("io_gain", &ModelParams::io_gain, 1.0, "", "constant multiplying I_o (paper §7)", Range::non_negative());
    m.choice<IoWeight>("io_weight", &ModelParams::io_weight,
                       {{"constant", IoWeight::kConstant}, {"density", IoWeight::kDensity}}, "constant",
                       "I_o times a constant (the paper) or times d̄ / io_reference (σ_s of the local dust)");
    m.number("io_reference", &ModelParams::io_reference, 0.5, "", "io_weight density: the d̄ whose I_o weight is 1",
             Range::left_open(0, 1))
        .feeding(kFeedsLightCache);  // radiometric units: I_s times σ_s(io_reference)/4π · d̄/io_reference
    m.boolean("neighbour_occlusion", &ModelParams::neighbour_occlusion, true,
              "a neighbour particle behind a shadow caster does not light R_i")
        .feeding(kFeedsLightCache);
    m.number("is_gain", &ModelParams::is_gain, 1.0, "", "constant multiplying I_s; 0 turns the term off",
             Range::non_negative())
        .feeding(kFeedsLightCache);
    m.choice<ModelUnits>("units", &ModelParams::units,
                         {{"paper", ModelUnits::kPaper}, {"radiometric", ModelUnits::kRadiometric}}, "paper",
                         "brightness scale: paper (Eq. 1 times the gains) or radiometric (I_o = sigma_s E/(4 pi), "
                         "sigma_s = density_scale d̄: a host renderer's volume in the thin limit; I_s scaled alike)")
        .feeding(kFeedsLightCache);  // radiometric: I_s times σ_s(io_reference)/4π
    m.choice<TspForm>("t_sp", &ModelParams::t_sp, {{"paper", TspForm::kPaper}, {"sun05", TspForm::kSun05}}, "paper",
                      "T_sp: paper App. A d̄/|C_i - R_i| (units) or Sun05 β D_sp")
        .feeding(kFeedsLightCache);
    m.number("t_sp_min", &ModelParams::t_sp_min, 1e-2, "", "lower clamp of T_sp (the paper form → 0 as d̄ → 0)",
             Range::positive())
        .feeding(kFeedsLightCache);
    m.number("t_sp_max", &ModelParams::t_sp_max, 50.0, "", "upper clamp of T_sp (the paper form → ∞ as d̄ → 1)",
             Range::positive())
        .feeding(kFeedsLightCache);
    m.check([](ParamReader& r, const ModelParams& p) {
      if (p.t_sp_max < p.t_sp_min) r.fail("t_sp_max", "a value >= t_sp_min");
    });
    return m;
  }();
  return s;
}

const Schema<RenderParams>& render_schema() {
  static const Schema<RenderParams> s = [] {
    // The presets follow the measured trade study (docs/trade.md): trilinear density
    // everywhere (nearest is a different answer, not a coarser one: −65 % bias on sparse
    // dust), small shadow maps at low spp (PCF's blur is closer to the converged edge than a
    // sharp map), light volumes at 4/2/1 voxels (finer cells cost time below the march's own
    // error), and `final` spends its time on stratified samples and neighbours rather than on
    // the step (8 spp at step 1 beat 4 spp at step 0.5 on every scene; 1024² is the map for
    // 8 spp).
    Schema<RenderParams> r("render knobs (presets set most of them)");
    std::vector<std::pair<std::string, std::string>> names;
    for (const auto& p : preset_names()) names.push_back({p, p});
    r.choice<std::string>("preset", &RenderParams::preset, names, "preview", "the preset whose knobs are the defaults");
    r.number("step", &RenderParams::step_voxels, 1.0, "voxels", "march step Δ", Range::closed(1e-3, 1e3))
        .preset(presets(2.0, 1.0, 1.0, 0.25));
    r.choice<ShadowMode>("shadow", &RenderParams::shadow,
                         {{"auto", ShadowMode::kAuto}, {"shadow_map", ShadowMode::kShadowMap},
                          {"exact", ShadowMode::kExact}, {"none", ShadowMode::kNone}},
                         "shadow_map", "shadowing; auto = shadow_map; no casters = no shadow work")
        .preset(presets("shadow_map", "shadow_map", "shadow_map", "exact"))
        .feeding(kFeedsShadows | kFeedsLightCache);
    r.integer("shadow_map_size", &RenderParams::shadow_map_size, 1024, "texels", "shadow map edge (per cube face)", 16,
              8192)
        .preset(presets(256, 512, 1024, 4096))
        .feeding(kFeedsShadows);
    r.integer("shadow_pcf", &RenderParams::shadow_pcf, 1, "texels", "PCF filter radius (0: one bilinear tap)", 0, 8)
        .preset(presets(1, 1, 1, 2))
        .feeding(kFeedsShadows);
    r.integer("spp", &RenderParams::spp, 1, "", "samples per pixel", 1, 4096).preset(presets(1, 1, 8, 64));
    // Depth of field and motion blur need samples over the lens and the shutter: the spp
    // at which each preset's blurred frame matches its sharp frame's noise, the larger of a
    // panning shutter's and a wide aperture's (docs/animation.md "Noise budget",
    // bench/lens_noise.py --preset P); `reference` is not raised (not measured).
    r.integer("lens_spp", &RenderParams::lens_spp, 4, "",
              "samples per pixel (at least spp) when the camera has an aperture or an open shutter moves the "
              "camera, a light or the dust",
              1, 4096)
        .preset(presets(2, 4, 32, 64));
    r.integer("shutter_slices", &RenderParams::shutter_slices, 4, "",
              "keyed lights or geometry moving over an open shutter: the times (slice centres) the geometry, shadow "
              "maps and light volumes are built at (at most the samples per pixel); a sample sees the slice of its time",
              1, 64)
        .feeding(kFeedsShadows | kFeedsLightVolume | kFeedsLightCache);
    r.integer("seed", &RenderParams::seed, 0, "", "seed of the samples (sub-pixel positions, march jitter)", 0,
              std::numeric_limits<int64_t>::max());
    r.choice<Sun05Mode>("sun05", &RenderParams::sun05,
                        {{"table", Sun05Mode::kTable}, {"fine", Sun05Mode::kFine}, {"exact", Sun05Mode::kExact}},
                        "table", "Sun05 G0: default tables, 4x finer tables, or quadrature (ms per call)")
        .preset(presets("table", "table", "table", "fine"))
        .feeding(kFeedsLightCache);
    r.choice<DensityFilter>("density_filter", &RenderParams::filter,
                            {{"nearest", DensityFilter::kNearest}, {"trilinear", DensityFilter::kTrilinear}},
                            "nearest", "density lookup")
        .preset(presets("trilinear", "trilinear", "trilinear", "trilinear"))
        .feeding(kFeedsLightVolume);
    r.integer("tile_size", &RenderParams::tile_size, 16, "pixels", "edge of a parallel work tile", 1, 1024);
    // A number of stops, or "auto" (default): the 99th percentile of the luminance goes to
    // the tone curve's knee (docs/render.md "Preview").
    r.custom(
        "exposure", "number", "auto", "stops",
        "exposure of the --preview picture, or \"auto\": the 99th percentile of luminance at the tone curve's knee "
        "(0.7)",
        {{"anyOf", Json::array({Json{{"const", "auto"}}, number_schema(Range::closed(-64, 64))})}},
        [](ParamReader& r, RenderParams& p, const ReadContext&) {
          if (!r.has("exposure")) return;
          if (r.json()["exposure"].is_string()) {
            if (r.json()["exposure"] != "auto") r.fail("exposure", "a number of stops in [-64, 64] or \"auto\"");
            p.exposure_auto = true;
          } else {
            p.exposure = r.number("exposure", 0.0, "stops", "", Range::closed(-64, 64));
            p.exposure_auto = false;
          }
        },
        [](const RenderParams& p) { return p.exposure_auto ? Json("auto") : Json(p.exposure); });
    r.boolean("skip_dark", &RenderParams::skip_dark, true,
              "skip march samples that a shadow map proves dark within the neighbour reach (same image, faster)");
    r.choice<bool>("light_cache", &RenderParams::light_cache, {{"off", false}, {"voxels", true}}, "off",
                   "paper model: I_o and diffuse I_s per voxel, computed once where needed and interpolated "
                   "(faster, slightly blurred; docs/render.md)")
        .preset(presets("off", "off", "off", "off"))
        .feeding(kFeedsLightCache);
    r.choice<LightTransmittance>("transmittance", &RenderParams::transmittance,
                                 {{"volume", LightTransmittance::kVolume}, {"march", LightTransmittance::kMarch}},
                                 "volume",
                                 "physical: medium transmittance toward the lights from a light-space volume, or marched")
        .preset(presets("volume", "volume", "volume", "volume"))
        .feeding(kFeedsLightVolume);
    r.number("light_volume_cell", &RenderParams::light_volume_cell, 1.0, "voxels",
             "physical: cell of the light-space transmittance volume (march: the shadow-ray step)",
             Range::closed(0.05, 64))
        .preset(presets(4.0, 2.0, 1.0, 0.25))
        .feeding(kFeedsLightVolume);
    r.choice<LightVolumeUnit>("light_volume_unit", &RenderParams::light_volume_unit,
                              {{"particle", LightVolumeUnit::kParticle}, {"voxel", LightVolumeUnit::kVoxel}},
                              "particle",
                              "physical: light_volume_cell and the volume's column samples (half a unit) in "
                              "particle cells where the grid records a trilinear particle field "
                              "(shaft:particle_field) coarser than its voxels, else in voxels; voxel: always in voxels")
        .preset(presets("particle", "particle", "particle", "particle"))
        .feeding(kFeedsLightVolume);
    r.choice<bool>("load_clip", &RenderParams::load_clip, {{"auto", true}, {"off", false}}, "auto",
                   "auto: read only the grids' leaf nodes this render's view (and, physical, the paths toward the "
                   "lights) can read, the same image; off: every leaf (docs/render.md)");
    r.number("min_transmittance", &RenderParams::min_transmittance, 1e-4, "",
             "physical: a ray stops when its transmittance falls below this (0: never)", Range::closed(0, 0.5))
        .preset(presets(1e-2, 1e-3, 1e-4, 1e-6));
    return r;
  }();
  return s;
}

namespace {

const Schema<Scene>& root_schema() {
  static const Schema<Scene> s = [] {
    Schema<Scene> sc("a shaft-render scene (version 1)");
    sc.custom(
        "version", "integer", 1, "", "scene format version (this is version 1)", {{"const", 1}},
        [](ParamReader& r, Scene&, const ReadContext&) {
          if (r.integer("version", 1, "", "", 1, 1000) != 1)
            r.fail("version", "1 (the only version this shaft-render reads)");
        },
        [](const Scene&) { return Json(1); });
    sc.object("camera", &Scene::camera, camera_schema(), "the pinhole camera");
    sc.array("lights", &Scene::lights, light_schema(), "light sources", 1, "at least one light");
    sc.array("geometry", &Scene::geometry, geometry_schema(), "occluders and receiving surfaces");
    sc.object("volume", &Scene::volume, volume_schema(), "the dust grids").required = true;
    FieldInfo& model = sc.object("model", &Scene::model, model_schema(), "the rendering model and its constants");
    model.alternative = {{"type", "string"}, {"enum", Json::array({"shaft", "physical"})},
                         {"description", "short for {\"name\": ...}"}};
    sc.object("render", &Scene::render, render_schema(), "render knobs (presets set most of them)");
    // Keyframes: tracks named by the value they animate (their keys are not fixed names);
    // applied per frame by apply_keys. Not part of the resolved scene, which is one frame's.
    sc.custom(
        "keys", "object", Json(), "", "keyframed values for shaft-render --frames (docs/animation.md)",
        {{"type", "object"}},
        [](ParamReader& r, Scene& scene, const ReadContext&) {
          if (r.has("keys")) scene.keys = parse_keys(r.json()["keys"], r.file(), scene.lights.size(), &scene.geometry);
        },
        [](const Scene&) { return Json(); });
    return sc;
  }();
  return s;
}

// Sets the preset's values in the model and render objects of `doc`: all of them
// (`override_file`: --preset) or only those the document does not set.
void apply_preset(Json& doc, const std::string& preset, bool override_file) {
  for (const char* section : {"model", "render"}) {
    Json& obj = doc[section];
    if (obj.is_null()) obj = Json::object();
    if (!obj.is_object()) continue;  // the reader names the bad value
    const FieldInfo* f = root_schema().find(section);
    for (const FieldInfo& k : f->child->fields())
      for (const auto& [name, value] : k.presets)
        if (name == preset && (override_file || !obj.contains(k.key))) obj[k.key] = value;
  }
}

// "model": "physical" is short for "model": {"name": "physical"}.
void expand_model_shorthand(Json& doc) {
  if (doc.contains("model") && doc["model"].is_string()) doc["model"] = Json{{"name", doc["model"]}};
}

}  // namespace

const SchemaNode& scene_schema() { return root_schema(); }

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> names{"draft", "preview", "final", "reference"};
  return names;
}

Json preset_values(const std::string& name) {
  if (std::find(preset_names().begin(), preset_names().end(), name) == preset_names().end()) {
    const std::string near = nearest_word(name, preset_names());
    throw InputError("preset \"" + name + "\": expected one of draft, preview, final, reference" +
                     (near.empty() ? "" : " (did you mean \"" + near + "\"?)"));
  }
  Json doc = Json::object();
  apply_preset(doc, name, true);
  Json out = doc["model"];
  for (auto& item : doc["render"].items()) out[item.key()] = item.value();
  return out;
}

Scene parse_scene(Json doc, const std::string& file, const std::string& base_dir, const SceneOptions& options) {
  if (!doc.is_object()) throw InputError(file + ": top level: expected an object");
  expand_model_shorthand(doc);
  Json& render = doc["render"];
  if (render.is_null()) render = Json::object();
  if (!render.is_object()) throw InputError(file + ": render: expected an object, found " + render.dump());
  // Precedence, lowest first: built-in defaults, the preset named by render.preset, the
  // scene file, --preset (which overrides the file's preset knobs), --set.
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
    const std::string text = set_preset.substr(set_preset.find('=') + 1);
    Json v;
    try {
      v = Json::parse(text);
    } catch (const Json::exception&) {
      v = text;
    }
    if (!v.is_string()) throw InputError("--set " + set_preset + ": render.preset: expected a preset name");
    preset = v.get<std::string>();
    source = "--set " + set_preset + ": render.preset";
  } else if (!options.preset.empty()) {
    preset = options.preset;
    source = "--preset " + options.preset;
  }
  try {
    (void)preset_values(preset);
  } catch (const InputError& e) {
    throw InputError(source + ": " + e.what());
  }
  if (cli) apply_preset(doc, preset, true);
  doc["render"]["preset"] = preset;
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
  expand_model_shorthand(doc);
  // What the file and --set left unset comes from the preset (also after a --set that
  // replaced a whole object).
  apply_preset(doc, preset, false);

  Scene s;
  s.file = file;
  ParamReader root(doc, file);
  root.attribute_overrides(overrides);
  root_schema().read(root, s, ReadContext{base_dir, true});
  s.resolved = scene_to_json(s);
  return s;
}

Scene load_scene(const std::string& path, const SceneOptions& options) {
  Json doc = read_json_file(path);
  const std::string dir = fs::absolute(fs::path(path)).parent_path().string();
  return parse_scene(std::move(doc), path, dir, options);
}

Json scene_to_json(const Scene& s) { return root_schema().write(s); }

Json scene_key(const Scene& s, unsigned feeds) { return root_schema().key(scene_to_json(s), feeds); }

std::string scene_reference() {
  ParamDocs docs;
  root_schema().document("", docs);
  // The keyframe tracks' own lines, after the "keys" line the declaration gives.
  ParamDocs keys;
  document_keys(keys);
  for (const auto& k : keys)
    if (std::none_of(docs.begin(), docs.end(), [&](const ParamDoc& d) { return d.path == k.path; }))
      docs.push_back(k);
  return "Scene keys (shaft-render scene format, version 1). Paths are relative to the scene file.\n"
         "A key marked (type ...) exists for those types of its object only. Presets (render.preset or\n"
         "--preset): draft, preview, final, reference; one is always applied (default preview): the\n"
         "defaults below are preview's, and each preset's value is listed beside it.\n"
         "(required): the scene must give it. The same declarations as JSON Schema: --schema.\n\n" +
         format_param_docs(docs);
}

}  // namespace shaft
