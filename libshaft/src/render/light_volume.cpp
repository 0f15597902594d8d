#include "shaft/render/light_volume.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <unordered_set>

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

void LightVolume::plan_frame(const LightModel& light, const MediumInfo& info, double& amin, double& amax,
                             double& bmin, double& bmax, double& smin, double& smax) {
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

  amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300, smin = 1e300, smax = 0;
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

}

double LightVolume::plan_lattice(double cell, double amin, double amax, double bmin, double bmax, double smin,
                                 double smax) {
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
  full_[0] = fa, full_[1] = fb, full_[2] = fs;
  na_ = int(std::min(fa, 1e6)), nb_ = int(std::min(fb, 1e6)), ns_ = int(std::min(fs, 1e6));
  if (map_ == Map::kOct) da_ = (a1 - a0_) / (na_ - 1), db_ = (b1 - b0_) / (nb_ - 1);
  return 4.0 * fa * fb * fs;
}

namespace {
constexpr int kKeyBits = 21;
uint64_t brick_key(int64_t bi, int64_t bj, int64_t bk) {
  return (uint64_t(bi) << (2 * kKeyBits)) | (uint64_t(bj) << kKeyBits) | uint64_t(bk);
}
uint64_t column_key(int64_t bi, int64_t bj) { return (uint64_t(bi) << kKeyBits) | uint64_t(bj); }

// The optical depth of the column o + t·d (|d| = 1) over the cell [c0, c0 + ds]: `sub`
// midpoint samples of σ_t·d̄, h apart; 0, without a lookup, when no span of active voxels
// reaches the cell. `si` walks `spans` forward: cells come in increasing c0.
double cell_depth(Medium::Sampler& sampler, const std::vector<Span>& spans, size_t& si, const dvec3& o,
                  const dvec3& d, double c0, double ds, int sub, double h, const LightVolumeOptions& opt) {
  while (si < spans.size() && spans[si].t1 < c0) ++si;
  if (!(si < spans.size() && spans[si].t0 <= c0 + ds)) return 0.0;
  double sum = 0;
  for (int j = 0; j < sub; ++j) {
    bool active = false;
    const float dv = sampler.density(o + (c0 + (j + 0.5) * h) * d, opt.trilinear, active);
    if (active) sum += dv;
  }
  return opt.sigma_t * sum * h;
}
}  // namespace

bool LightVolume::light_box(const dvec3& lo, const dvec3& hi, double r[6]) const {
  r[0] = r[2] = r[4] = 1e300, r[1] = r[3] = r[5] = -1e300;
  int behind = 0;
  for (int i = 0; i < 8; ++i) {
    const dvec3 c(i & 1 ? hi.x : lo.x, i & 2 ? hi.y : lo.y, i & 4 ? hi.z : lo.z);
    double a = 0, b = 0, s;
    if (map_ == Map::kOrtho) {
      a = glm::dot(c, eu_), b = glm::dot(c, ev_), s = glm::dot(c, ew_);
    } else {
      const dvec3 q = c - origin_;
      const double z = glm::dot(q, ew_);
      s = glm::length(q);
      if (!(z > 1e-9 * s)) ++behind;
      else a = glm::dot(q, eu_) / z, b = glm::dot(q, ev_) / z;
    }
    r[0] = std::min(r[0], a), r[1] = std::max(r[1], a);
    r[2] = std::min(r[2], b), r[3] = std::max(r[3], b);
    r[4] = std::min(r[4], s), r[5] = std::max(r[5], s);
  }
  if (map_ == Map::kOrtho) return true;
  if (behind == 8) return false;  // wholly behind the light: no column of the map reaches it
  if (behind > 0) r[0] = r[2] = -1e300, r[1] = r[3] = 1e300;  // straddles the light's plane: every column
  r[4] = glm::length(glm::clamp(origin_, lo, hi) - origin_);  // the nearest point
  return true;
}

bool LightVolume::mark_bricks(const Medium& medium, size_t max_bricks, std::vector<uint64_t>& keys) const {
  keys.clear();
  const double limit = double(kB) * double(1 << kKeyBits) - 2;
  if (map_ == Map::kOct || full_[0] > limit || full_[1] > limit || full_[2] > limit) return false;
  const int64_t na = int64_t(full_[0]), nb = int64_t(full_[1]), ns = int64_t(full_[2]);
  std::unordered_set<uint64_t> set;
  bool ok = true;
  const dvec3 pad(voxel_);
  medium.for_each_leaf_box([&](const dvec3& lo, const dvec3& hi) {
    if (!ok) return;
    double r[6];
    if (!light_box(lo - pad, hi + pad, r)) return;
    // The node columns that can cross the box (±1 node) and the cells along them.
    const auto index = [](double x, int64_t lo_i, int64_t hi_i) {
      return int64_t(std::clamp(x, double(lo_i) - 1.0, double(hi_i) + 1.0));
    };
    const int64_t ia0 = std::max<int64_t>(0, index(std::floor((r[0] - a0_) / da_) - 1, 0, na - 1));
    const int64_t ia1 = std::min<int64_t>(na - 1, index(std::ceil((r[1] - a0_) / da_) + 1, 0, na - 1));
    const int64_t ib0 = std::max<int64_t>(0, index(std::floor((r[2] - b0_) / db_) - 1, 0, nb - 1));
    const int64_t ib1 = std::min<int64_t>(nb - 1, index(std::ceil((r[3] - b0_) / db_) + 1, 0, nb - 1));
    const int64_t k0 = std::max<int64_t>(0, index(std::floor((r[4] - s0_) / ds_) - 1, 0, ns - 2));
    const int64_t k1 = std::min<int64_t>(ns - 2, index(std::floor((r[5] - s0_) / ds_) + 1, 0, ns - 2));
    if (ia0 > ia1 || ib0 > ib1 || k0 > k1) return;
    // A brick holds nodes kB·b … kB·b + kB: node i lies in bricks (i − 1) / kB … i / kB.
    for (int64_t bi = std::max<int64_t>(0, ia0 - 1) / kB; bi <= ia1 / kB && ok; ++bi)
      for (int64_t bj = std::max<int64_t>(0, ib0 - 1) / kB; bj <= ib1 / kB && ok; ++bj)
        for (int64_t bk = k0 / kB; bk <= k1 / kB; ++bk) {
          set.insert(brick_key(bi, bj, bk));
          if (set.size() > max_bricks) {
            ok = false;
            break;
          }
        }
  });
  if (!ok) return false;
  keys.assign(set.begin(), set.end());
  std::sort(keys.begin(), keys.end());
  return true;
}

void LightVolume::plan(const LightModel& light, const Medium& medium, const LightVolumeOptions& opt) {
  const MediumInfo& info = medium.info();
  voxel_ = info.voxel_size;
  double amin, amax, bmin, bmax, smin, smax;
  plan_frame(light, info, amin, amax, bmin, bmax, smin, smax);
  // Resolution: `cell` along the columns and across them at the far side. The dense
  // lattice over the bounds when it fits in max_bytes; else the bricks where the leaves
  // project, at the same cell (a sparse shot: blobs far apart); else a grown cell.
  double cell = opt.cell;
  sparse_ = false;
  const double brick_bytes = 4.0 * (kB + 1) * (kB + 1) * (kB + 1);
  if (plan_lattice(cell, amin, amax, bmin, bmax, smin, smax) > opt.max_bytes && map_ != Map::kOct) {
    // The bounding box's lattice does not fit: fit the ranges to the active leaves instead,
    // those a spot's cone reaches (the light clips its own ranges to the cone).
    double fit[6] = {1e300, -1e300, 1e300, -1e300, 1e300, -1e300};
    const dvec3 pad(voxel_);
    medium.for_each_leaf_box([&](const dvec3& lo, const dvec3& hi) {
      double r[6];
      if (!light_box(lo - pad, hi + pad, r)) return;
      r[0] = std::max(r[0], amin), r[1] = std::min(r[1], amax), r[2] = std::max(r[2], bmin), r[3] = std::min(r[3], bmax);
      if (r[0] > r[1] || r[2] > r[3]) return;  // outside the cone: no light reaches it
      for (int k = 0; k < 6; k += 2) fit[k] = std::min(fit[k], r[k]), fit[k + 1] = std::max(fit[k + 1], r[k + 1]);
    });
    if (fit[0] <= fit[1] && fit[2] <= fit[3])
      amin = fit[0], amax = fit[1], bmin = fit[2], bmax = fit[3], smin = std::max(smin, fit[4]), smax = std::min(smax, fit[5]);
  }
  for (int iter = 0;; ++iter) {
    const double bytes = plan_lattice(cell, amin, amax, bmin, bmax, smin, smax);
    if (bytes <= opt.max_bytes || iter > 60) break;
    if (map_ != Map::kOct && mark_bricks(medium, size_t(opt.max_bytes / brick_bytes), brick_keys_)) {
      sparse_ = true;  // the lattice's full extent: only the bricks are stored
      na_ = int(full_[0]), nb_ = int(full_[1]), ns_ = int(full_[2]);
      break;
    }
    cell *= map_ == Map::kOct ? std::max(1.01, std::cbrt(bytes / opt.max_bytes) * 1.01) : 1.26;
  }
  cell_ = cell;
}

LightVolumeOptions light_volume_options(const RenderParams& render, const MediumInfo& info) {
  LightVolumeOptions vo;
  // A trilinear particle field coarser than the voxels changes only at its cells' scale:
  // cell and samples follow the particle cell there (issue 29: the volume's cost then stops
  // growing with the voxel count). Elsewhere, and with light_volume_unit voxel, the voxel.
  const bool particle = render.light_volume_unit == LightVolumeUnit::kParticle && info.trilinear_field &&
                        info.unit_voxels > 1;
  const double unit = particle ? info.unit_voxels * info.voxel_size : info.voxel_size;
  vo.cell = render.light_volume_cell * unit;
  vo.sample = 0.5 * unit;
  vo.trilinear = render.filter == DensityFilter::kTrilinear;
  return vo;
}

double estimate_light_volume_memory(const Scene& scene, const Medium& medium) {
  if (scene.model.kind != ModelKind::kPhysical || scene.render.transmittance != LightTransmittance::kVolume) return 0;
  const MediumInfo& info = medium.info();
  const LightVolumeOptions vo = light_volume_options(scene.render, info);
  double bytes = 0;
  for (const Light& l : scene.lights)
    if (l.type != LightType::kAmbient) bytes += LightVolume::planned_bytes(LightModel(l, info.voxel_size), medium, vo);
  return bytes;
}

double LightVolume::planned_bytes(const LightModel& light, const Medium& medium, const LightVolumeOptions& options) {
  LightVolume v;
  v.plan(light, medium, options);
  if (v.sparse_) return 4.0 * double(v.brick_keys_.size()) * (kB + 1) * (kB + 1) * (kB + 1);
  return 4.0 * double(v.nodes());
}

double LightVolume::planned_cell(const LightModel& light, const Medium& medium, const LightVolumeOptions& options) {
  LightVolume v;
  v.plan(light, medium, options);
  return v.cell_;
}

LightVolume::LightVolume(const LightModel& light, const Medium& medium, const LightVolumeOptions& opt,
                         Progress& progress) {
  const auto t_start = std::chrono::steady_clock::now();
  plan(light, medium, opt);
  if (sparse_) {
    build_sparse(medium, opt, progress);
    seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    return;
  }
  tau_.assign(size_t(na_) * nb_ * ns_, 0.f);

  // Integrate every column from the light outward: τ_k = τ_{k−1} + ∫ σ_t over one cell,
  // sub-sampled at opt.sample (half a voxel, or half a particle cell) so that coarse cells do
  // not skip thin dust. Columns are
  // independent: deterministic for any thread count.
  const int sub = std::max(1, int(std::ceil(ds_ / (opt.sample > 0 ? opt.sample : 0.5 * voxel_))));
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
        tau += cell_depth(sampler, spans, si, o, d, (k - 1) * ds_, ds_, sub, h, opt);
        col[k] = float(tau);
      }
    }
    progress.advance(uint64_t(range.size()));
  });
  progress.end();
  seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
}


void LightVolume::build_sparse(const Medium& medium, const LightVolumeOptions& opt, Progress& progress) {
  constexpr int N = kB + 1;  // nodes per brick and axis
  constexpr size_t kBrickNodes = size_t(N) * N * N;
  for (size_t i = 0; i < brick_keys_.size(); ++i) {
    const uint64_t key = brick_keys_[i];
    const int bi = int(key >> (2 * kKeyBits)), bj = int((key >> kKeyBits) & ((1u << kKeyBits) - 1)),
              bk = int(key & ((1u << kKeyBits) - 1));
    if (columns_.empty() || columns_.back().bi != bi || columns_.back().bj != bj) {
      column_of_.emplace(column_key(bi, bj), uint32_t(columns_.size()));
      columns_.push_back({bi, bj, {}, {}});
    }
    columns_.back().ks.push_back(bk);
    columns_.back().offset.push_back(i * kBrickNodes);
  }
  tau_.assign(brick_keys_.size() * kBrickNodes, 0.f);
  std::vector<uint64_t>().swap(brick_keys_);
  // Each node column as the dense build integrates it (the same samples, sums and order),
  // over its bricks only: cells outside them hold no active voxel, so τ is carried over.
  const int sub = std::max(1, int(std::ceil(ds_ / (opt.sample > 0 ? opt.sample : 0.5 * voxel_))));
  const double h = ds_ / sub;
  tbb::enumerable_thread_specific<std::unique_ptr<Medium::Sampler>> samplers(
      [&] { return medium.make_sampler(std::numeric_limits<float>::max()); });
  tbb::enumerable_thread_specific<std::vector<Span>> span_buf;
  progress.begin("light volume", uint64_t(columns_.size()));
  tbb::parallel_for(tbb::blocked_range<size_t>(0, columns_.size(), 1), [&](const tbb::blocked_range<size_t>& range) {
    progress.check_cancel();
    auto& sampler = *samplers.local();
    auto& spans = span_buf.local();
    for (size_t ci = range.begin(); ci < range.end(); ++ci) {
      const BrickColumn& bc = columns_[ci];
      for (int la = 0; la < N; ++la)
        for (int lb = 0; lb < N; ++lb) {
          const double a = a0_ + (int64_t(bc.bi) * kB + la) * da_, b = b0_ + (int64_t(bc.bj) * kB + lb) * db_;
          const dvec3 o = point(a, b, s0_);
          const dvec3 d = map_ == Map::kOrtho ? ew_ : glm::normalize(point(a, b, s0_ + 1.0) - o);
          double tau = 0;
          for (size_t r = 0; r < bc.ks.size();) {
            // A run of consecutive bricks: one span query over its cells.
            size_t e = r + 1;
            while (e < bc.ks.size() && bc.ks[e] == bc.ks[e - 1] + 1) ++e;
            const int64_t k_first = int64_t(bc.ks[r]) * kB, k_end = std::min<int64_t>(int64_t(bc.ks[e - 1] + 1) * kB, ns_ - 1);
            spans.clear();
            if (k_first < k_end) sampler.spans(o, d, double(k_first) * ds_, double(k_end) * ds_, spans);
            size_t si = 0;
            for (size_t q = r; q < e; ++q) {
              float* col = &tau_[bc.offset[q] + (size_t(la) * N + size_t(lb)) * N];
              col[0] = float(tau);
              for (int m = 0; m < kB; ++m) {
                const int64_t k = int64_t(bc.ks[q]) * kB + m;  // the cell from node k to k + 1
                if (k < ns_ - 1) tau += cell_depth(sampler, spans, si, o, d, double(k) * ds_, ds_, sub, h, opt);
                col[m + 1] = float(tau);
              }
            }
            r = e;
          }
        }
    }
    progress.advance(uint64_t(range.size()));
  });
  progress.end();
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
  if (sparse_) return sparse_depth(ia, ib, is, ta, tb, ts);
  auto at = [&](int i, int j, int k) { return double(tau_[(size_t(i) * nb_ + j) * ns_ + k]); };
  auto lerp_s = [&](int i, int j) { return at(i, j, is) + ts * (at(i, j, is + 1) - at(i, j, is)); };
  const double v0 = lerp_s(ia, ib) + tb * (lerp_s(ia, ib + 1) - lerp_s(ia, ib));
  const double v1 = lerp_s(ia + 1, ib) + tb * (lerp_s(ia + 1, ib + 1) - lerp_s(ia + 1, ib));
  return v0 + ta * (v1 - v0);
}

double LightVolume::sparse_depth(int ia, int ib, int is, double ta, double tb, double ts) const {
  constexpr int N = kB + 1;
  const int bi = ia / kB, bj = ib / kB, bk = is / kB;
  const auto it = column_of_.find(column_key(bi, bj));
  if (it == column_of_.end()) return 0.0;  // no active leaf projects here
  const BrickColumn& bc = columns_[it->second];
  const auto k = std::upper_bound(bc.ks.begin(), bc.ks.end(), bk);
  if (k == bc.ks.begin()) return 0.0;  // before the column's first brick
  const float* brick = &tau_[bc.offset[size_t(k - bc.ks.begin()) - 1]];
  const int la = ia - bi * kB, lb = ib - bj * kB;
  // Inside the brick: its nodes; past it (no brick here): its last slice, constant along s.
  const bool inside = k[-1] == bk;
  const int k0 = inside ? is - bk * kB : kB, k1 = inside ? k0 + 1 : kB;
  auto at = [&](int i, int j, int kk) { return double(brick[(size_t(la + i) * N + size_t(lb + j)) * N + size_t(kk)]); };
  auto lerp_s = [&](int i, int j) { return at(i, j, k0) + ts * (at(i, j, k1) - at(i, j, k0)); };
  const double v0 = lerp_s(0, 0) + tb * (lerp_s(0, 1) - lerp_s(0, 0));
  const double v1 = lerp_s(1, 0) + tb * (lerp_s(1, 1) - lerp_s(1, 0));
  return v0 + ta * (v1 - v0);
}

std::string LightVolume::describe() const {
  char buf[256];
  const char* kind = map_ == Map::kOrtho ? "orthographic" : map_ == Map::kPersp ? "perspective" : "octahedral";
  if (sparse_) {
    size_t bricks = 0;
    for (const BrickColumn& c : columns_) bricks += c.ks.size();
    std::snprintf(buf, sizeof buf,
                  "light volume %.0f×%.0f×%.0f %s, sparse: %zu bricks of %d³ nodes, cell %g (%g voxels), %.1f MiB, %.2f s",
                  full_[0], full_[1], full_[2], kind, bricks, kB + 1, cell_, cell_ / voxel_,
                  double(tau_.size()) * 4 / (1024.0 * 1024.0), seconds_);
    return buf;
  }
  std::snprintf(buf, sizeof buf, "light volume %d×%d×%d %s, cell %g (%g voxels), %.1f MiB, %.2f s", na_, nb_, ns_,
                kind, cell_, cell_ / voxel_, double(tau_.size()) * 4 / (1024.0 * 1024.0), seconds_);
  return buf;
}

}  // namespace shaft
