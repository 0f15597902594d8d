// The load region (render.load_clip): the convex pieces a render's samples and their paths
// toward the lights lie in, as half-spaces, and the per-leaf test of the loader.
#include "shaft/render/load_region.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>

#include "camera_frame.h"
#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"

namespace shaft {
namespace {

// A convex set: the hull of `points` plus every non-negative combination of `rays`.
struct Hull {
  std::vector<dvec3> points, rays;
};

// The camera's rays at shutter time t through the pixels [x0, x1) × [y0, y1) grown by
// `margin` pixels. A thin-lens ray leaves the lens at l (|l| ≤ A per axis) toward the point
// at lateral offset zf·u on the plane in focus (depth zf): at depth z ≥ 0 its offset is
// l·(1 − z/zf) + z·u, within ±A ± z·A/zf of the pinhole's z·u. So the rays lie in the
// rectangle of half-size A at the lens plus the cone of the pinhole's corner rays widened by
// A/zf (a pinhole: A = 0, the apex alone).
void add_camera(const Camera& c, const PixelRegion& px, double margin, Hull& h) {
  const CameraFrame f(c);
  const double A = f.aperture > 0 ? f.aperture : 0.0;
  const double s = A > 0 && f.focus > 0 ? A / f.focus : 0.0;
  const auto u = [&](double x) { return (2.0 * x / f.width - 1.0) * f.tan_half * f.aspect; };
  const auto v = [&](double y) { return (1.0 - 2.0 * y / f.height) * f.tan_half; };
  const double u0 = u(px.x0 - margin) - s, u1 = u(px.x1 + margin) + s;
  const double v0 = v(px.y1 + margin) - s, v1 = v(px.y0 - margin) + s;
  for (double a : {u0, u1})
    for (double b : {v0, v1}) h.rays.push_back(f.fwd + a * f.right + b * f.up);
  if (A > 0) {
    for (double a : {-A, A})
      for (double b : {-A, A}) h.points.push_back(f.origin + a * f.right + b * f.up);
  } else {
    h.points.push_back(f.origin);
  }
}

// The half-spaces of the separating-axis test between the hull and an axis-aligned box:
// the hull's face normals and the crosses of its edges with the box's, all among the
// crosses of pairs of {the hull's edge directions, the world axes}. A direction with a ray
// going up along it has no bound and is dropped. Any kept half-space holds the hull, so the
// test stays conservative whichever are kept.
LoadRegion::Piece half_spaces(const Hull& h) {
  std::vector<dvec3> edges = {dvec3(1, 0, 0), dvec3(0, 1, 0), dvec3(0, 0, 1)};
  for (size_t i = 0; i < h.points.size(); ++i)
    for (size_t j = i + 1; j < h.points.size(); ++j)
      if (glm::length(h.points[i] - h.points[j]) > 0) edges.push_back(h.points[i] - h.points[j]);
  for (const dvec3& r : h.rays) edges.push_back(r);
  std::vector<dvec3> normals = {edges[0], edges[1], edges[2]};
  for (size_t i = 0; i < edges.size(); ++i)
    for (size_t j = i + 1; j < edges.size(); ++j) {
      const dvec3 n = glm::cross(edges[i], edges[j]);
      const double len = glm::length(n);
      if (len > 1e-12 * glm::length(edges[i]) * glm::length(edges[j])) normals.push_back(n / len);
    }
  LoadRegion::Piece piece;
  for (const dvec3& n0 : normals)
    for (const double sign : {1.0, -1.0}) {
      const dvec3 n = sign * glm::normalize(n0);
      bool bounded = true;
      for (const dvec3& r : h.rays) bounded = bounded && glm::dot(n, r) <= 1e-12 * glm::length(r);
      if (!bounded) continue;
      double hmax = -1e300;
      for (const dvec3& p : h.points) hmax = std::max(hmax, glm::dot(n, p));
      bool dup = false;
      for (const LoadRegion::Axis& a : piece) dup = dup || (glm::dot(a.n, n) > 1 - 1e-14 && a.h <= hmax);
      if (!dup) piece.push_back({n, hmax});
    }
  return piece;
}

// The shutter times (frames from the frame) the camera and lights are taken at: the frame,
// and with an open shutter that keys move things over, 9 times across it.
std::vector<double> shutter_times(const Scene& scene) {
  const Camera& c = scene.camera;
  std::vector<double> t{0.0};
  if (!c.shutter_is_open() || !scene.keys.applied) return t;
  t.clear();
  const int n = 8;
  for (int k = 0; k <= n; ++k) t.push_back(c.shutter_open + (c.shutter_close - c.shutter_open) * k / n);
  if (!(c.shutter_open <= 0.0 && c.shutter_close >= 0.0)) t.push_back(0.0);
  std::sort(t.begin(), t.end());
  return t;
}

}  // namespace

std::optional<LoadRegion> LoadRegion::of_scene(const Scene& scene, const std::optional<PixelRegion>& pixels) {
  if (!scene.render.load_clip) return std::nullopt;
  LoadRegion r;
  r.model_ = scene.model;
  r.render_ = scene.render;
  const Camera& c = scene.camera;
  if (c.shutter_is_open() && scene.keys.fps > 0)
    r.motion_seconds_ = std::max(std::fabs(c.shutter_open), std::fabs(c.shutter_close)) / scene.keys.fps;
  const PixelRegion px = pixels ? *pixels : full_region(c.width, c.height);
  const bool physical = scene.model.kind == ModelKind::kPhysical;
  const std::vector<double> times = shutter_times(scene);
  const double margin = 2.0;  // pixels: sub-pixel jitter and the corners' rounding
  // One piece per pair of consecutive times (the hull of both covers the motion between
  // them, to within the margin) and, with the physical model, per light.
  for (size_t k = 0; k + 1 < std::max<size_t>(times.size(), 2); ++k) {
    const double ta = times[k], tb = times[std::min(k + 1, times.size() - 1)];
    Hull cam;
    add_camera(camera_at(scene, ta), px, margin, cam);
    if (tb != ta) add_camera(camera_at(scene, tb), px, margin, cam);
    bool lit = false;
    if (physical) {
      const std::vector<Light> la = lights_at(scene, ta), lb = lights_at(scene, tb);
      for (size_t i = 0; i < la.size(); ++i) {
        if (la[i].type == LightType::kAmbient) continue;
        Hull h = cam;
        for (const Light* l : {&la[i], &lb[i]}) {
          if (l->type == LightType::kDirectional) h.rays.push_back(-glm::normalize(l->direction));
          else h.points.push_back(l->position);
        }
        r.pieces_.push_back(half_spaces(h));
        lit = true;
      }
    }
    if (!lit) r.pieces_.push_back(half_spaces(cam));
    r.what_ = lit ? "the view and the lights" : "the view";
  }
  return r;
}

bool LoadRegion::keep(const dvec3& lo, const dvec3& hi, double pad) const {
  const dvec3 c = 0.5 * (lo + hi), e = 0.5 * (hi - lo) + dvec3(pad);
  for (const Piece& p : pieces_) {
    bool apart = false;
    for (const Axis& a : p) {
      const double low = glm::dot(a.n, c) - (std::fabs(a.n.x) * e.x + std::fabs(a.n.y) * e.y + std::fabs(a.n.z) * e.z);
      if (low > a.h) {
        apart = true;
        break;
      }
    }
    if (!apart) return true;
  }
  return false;
}

double LoadRegion::light_cell(const MediumInfo& info) const {
  if (model_.kind != ModelKind::kPhysical || render_.transmittance != LightTransmittance::kVolume) return 0.0;
  return light_volume_options(render_, info).cell;
}

double LoadRegion::pad(const MediumInfo& info) const {
  const double vs = info.voxel_size;
  // Trilinear or nearest: the voxels whose cells lie within a voxel of the sample.
  double pad = 2.0 * vs;
  if (model_.kind == ModelKind::kShaft) {
    // The particle cell around the sample, its neighbours within the reach, and the light
    // cache's voxel corners around them.
    const double unit = particle_unit(model_, info);
    pad += neighbour_reach(model_, vs, unit) + 2.0 * unit + vs;
  } else if (const double cell = light_cell(info); cell > 0) {
    // A light-volume lookup interpolates the nodes of the cell around the sample (one cell
    // per axis, so √3 cells away), whose columns run from the light and sample the
    // cell ahead of their node; the octahedral map's cells are up to ~1.6 times wider.
    pad += 3.0 * 1.6 * cell + vs;
  }
  return pad;
}

bool LeafTest::box_keeps(int x, int y, int z, int size) const {
  // The index box's cell edges [o − ½, o + size − ½] through the affine map.
  const double ci[3] = {x + 0.5 * size - 0.5, y + 0.5 * size - 0.5, z + 0.5 * size - 0.5};
  const double half = 0.5 * size;
  dvec3 c = xf_.t, e(0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      c[i] += xf_.m[i][j] * ci[j];
      e[i] += std::fabs(xf_.m[i][j]) * half;
    }
  return region_.keep(c - e, c + e, pad_);
}

bool LeafTest::operator()(int x, int y, int z) {
  const int p[3] = {x & ~127, y & ~127, z & ~127};
  if (!have_parent_ || p[0] != parent_[0] || p[1] != parent_[1] || p[2] != parent_[2]) {
    have_parent_ = true;
    for (int i = 0; i < 3; ++i) parent_[i] = p[i];
    parent_keep_ = box_keeps(p[0], p[1], p[2], 128);
  }
  return parent_keep_ && box_keeps(x, y, z, 8);
}

}  // namespace shaft
