#include "rig.h"

#include <algorithm>
#include <cstdio>

#include <glm/geometric.hpp>

#include "shaft/render/keys.h"

namespace shaft {
namespace detail {

// The options every light's visibility is built with. The probe reads the medium's active
// leaves (Sampler::spans) so that a directional light's map fits the active clusters.
VisibilityOptions visibility_options(const Scene& scene, const Medium& medium, double eps) {
  const MediumInfo& info = medium.info();
  const double vs = info.voxel_size;
  VisibilityOptions vo;
  vo.mode = scene.render.shadow == ShadowMode::kAuto ? ShadowMode::kShadowMap : scene.render.shadow;
  vo.map_size = scene.render.shadow_map_size;
  vo.pcf = scene.render.shadow_pcf;
  vo.reach = neighbour_reach(scene.model, vs, particle_unit(scene.model, info));
  vo.dark_tests = scene.model.kind == ModelKind::kShaft;  // the paper's neighbour light asks them
  vo.dilate = vo.reach + vs;
  vo.region_min = info.world_min - dvec3(vo.dilate);
  vo.region_max = info.world_max + dvec3(vo.dilate);
  vo.voxel_size = vs;
  vo.epsilon = eps;
  // The probe: does the ray cross an active leaf, and an active voxel (sampled every half
  // voxel inside the leaves' spans)?
  std::shared_ptr<Medium::Sampler> sampler = medium.make_sampler();
  auto spans = std::make_shared<std::vector<Span>>();
  vo.probe = [sampler, spans, vs](const dvec3& o, const dvec3& d, double tmax, bool& active_voxel) {
    sampler->spans(o, d, 0.0, tmax, *spans);
    bool active = false;
    active_voxel = false;
    for (auto it = spans->begin(); it != spans->end() && !active_voxel; ++it)
      for (double t = it->t0; t <= it->t1 && !active_voxel; t += 0.5 * vs) {
        sampler->density(o + t * d, false, active);
        active_voxel = active;
      }
    return !spans->empty();
  };
  return vo;
}

LightRig build_lights(const Scene& scene, const Medium& medium, const Geometry& geometry, const VisibilityOptions& vo,
                      Progress& progress, std::vector<std::string>& descriptions) {
  const double vs = medium.info().voxel_size;
  LightRig rig;
  for (const Light& l : scene.lights) {
    if (l.type == LightType::kAmbient) continue;  // no position, no shadow: added in render_pixel
    rig.models.push_back(std::make_unique<LightModel>(l, 0.5 * vs));  // r_min: half a voxel
    rig.visibility.push_back(make_visibility(geometry, *rig.models.back(), vo, progress));
    rig.lit.push_back({rig.models.back().get(), rig.visibility.back().get()});
    descriptions.push_back(rig.visibility.back()->describe());
  }
  return rig;
}

// What the shadowing of the lights depends on, as text: the scene's values declared as
// feeding the shadows (scene_key(kFeedsShadows): every light field, the shadow options;
// derived from the declarations, so a new light field is in the key by being declared),
// the neighbour reach, the volume's bounds and voxel size, the ray offset and the active
// clusters each map is fitted to (fit_key).
std::string rig_key(const Scene& scene, const Medium& medium, const Geometry& geometry, double eps,
                    const VisibilityOptions& vo) {
  const MediumInfo& info = medium.info();
  // The geometry too: keys may move an occluder between the frames of a sequence.
  std::string k = scene_key(scene, kFeedsShadows).dump() + ";" + scene_key(scene, kFeedsGeometry).dump() + ";";
  char buf[64];
  auto num = [&](double v) {
    std::snprintf(buf, sizeof buf, "%.17g,", v);
    k += buf;
  };
  auto vec = [&](const dvec3& v) {
    num(v.x);
    num(v.y);
    num(v.z);
  };
  num(neighbour_reach(scene.model, info.voxel_size, particle_unit(scene.model, info)));
  vec(info.world_min);
  vec(info.world_max);
  num(info.voxel_size);
  num(eps);
  k += vo.dark_tests ? "dark tests" : "no dark tests";
  for (const Light& l : scene.lights)
    if (l.type != LightType::kAmbient) k += ";" + fit_key(geometry, LightModel(l, 0.5 * info.voxel_size), vo);
  return k;
}

dvec3 sky_radiance(const std::vector<Light>& lights) {
  dvec3 sky(0);
  for (const Light& l : lights)
    if (l.type == LightType::kAmbient) sky += l.color * l.intensity;
  return sky;
}

double slice_time(const Camera& c, int k, int n) {
  return c.shutter_open + (k + 0.5) / n * (c.shutter_close - c.shutter_open);
}

namespace {

bool same_light(const Light& a, const Light& b) {
  return a.position == b.position && a.direction == b.direction && a.color == b.color && a.intensity == b.intensity;
}

// The items as their declaration writes them: equal when every declared value is.
bool same_items(const std::vector<GeometryItem>& a, const std::vector<GeometryItem>& b) {
  for (size_t i = 0; i < a.size(); ++i)
    if (geometry_schema().write(a[i]) != geometry_schema().write(b[i])) return false;
  return true;
}

bool lights_move(const Scene& scene, int n) {
  for (int k = 0; k < n; ++k) {
    const std::vector<Light> l = lights_at(scene, slice_time(scene.camera, k, n));
    for (size_t i = 0; i < l.size(); ++i)
      if (!same_light(l[i], scene.lights[i])) return true;
  }
  return false;
}

}  // namespace

bool geometry_moves(const Scene& scene, int n) {
  if (!scene.keys.moves_geometry()) return false;
  for (int k = 0; k < n; ++k)
    if (!same_items(geometry_at(scene, slice_time(scene.camera, k, n)), scene.geometry)) return true;
  return false;
}

std::vector<ShutterSlice> build_slices(const Scene& scene, const Medium& medium, const Geometry& frame_geometry,
                                       double eps, int n, Progress& progress, std::vector<std::string>& descriptions) {
  const bool own_geometry = geometry_moves(scene, n);
  std::vector<ShutterSlice> out(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    ShutterSlice& slice = out[size_t(k)];
    Scene at = scene;
    const double t = slice_time(scene.camera, k, n);
    at.lights = lights_at(scene, t);
    slice.sky = sky_radiance(at.lights);
    if (own_geometry) {
      at.geometry = geometry_at(scene, t);
      slice.geometry = std::make_unique<Geometry>(at.geometry);
    }
    const Geometry& geometry = own_geometry ? *slice.geometry : frame_geometry;
    VisibilityOptions vo = visibility_options(at, medium, eps);
    vo.fit_memo = make_fit_memo();
    std::vector<std::string> d;
    slice.rig = build_lights(at, medium, geometry, vo, progress, d);
    slice.model = make_integrator(at.model, at.render, medium, slice.rig.lit, &progress, &geometry);
    if (k == 0)
      for (std::string& line : d) descriptions.push_back(line + " (slice 1 of " + std::to_string(n) + " over the shutter)");
  }
  return out;
}

}  // namespace detail

int shutter_slices(const Scene& scene) {
  const Camera& c = scene.camera;
  if (!c.shutter_is_open() || !scene.keys.applied) return 0;
  bool keyed = false;
  for (const KeyTrack& k : scene.keys.tracks)
    keyed = keyed || k.target.compare(0, 7, "lights.") == 0 || k.target.compare(0, 9, "geometry.") == 0;
  if (!keyed) return 0;
  const int n = std::min(scene.render.shutter_slices, std::max(scene.render.spp, scene.render.lens_spp));
  // Lights and geometry keyed but still over the shutter (held keys, a track ending before
  // the frame): one set, as for a closed shutter.
  return detail::lights_move(scene, n) || detail::geometry_moves(scene, n) ? n : 0;
}

}  // namespace shaft
