#include "shaft/render/light_volume.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "shaft/core/math.h"

namespace shaft {
namespace {

// Octahedral map of the unit sphere onto [−1, 1]² (continuous except along the folds).
void oct_encode(const dvec3& d, double& a, double& b) {
  const double l1 = std::fabs(d.x) + std::fabs(d.y) + std::fabs(d.z);
  double x = d.x / l1, y = d.y / l1;
  if (d.z < 0) {
    const double ox = x;
    x = (1 - std::fabs(y)) * (ox >= 0 ? 1 : -1);
    y = (1 - std::fabs(ox)) * (y >= 0 ? 1 : -1);
  }
  a = x;
  b = y;
}

dvec3 oct_decode(double a, double b) {
  dvec3 d(a, b, 1 - std::fabs(a) - std::fabs(b));
  if (d.z < 0) {
    const double ox = d.x;
    d.x = (1 - std::fabs(d.y)) * (ox >= 0 ? 1 : -1);
    d.y = (1 - std::fabs(ox)) * (d.y >= 0 ? 1 : -1);
  }
  return glm::normalize(d);
}

}  // namespace

void LightVolume::plan(const LightModel& light, const MediumInfo& info, const LightVolumeOptions& opt) {
  voxel_ = info.voxel_size;
  // The trilinear kernel reaches one voxel beyond the active voxels' bounds.
  const dvec3 lo = info.world_min - dvec3(voxel_), hi = info.world_max + dvec3(voxel_);
  dvec3 corners[8];
  for (int i = 0; i < 8; ++i) corners[i] = dvec3(i & 1 ? hi.x : lo.x, i & 2 ? hi.y : lo.y, i & 4 ? hi.z : lo.z);
  const Light& L = light.light();
  const dvec3 centre = 0.5 * (lo + hi);

  // Pick the map and the light frame.
  if (light.at_infinity()) {
    map_ = Map::kOrtho;
    ew_ = glm::normalize(L.direction);
  } else {
    origin_ = L.position;
    const dvec3 to_centre = centre - origin_;
    ew_ = L.type == LightType::kSpot ? glm::normalize(L.direction)
          : glm::length(to_centre) > 0 ? glm::normalize(to_centre)
                                       : dvec3(0, 0, 1);
    map_ = Map::kPersp;
  }
  orthonormal_frame(ew_, eu_, ev_);

  double amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300, smin = 1e300, smax = 0;
  if (map_ == Map::kOrtho) {
    for (const dvec3& c : corners) {
      amin = std::min(amin, glm::dot(c, eu_)), amax = std::max(amax, glm::dot(c, eu_));
      bmin = std::min(bmin, glm::dot(c, ev_)), bmax = std::max(bmax, glm::dot(c, ev_));
      smin = std::min(smin, glm::dot(c, ew_)), smax = std::max(smax, glm::dot(c, ew_));
    }
  } else {
    // Perspective when the whole box lies in front of the light within ~76° of the axis;
    // a spot clips the range to its cone (outside it no light arrives). Otherwise octahedral.
    bool front = true;
    for (const dvec3& c : corners) {
      const dvec3 q = c - origin_;
      const double z = glm::dot(q, ew_);
      smax = std::max(smax, glm::length(q));
      if (!(z > 1e-9 * glm::length(q))) {
        front = false;
        continue;
      }
      const double a = glm::dot(q, eu_) / z, b = glm::dot(q, ev_) / z;
      amin = std::min(amin, a), amax = std::max(amax, a), bmin = std::min(bmin, b), bmax = std::max(bmax, b);
    }
    const double kMaxTan = 4.0;
    if (L.type == LightType::kSpot) {
      const double tc = std::tan(L.cone_angle_deg * kPi / 180.0);
      if (!front) amin = bmin = -tc, amax = bmax = tc;
      amin = std::max(amin, -tc), amax = std::min(amax, tc), bmin = std::max(bmin, -tc), bmax = std::min(bmax, tc);
      front = tc <= kMaxTan;
    }
    front = front && std::max({-amin, amax, -bmin, bmax}) <= kMaxTan;
    if (!front) map_ = Map::kOct, amin = bmin = -1, amax = bmax = 1;
    // Distance from the light to the box (0 inside).
    const dvec3 nearest = glm::clamp(origin_, lo, hi);
    smin = glm::length(nearest - origin_);
  }

  // Resolution: `cell` along the columns and across them at the far side; grow the cell
  // until the volume fits in max_bytes.
  double cell = opt.cell;
  for (int iter = 0;; ++iter) {
    s0_ = map_ == Map::kOrtho ? smin - cell : std::max(0.0, smin - cell);
    const double s1 = smax + cell;
    ds_ = cell;
    if (map_ == Map::kOrtho) da_ = db_ = cell;
    else if (map_ == Map::kPersp) da_ = db_ = cell / s1;
    else da_ = db_ = cell / (1.77 * s1);  // ~1.77 rad per unit of the octahedral square
    a0_ = amin - (map_ == Map::kOct ? 0 : da_);
    b0_ = bmin - (map_ == Map::kOct ? 0 : db_);
    const double a1 = amax + (map_ == Map::kOct ? 0 : da_), b1 = bmax + (map_ == Map::kOct ? 0 : db_);
    const double fa = std::ceil((a1 - a0_) / da_) + 1, fb = std::ceil((b1 - b0_) / db_) + 1,
                 fs = std::ceil((s1 - s0_) / ds_) + 1;
    const double bytes = 4.0 * fa * fb * fs;
    if (bytes <= opt.max_bytes || iter > 60) {
      na_ = int(std::min(fa, 1e6)), nb_ = int(std::min(fb, 1e6)), ns_ = int(std::min(fs, 1e6));
      if (map_ == Map::kOct) da_ = (a1 - a0_) / (na_ - 1), db_ = (b1 - b0_) / (nb_ - 1);
      break;
    }
    cell *= std::max(1.01, std::cbrt(bytes / opt.max_bytes) * 1.01);
  }
  cell_ = cell;
}

LightVolumeOptions light_volume_options(const RenderParams& render, const MediumInfo& info) {
  LightVolumeOptions vo;
  vo.cell = render.light_volume_cell * info.voxel_size;
  vo.trilinear = render.filter == DensityFilter::kTrilinear;
  return vo;
}

double LightVolume::planned_bytes(const LightModel& light, const MediumInfo& info, const LightVolumeOptions& options) {
  LightVolume v;
  v.plan(light, info, options);
  return 4.0 * double(v.nodes());
}

LightVolume::LightVolume(const LightModel& light, const Medium& medium, const LightVolumeOptions& opt,
                         Progress& progress) {
  const auto t_start = std::chrono::steady_clock::now();
  const MediumInfo& info = medium.info();
  plan(light, info, opt);
  tau_.assign(size_t(na_) * nb_ * ns_, 0.f);

  // Integrate every column from the light outward: τ_k = τ_{k−1} + ∫ σ_t over one cell,
  // sub-sampled at half a voxel so that coarse cells do not skip thin dust. Columns are
  // independent: deterministic for any thread count.
  const int sub = std::max(1, int(std::ceil(ds_ / (0.5 * voxel_))));
  const double h = ds_ / sub;
  tbb::enumerable_thread_specific<std::unique_ptr<Medium::Sampler>> samplers(
      [&] { return medium.make_sampler(std::numeric_limits<float>::max()); });
  tbb::enumerable_thread_specific<std::vector<Span>> span_buf;
  const int columns = na_ * nb_;
  progress.begin("light volume", uint64_t(columns));
  tbb::parallel_for(tbb::blocked_range<int>(0, columns, 64), [&](const tbb::blocked_range<int>& range) {
    progress.check_cancel();
    auto& sampler = *samplers.local();
    auto& spans = span_buf.local();
    for (int c = range.begin(); c < range.end(); ++c) {
      const int ia = c / nb_, ib = c % nb_;
      const double a = a0_ + ia * da_, b = b0_ + ib * db_;
      // The column is the ray o + t·d (|d| = 1) from its first node, t = s − s0.
      const dvec3 o = point(a, b, s0_);
      const dvec3 d = map_ == Map::kOrtho ? ew_ : glm::normalize(point(a, b, s0_ + 1.0) - o);
      sampler.spans(o, d, 0.0, (ns_ - 1) * ds_, spans);
      float* col = &tau_[size_t(c) * ns_];
      double tau = 0;
      size_t si = 0;
      for (int k = 1; k < ns_; ++k) {
        const double c0 = (k - 1) * ds_;
        // Skip whole cells between spans: no active voxel there.
        while (si < spans.size() && spans[si].t1 < c0) ++si;
        if (si < spans.size() && spans[si].t0 <= c0 + ds_) {
          double sum = 0;
          for (int j = 0; j < sub; ++j) {
            bool active = false;
            const float dv = sampler.density(o + (c0 + (j + 0.5) * h) * d, opt.trilinear, active);
            if (active) sum += dv;
          }
          tau += opt.sigma_t * sum * h;
        }
        col[k] = float(tau);
      }
    }
    progress.advance(uint64_t(range.size()));
  });
  progress.end();
  seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
}

dvec3 LightVolume::point(double a, double b, double s) const {
  if (map_ == Map::kOrtho) return a * eu_ + b * ev_ + s * ew_;
  dvec3 d;
  if (map_ == Map::kPersp) {
    d = glm::normalize(a * eu_ + b * ev_ + ew_);
  } else {
    const dvec3 f = oct_decode(a, b);
    d = f.x * eu_ + f.y * ev_ + f.z * ew_;
  }
  return origin_ + s * d;
}

bool LightVolume::coords(const dvec3& p, double& a, double& b, double& s) const {
  if (map_ == Map::kOrtho) {
    a = glm::dot(p, eu_), b = glm::dot(p, ev_), s = glm::dot(p, ew_);
    return true;
  }
  const dvec3 q = p - origin_;
  s = glm::length(q);
  const double x = glm::dot(q, eu_), y = glm::dot(q, ev_), z = glm::dot(q, ew_);
  if (map_ == Map::kPersp) {
    if (!(z > 0)) return false;
    a = x / z, b = y / z;
    return true;
  }
  if (!(s > 0)) return false;
  oct_encode(dvec3(x, y, z) / s, a, b);
  return true;
}

double LightVolume::optical_depth(const dvec3& p) const {
  double a, b, s;
  if (!coords(p, a, b, s)) return 0.0;
  const double fa = (a - a0_) / da_, fb = (b - b0_) / db_;
  if (!(fa >= 0 && fa <= na_ - 1 && fb >= 0 && fb <= nb_ - 1)) return 0.0;
  const double fs = std::clamp((s - s0_) / ds_, 0.0, double(ns_ - 1));
  const int ia = std::min(int(fa), na_ - 2), ib = std::min(int(fb), nb_ - 2), is = std::min(int(fs), ns_ - 2);
  const double ta = fa - ia, tb = fb - ib, ts = fs - is;
  auto at = [&](int i, int j, int k) { return double(tau_[(size_t(i) * nb_ + j) * ns_ + k]); };
  auto lerp_s = [&](int i, int j) { return at(i, j, is) + ts * (at(i, j, is + 1) - at(i, j, is)); };
  const double v0 = lerp_s(ia, ib) + tb * (lerp_s(ia, ib + 1) - lerp_s(ia, ib));
  const double v1 = lerp_s(ia + 1, ib) + tb * (lerp_s(ia + 1, ib + 1) - lerp_s(ia + 1, ib));
  return v0 + ta * (v1 - v0);
}

std::string LightVolume::describe() const {
  char buf[256];
  const char* kind = map_ == Map::kOrtho ? "orthographic" : map_ == Map::kPersp ? "perspective" : "octahedral";
  std::snprintf(buf, sizeof buf, "light volume %d×%d×%d %s, cell %g (%g voxels), %.1f MiB, %.2f s", na_, nb_, ns_,
                kind, cell_, cell_ / voxel_, double(tau_.size()) * 4 / (1024.0 * 1024.0), seconds_);
  return buf;
}

}  // namespace shaft
