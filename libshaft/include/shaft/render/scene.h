// The scene description of shaft-render: camera, lights, geometry, volume, model and
// render knobs, read strictly from versioned JSON (docs/render.md has the reference).
// Every key is declared once, in scene.cpp (a Schema per struct, core/schema.h): the
// reader, the resolved JSON, `--help-scene`, `--schema` and the cache keys come from it.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "shaft/core/math.h"
#include "shaft/core/params.h"
#include "shaft/core/schema.h"
#include "shaft/render/keys.h"

namespace shaft {

/// A pinhole camera, or a thin lens (aperture > 0). `fov_deg` is the VERTICAL field of view.
struct Camera {
  dvec3 from{0, -5, 1}, to{0, 0, 1}, up{0, 0, 1};
  double fov_deg = 40.0;
  int width = 640, height = 360;
  /// Width of a pixel over its height (Blender's pixel aspect X / Y): the image spans
  /// width · pixel_aspect / height times the vertical extent horizontally.
  double pixel_aspect = 1.0;
  /// Thin lens: the aperture's radius, world units (0: a pinhole, everything sharp). A
  /// lens of focal length F at f-stop N has radius F / (2N).
  double aperture = 0.0;
  /// Distance from the lens to the plane in focus along the viewing direction, world
  /// units; 0: the distance to `to` (which keys may move).
  double focus_distance = 0.0;
  /// Shutter interval in frames around the frame (Blender's convention: centred, length
  /// 0.5 is [-0.25, 0.25]). Equal ends: an instant (no motion blur).
  double shutter_open = 0.0, shutter_close = 0.0;
  bool shutter_is_open() const { return shutter_close > shutter_open; }
};

/// kAmbient: a uniform sky of radiance colour·intensity from every direction, unshadowed
/// (docs/render.md "Ambient light"); it lights surfaces and, in the physical model, the medium.
enum class LightType { kPoint, kSpot, kDirectional, kAmbient };

struct Light {
  LightType type = LightType::kPoint;
  dvec3 position{0, 0, 0};   ///< point, spot: world units
  dvec3 direction{0, 0, -1}; ///< spot axis / direction the directional light travels (unit)
  dvec3 color{1, 1, 1};
  double intensity = 1.0;    ///< point/spot: radiant intensity (per sr); directional: irradiance; ambient: radiance
  double cone_angle_deg = 30.0;  ///< spot: half-angle of the cone's outer edge
  double soft_edge_deg = 5.0;    ///< spot: width of the smooth fall-off inside the edge
  bool axis_cosine = false;      ///< spot: profile × cos(angle to the axis), as Cycles 3.x spots
  double distance = 100.0;       ///< directional: D_sp used by the Sun05 term, world units
};

enum class GeometryKind { kObj, kQuad, kBox };
/// Up axis of an OBJ file's coordinates. `kZ`: the file is in world axes (shaft's Z up).
/// `kY`: the Y-up convention of Blender's (and most tools') default OBJ export (forward −Z,
/// up +Y); file (x, y, z) is world (x, −z, y), before the item's scale, rotate, translate.
enum class UpAxis { kZ, kY };

struct GeometryItem {
  GeometryKind kind = GeometryKind::kBox;
  std::string path;               ///< obj: absolute path (resolved against the scene file)
  UpAxis up_axis = UpAxis::kZ;    ///< obj: the file's up axis
  dvec3 corner{0, 0, 0}, edge_u{1, 0, 0}, edge_v{0, 1, 0};  ///< quad
  dvec3 box_min{0, 0, 0}, box_max{1, 1, 1};                 ///< box
  dvec3 translate{0, 0, 0}, scale{1, 1, 1}, rotate_deg{0, 0, 0};  ///< obj, box
  dvec3 albedo{0.5, 0.5, 0.5};
  bool casts_shadow = true;
  bool visible = true;
};

struct VolumeDesc {
  std::string path;               ///< absolute path of the .vdb
  std::string density_grid = "density";
  std::string direction_grid = "direction";
  std::string velocity_grid = "velocity";  ///< read only with an open shutter; absent: still dust
  dvec3 translate{0, 0, 0};
  double scale = 1.0;
};

enum class TspForm { kPaper, kSun05 };

/// `kShaft`: the paper's model (default). `kPhysical`: single scattering in the same grids,
/// the reference the paper's model and other renderers are measured against (docs/physical.md).
enum class ModelKind { kShaft, kPhysical };

/// How I_o is weighted (paper §7 limitation): a constant (the paper), or by the local
/// single-scattering coefficient σ_s(d̄) ∝ d̄ relative to that of d̄ = io_reference.
enum class IoWeight { kConstant, kDensity };

/// The paper model's brightness scale. `kPaper`: I_o and I_s as Eq. 1 has them, times io_gain
/// and is_gain. `kRadiometric`: I_o is single scattering in the optically thin limit,
/// σ_s·E/(4π) with σ_s = density_scale·d̄ (the physical model's scale, a host renderer's
/// volume), and I_s is scaled by the same local σ_s(d̄)/(4π) (docs/model.md "Units").
enum class ModelUnits { kPaper, kRadiometric };

/// The model constants: the paper's (§4, Eq. 1, 3–5, 9; docs/model.md) and the physical model's.
/// Lengths of the paper's unit space are in particle cells (`unit`, docs/model.md "Units and spaces").
struct ModelParams {
  ModelKind kind = ModelKind::kShaft;
  double unit = 0;           ///< particle cell, world units; 0: recorded in the grid, else its voxel size
  double k_c = 7.0;          ///< neighbour distance scale, units (Eq. 3)
  double c1 = 0.05;          ///< β = ((1 − d̄) + c1)·c2 (Eq. 5)
  dvec3 c2{0.03};            ///< per unit, per channel (equal channels: the paper's grey dust)
  double k_d = 1.0;          ///< diffuse coefficient of L_p (Eq. 9)
  double k_s = 0.0;          ///< specular coefficient of L_p (Eq. 8's second line; 0: the paper)
  double phong_n = 10.0;     ///< Phong exponent n of the specular lobe (Sun's G_n), [1, 1000]
  double exponent = 0.4;     ///< Eq. 1: weight 1 − (1 − d̄)^exponent
  double io_gain = 1.0;      ///< constant multiplying I_o (paper §7)
  IoWeight io_weight = IoWeight::kConstant;
  double io_reference = 0.5; ///< io_weight density: the d̄ whose I_o weight is 1
  double is_gain = 1.0;      ///< 0 turns the I_s term off
  ModelUnits units = ModelUnits::kPaper;
  bool neighbour_occlusion = true;  ///< a neighbour behind a shadow caster does not light R_i
  TspForm t_sp = TspForm::kPaper;
  double t_sp_min = 1e-2, t_sp_max = 50.0;  ///< clamp of T_sp (docs/model.md: the paper form diverges)
  int neighbours = 1;
  // The physical model: σ_s = density_scale·d̄, σ_a = absorption·d̄ (1/world unit), per
  // channel (equal channels: a grey medium; docs/physical.md "Coloured scattering").
  dvec3 density_scale{1.0};
  dvec3 absorption{0.0};
  double g = 0.0;            ///< Henyey–Greenstein anisotropy, (−1, 1)
};

/// True when the model reads the direction grid (the paper's I_s term).
inline bool needs_direction(const ModelParams& m) { return m.kind == ModelKind::kShaft && m.is_gain > 0; }

enum class ShadowMode { kAuto, kShadowMap, kExact, kNone };
enum class DensityFilter { kNearest, kTrilinear };
/// Sun05 evaluation: default tables, 4× finer tables (G0 error ~5e-5), or quadrature (ms per call).
enum class Sun05Mode { kTable, kFine, kExact };
/// The physical model's transmittance toward a light through the medium: a precomputed
/// light-space volume (Dobashi's light map in 3D) or a march along every shadow ray.
enum class LightTransmittance { kVolume, kMarch };
/// What the light volume's cell and column samples are counted in: the voxel, or the
/// particle cell when the grid records a trilinear particle field coarser than its voxels.
enum class LightVolumeUnit { kParticle, kVoxel };

struct RenderParams {
  std::string preset = "preview";
  double step_voxels = 1.0;
  ShadowMode shadow = ShadowMode::kShadowMap;
  int shadow_map_size = 1024;
  int shadow_pcf = 1;        ///< PCF radius, texels
  int spp = 1;
  /// Samples per pixel when camera samples draw a lens point and a shutter time (an
  /// aperture, or an open shutter that moves the camera, a light or the dust): the larger
  /// of this and spp.
  int lens_spp = 4;
  /// Moving lights over an open shutter: the number of times (slice centres) their shadow
  /// maps and light volumes are built at, at most the samples per pixel.
  int shutter_slices = 4;
  uint64_t seed = 0;
  Sun05Mode sun05 = Sun05Mode::kTable;
  DensityFilter filter = DensityFilter::kNearest;
  int tile_size = 16;
  double exposure = 0.0;     ///< preview exposure, stops (when not exposure_auto)
  bool exposure_auto = true; ///< render.exposure "auto" (default): chosen from the image (io auto_exposure)
  bool skip_dark = true;     ///< skip samples shadowed within the neighbour reach (same image)
  /// The paper's model: I_o and the diffuse I_s per voxel, computed once where a sample
  /// needs them and interpolated trilinearly (render.light_cache "voxels"; changes the answer
  /// slightly, docs/render.md "Light cache"); false: evaluated at every sample.
  bool light_cache = false;
  // The physical model.
  LightTransmittance transmittance = LightTransmittance::kVolume;
  double light_volume_cell = 1.0;  ///< voxels: light-volume cell, or the shadow-ray step when marching
  LightVolumeUnit light_volume_unit = LightVolumeUnit::kParticle;  ///< what light_volume_cell counts
  double min_transmittance = 1e-4; ///< a ray stops once its transmittance falls below this
  /// render.load_clip auto: the loader reads only the leaf nodes the view (and, physical,
  /// the paths toward the lights) can read (docs/render.md); off: every leaf.
  bool load_clip = true;
};

struct Scene {
  std::string file;          ///< the scene file as given
  Camera camera;
  std::vector<Light> lights;
  std::vector<GeometryItem> geometry;
  VolumeDesc volume;
  ModelParams model;
  RenderParams render;
  /// Keyframes (`keys`): applied per frame by apply_keys (render/keys.cpp).
  Keys keys;
  /// The scene with every default filled in (for the EXR header and replay).
  Json resolved;
};

/// Sets the keyed camera, light and geometry values of `frame` (keys.h) and re-resolves the scene.
/// Throws InputError naming the frame when a keyed value is invalid there.
void apply_keys(Scene& scene, int64_t frame);

/// The camera at `shutter` frames from the frame apply_keys applied (motion blur): the
/// camera tracks evaluated at that fractional frame; the scene's camera when no key was
/// applied or no track moves the camera.
Camera camera_at(const Scene& scene, double shutter);

/// The lights at `shutter` frames from the frame apply_keys applied (motion blur): the
/// light tracks evaluated at that fractional frame; the scene's lights when no key was
/// applied. Throws InputError as apply_keys does for a keyed value invalid there.
std::vector<Light> lights_at(const Scene& scene, double shutter);

/// The geometry items at `shutter` frames from the frame apply_keys applied (motion blur):
/// the geometry tracks evaluated at that fractional frame; the scene's items when no key
/// was applied. Throws InputError as apply_keys does for a keyed value invalid there.
std::vector<GeometryItem> geometry_at(const Scene& scene, double shutter);

/// The names of the presets, coarse to fine.
const std::vector<std::string>& preset_names();
/// The render keys a preset sets, as a JSON object (throws InputError for unknown names).
Json preset_values(const std::string& name);

struct SceneOptions {
  std::vector<std::string> overrides;  ///< "--set key=value", applied last
  std::string preset;                  ///< --preset: overrides the scene file's preset knobs
};

/// Reads, validates and resolves a scene file. Throws InputError naming file and key.
Scene load_scene(const std::string& path, const SceneOptions& options = {});
/// Same, from an already parsed document; `base_dir` resolves relative paths.
Scene parse_scene(Json doc, const std::string& file, const std::string& base_dir,
                  const SceneOptions& options = {});

/// OpenEXR's standard camera attributes, row-vector convention (p' = p · M, as Imath):
/// `worldToCamera` maps world points to the left-handed camera space (x right, y up, z the
/// viewing direction, origin at camera.from); `worldToNDC` maps them, after the division by
/// the 4th component, to the image plane with (0, 0) the top-left and (1, 1) the
/// bottom-right corner of the frame, the third component being 1/z. Row-major, 16 values.
std::array<double, 16> world_to_camera(const Camera& camera);
std::array<double, 16> world_to_ndc(const Camera& camera);

/// The key reference printed by `shaft-render --help-scene`.
std::string scene_reference();

/// Resolved value of the scene as JSON (every default filled in), written by the scene's
/// declaration (scene_schema): the EXR header, the fingerprint and replay use it.
Json scene_to_json(const Scene& scene);

/// The declaration of every scene key (core/schema.h): `--help-scene`, `--schema`, presets.
const SchemaNode& scene_schema();
/// The declarations of the scene's parts, to read, write or extend one part alone.
const Schema<Camera>& camera_schema();
const Schema<Light>& light_schema();
const Schema<GeometryItem>& geometry_schema();
const Schema<VolumeDesc>& volume_schema();
const Schema<ModelParams>& model_schema();
const Schema<RenderParams>& render_schema();

/// The resolved values of the scene's keys that feed `feeds` (a Feeds bit set), nested as
/// in the scene; null when none does. Caches key on it (the shadow maps: kFeedsShadows).
Json scene_key(const Scene& scene, unsigned feeds);

}  // namespace shaft
