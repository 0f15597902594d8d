#include "shaft/render/paper_model.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <limits>
#include <optional>

#include <glm/geometric.hpp>
#include <tbb/concurrent_unordered_map.h>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"
#include "shaft/core/math.h"

namespace shaft {

/// Where shadow casters lie within a distance `reach`: a coarse grid of cells over a
/// region, each marked when some caster triangle may come within `reach` of a point in it
/// (conservative). Points outside the region count as near.
class OccluderGrid {
 public:
  OccluderGrid(const Geometry& geometry, const dvec3& lo, const dvec3& hi, double reach);
  bool near(const dvec3& p) const;
  size_t marked() const { return marked_; }
  size_t cells() const { return cells_.size(); }

 private:
  dvec3 lo_;
  double inv_h_ = 1;
  int n_[3] = {1, 1, 1};
  std::vector<uint8_t> cells_;
  size_t marked_ = 0;
};

/// render.light_cache: the paper's diffuse I_s per voxel, in blocks of 8³ voxels made on
/// first use. Entry e = 1 … kNodes of a voxel is the diffuse I_s at its centre for the d̄ of
/// node e (node 0 is d̄ = 0, I_s = 0, not stored); between nodes I_s is linear in Eq. 1's
/// weight w. The nodes (node_dbar, node_w, ascending) are half equally spaced in w and half
/// equally spaced in log T_sp between the clamps (the paper's T_sp = d̄ / (k_c (1 − d̄))),
/// where sparse dust's I_s turns from ∝ w to flat. Any thread may fill an entry: the first
/// to claim it stores it, the others use their own (identical) result, so no entry is read
/// before it is written and none is written twice.
class LightCache {
 public:
  static constexpr int kNodes = 16;
  std::vector<double> node_dbar, node_w;  // kNodes + 1 nodes, node 0 = (0, 0)
  struct Block {
    std::atomic<uint8_t> state[512][kNodes];  // 0 empty, 1 being written, 2 ready
    float value[512][kNodes][3];
    Block() {
      for (auto& v : state)
        for (auto& s : v) s.store(0, std::memory_order_relaxed);
    }
  };
  struct KeyHash {
    size_t operator()(const glm::ivec3& k) const {
      return size_t(hash_words(uint64_t(uint32_t(k.x)), uint64_t(uint32_t(k.y)), uint64_t(uint32_t(k.z))));
    }
  };
  LightCache(double exponent, double k_c, double t_min, double t_max) {
    std::vector<double> d{0.0};
    const int half = kNodes / 2;
    for (int j = 1; j <= half; ++j) d.push_back(1.0 - std::pow(1.0 - double(j) / half, 1.0 / exponent));
    if (k_c > 0 && t_max > t_min && t_min > 0)
      for (int j = 0; j < kNodes - half; ++j) {
        const double T = t_min * std::pow(t_max / t_min, double(j) / (kNodes - half - 1));
        d.push_back(k_c * T / (1.0 + k_c * T));
      }
    // Ascending, each node once; fewer than kNodes + 1 (k_c = 0, T_sp clamps equal or from
    // 0) leave the rest at d̄ = 1, spans of zero width that shade() never interpolates across.
    std::sort(d.begin(), d.end());
    d.erase(std::unique(d.begin(), d.end()), d.end());
    d.resize(kNodes + 1, 1.0);
    node_dbar = d;
    for (double x : d) node_w.push_back(1.0 - std::pow(1.0 - x, exponent));
  }
  ~LightCache() {
    for (auto& kv : blocks_) delete kv.second;
  }
  /// The block holding voxels key·8 … key·8 + 7 (made if missing).
  Block* block(const glm::ivec3& key) {
    auto it = blocks_.find(key);
    if (it != blocks_.end()) return it->second;
    auto* b = new Block;
    auto res = blocks_.insert({key, b});
    if (!res.second) delete b;  // another thread made it first
    return res.first->second;
  }
  size_t blocks() const { return blocks_.size(); }

 private:
  tbb::concurrent_unordered_map<glm::ivec3, Block*, KeyHash> blocks_;
};

double light_cache_bytes(const LightCache& cache) { return double(cache.blocks()) * sizeof(LightCache::Block); }

namespace {

// The 26 cells around a voxel: the k-th neighbour particle (k ≥ 1) takes its direction
// from one of them, picked by a hash of (voxel, k) alone (docs/model.md step 3: "a deterministic
// neighbouring cell"). The choice is part of the model, like the grids, so render.seed,
// which moves only the samples, leaves it alone: renders with different seeds are
// independent estimates of one answer (docs/trade.md measures the reference that way).
glm::ivec3 neighbour_cell(const glm::ivec3& voxel, int k) {
  if (k == 0) return {0, 0, 0};
  // The 26 offsets of the 3×3×3 block without its centre (index 13): block index i is
  // (i % 3 − 1, (i / 3) % 3 − 1, i / 9 − 1).
  static constexpr auto kOffsets = [] {
    std::array<std::array<int8_t, 3>, 26> t{};
    for (int n = 0; n < 26; ++n) {
      const int i = n >= 13 ? n + 1 : n;
      t[size_t(n)] = {int8_t(i % 3 - 1), int8_t((i / 3) % 3 - 1), int8_t(i / 9 - 1)};
    }
    return t;
  }();
  const uint64_t h = cell_hash(hash_words(pack_coord(voxel.x, voxel.y, voxel.z), uint64_t(k)), Channel::kNeighbour, 0);
  const auto& o = kOffsets[size_t(h % 26)];
  return {o[0], o[1], o[2]};
}

// Closest point of triangle abc to p (Ericson, Real-Time Collision Detection, §5.1.5).
dvec3 closest_on_triangle(const dvec3& p, const dvec3& a, const dvec3& b, const dvec3& c) {
  const dvec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const dvec3 bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const dvec3 cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = va + vb + vc;
  if (!(std::fabs(denom) > 0)) return a;  // degenerate (Embree's float copy of a sliver)
  return a + ab * (vb / denom) + ac * (vc / denom);
}

// Up to this many cells per axis: a few MB at most, built in milliseconds for the scenes
// of docs/ (the cell grows beyond the reach when the region is large).
constexpr int kMaxOccluderCells = 256;

}  // namespace

OccluderGrid::OccluderGrid(const Geometry& geometry, const dvec3& lo, const dvec3& hi, double reach) : lo_(lo) {
  const dvec3 ext = glm::max(hi - lo, dvec3(1e-300));
  // Cells of a quarter of the reach: a cell is marked out to reach + 0.43·reach, so few
  // samples farther than the reach from a caster pay for a test.
  double h = std::max(0.25 * reach, std::max({ext.x, ext.y, ext.z}) / kMaxOccluderCells);
  if (!(h > 0) || !std::isfinite(h)) h = std::max({ext.x, ext.y, ext.z, 1e-300});
  inv_h_ = 1.0 / h;
  for (int i = 0; i < 3; ++i) n_[i] = std::clamp(int(std::ceil(ext[i] * inv_h_)), 1, kMaxOccluderCells);
  cells_.assign(size_t(n_[0]) * n_[1] * n_[2], 0);
  // A cell is near when its centre lies within reach + half its diagonal of a triangle:
  // then some point of the cell may lie within reach of it.
  const double r = reach + 0.5 * std::sqrt(3.0) * h;
  geometry.for_each_caster_triangle([&](const dvec3& a, const dvec3& b, const dvec3& c) {
    const dvec3 tlo = glm::min(a, glm::min(b, c)) - dvec3(r), thi = glm::max(a, glm::max(b, c)) + dvec3(r);
    int i0[3], i1[3];
    for (int k = 0; k < 3; ++k) {
      i0[k] = int(std::clamp(std::floor((tlo[k] - lo_[k]) * inv_h_), 0.0, double(n_[k])));
      i1[k] = int(std::clamp(std::floor((thi[k] - lo_[k]) * inv_h_), -1.0, double(n_[k] - 1)));
    }
    for (int z = i0[2]; z <= i1[2]; ++z)
      for (int y = i0[1]; y <= i1[1]; ++y)
        for (int x = i0[0]; x <= i1[0]; ++x) {
          uint8_t& cell = cells_[(size_t(z) * n_[1] + y) * n_[0] + x];
          if (cell) continue;
          const dvec3 centre = lo_ + (dvec3(x, y, z) + 0.5) * h;
          const dvec3 q = closest_on_triangle(centre, a, b, c);
          if (glm::dot(q - centre, q - centre) <= r * r) {
            cell = 1;
            ++marked_;
          }
        }
  });
}

bool OccluderGrid::near(const dvec3& p) const {
  int idx[3];
  for (int k = 0; k < 3; ++k) {
    const double f = std::floor((p[k] - lo_[k]) * inv_h_);
    if (!(f >= 0 && f < n_[k])) return true;  // outside (or NaN): test
    idx[k] = int(f);
  }
  return cells_[(size_t(idx[2]) * n_[1] + idx[1]) * n_[0] + idx[0]] != 0;
}

namespace {

std::vector<double> specular_exponents(const ModelParams& m) {
  if (m.k_s > 0) return {m.phong_n};
  return {};
}

}  // namespace

PaperIntegrator::PaperIntegrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                                 std::vector<LitLight> lights, const Geometry* occluders, IntegratorKeep* keep)
    : Integrator(model, render, medium, std::move(lights), 1.f) {
  reach_ = neighbour_reach(model_, voxel_size_, unit_);
  // Radiometric units: σ_s(io_reference)/(4π), isotropic scattering per unit solid angle.
  radiometric_ = model_.units == ModelUnits::kRadiometric;
  sigma_ref_ = model_.density_scale * (model_.io_reference / (4.0 * kPi));
  has_boundary_ = medium.info().boundary_falloff > 0;
  // The Sun05 evaluator with the Phong exponents whose G_n tables are built up front
  // (lock-free lookups).
  if (needs_direction(model_)) {
    const std::vector<double> specular = specular_exponents(model_);
    if (render_.sun05 == Sun05Mode::kFine) {
      // 2× the nodes per axis of the default surface table: G0 error ~5e-5 (docs/sun05.md).
      sun05::TableResolution res;
      res.surface_t = 1024;
      res.surface_angle = 513;
      sun_.emplace(res, specular);
    } else {
      sun_.emplace(render_.sun05 == Sun05Mode::kExact ? sun05::Mode::exact : sun05::Mode::table, specular);
    }
  }
  if (render_.light_cache) {
    if (keep && keep->light_cache) {
      light_cache_ = keep->light_cache;
      ++keep->light_cache_reused;
    } else {
      light_cache_ = std::make_shared<LightCache>(model_.exponent, model_.k_c, model_.t_sp_min, model_.t_sp_max);
      if (keep) keep->light_cache = light_cache_;
    }
  }
  // No light through walls: the segment R → C is tested where a caster lies within the
  // neighbour distance (k_c units) of R; the grid of such places makes the test free elsewhere.
  if (needs_direction(model_) && model_.neighbour_occlusion && occluders && occluders->has_casters() &&
      render_.shadow != ShadowMode::kNone && model_.k_c > 0) {
    occluders_ = occluders;
    const MediumInfo& mi = medium_.info();
    const double r = model_.k_c * unit_ * 1.01;
    walls_ = std::make_unique<OccluderGrid>(*occluders, mi.world_min - dvec3(voxel_size_),
                                            mi.world_max + dvec3(voxel_size_), r);
    if (walls_->marked() == 0) {  // no caster near the dust: no test anywhere
      walls_.reset();
      occluders_ = nullptr;
    }
  }
}

PaperIntegrator::~PaperIntegrator() = default;

bool PaperIntegrator::walls_near(const dvec3& p) const { return walls_ && walls_->near(p); }

void PaperIntegrator::sample(State& st, const dvec3& R, float dbar, dvec3& io, dvec3& is, const dvec3& ray_dir) const {
  gather(st, R, dbar, io, is, ray_dir, kAll);
}

void PaperIntegrator::gather(State& st, const dvec3& R, double dbar, dvec3& io, dvec3& is, const dvec3& ray_dir,
                        unsigned terms, double* weight) const {
  io = dvec3(0);
  is = dvec3(0);
  // Eq. 1 weight: with d̄ = 0 it is exactly 0 and I_s is never evaluated.
  const double w = 1.0 - std::pow(1.0 - dbar, model_.exponent);
  if (weight) *weight = w;
  // The specular term mirrors the view direction (toward the eye) about the facing.
  const bool specular =
      (terms & kSpecular) && model_.k_s > 0 && (ray_dir.x != 0 || ray_dir.y != 0 || ray_dir.z != 0);
  const bool diffuse = terms & kDiffuse;
  const bool scatter = w > 0 && model_.is_gain > 0 && (specular || diffuse);

  // Step 3, first half: the neighbour particles C_i = R_i + D_i·dir(R_i), D_i = k_c (1 − d̄)
  // units (Eq. 3–4). Their shadow lookups are prefetched here, so that the memory is on its
  // way while I_o is computed; the radiance follows below.
  const double D_units = model_.k_c * (1.0 - dbar);
  const double D_i = D_units * unit_;
  const int n = model_.neighbours;
  dvec3 dirs[8];
  int particles = 0;
  if (scatter) {
    // The particle cell of R (its voxel when unit = voxel size: the grids of old, unchanged).
    const bool per_voxel = unit_voxels_ == 1.0;
    const glm::ivec3 cell = per_voxel ? st.sampler->voxel(R) : st.sampler->cell(R, unit_voxels_);
    // No light through walls: only near a caster is the segment R → C_i tested.
    const bool test_walls = occluders_ && walls_->near(R) && D_i > 0;
    for (int k = 0; k < n && k < 8; ++k) {
      const glm::ivec3 off = neighbour_cell(cell, k);
      const dvec3 dir = per_voxel || k == 0 ? st.sampler->direction(R, off)
                                            : st.sampler->cell_direction(cell + off, unit_voxels_);
      if (dir.x == 0 && dir.y == 0 && dir.z == 0) continue;  // "no direction": no particle
      ++st.stats.neighbours;
      if (test_walls) {
        ++st.stats.segment_queries;
        if (occluders_->occluded(R, dir, 0.0, D_i)) continue;  // C_i lies behind a wall
      }
      dirs[particles++] = dir;
      for (const auto& l : lights_) l.visibility->prefetch(R + D_i * dir);
    }
  }

  // Step 2: I_o, the light arriving at R_i with its visibility.
  for (const auto& l : lights_) {
    if (!(model_.io_gain > 0) || !(terms & kIo)) break;  // I_o is off: no light or shadow work for it
    const dvec3 a = l.model->arriving(R);
    if (a.x <= 0 && a.y <= 0 && a.z <= 0) continue;  // outside the cone: no shadow work
    const double v = l.visibility->visible(R, st.stats.shadow_queries);
    io += a * v;
  }
  io *= model_.io_gain;
  if (radiometric_) io *= sigma_ref_;
  // Paper §7: I_o weighted by the local dust's single-scattering coefficient σ_s ∝ d̄,
  // relative to that of d̄ = io_reference (docs/render.md); radiometric units are σ_s itself.
  if ((model_.io_weight == IoWeight::kDensity || radiometric_) && (terms & kIoWeight)) io *= dbar / model_.io_reference;
  if (!scatter) return;

  // Step 3, second half: what each particle reflects toward R.
  // β = ((1 − d̄) + c1)·c2 per unit (Eq. 5), in 1/world unit for Sun's formulas; per channel.
  const dvec3 beta = ((1.0 - dbar) + model_.c1) * model_.c2 / unit_;
  const bool grey = beta.x == beta.y && beta.y == beta.z;
  // The paper's T_sp depends on d̄ alone: one value, and one Sun05 table row, for every
  // neighbour and light of this sample (made on first use: dark neighbours need none).
  const bool paper_tsp = model_.t_sp == TspForm::kPaper;
  const double paper_T_sp =
      std::clamp(D_units > 0 ? dbar / D_units : model_.t_sp_max, model_.t_sp_min, model_.t_sp_max);
  std::optional<sun05::SurfaceRow> row;
  for (int p = 0; p < particles; ++p) {
    const dvec3& dir = dirs[p];
    const dvec3 C = R + D_i * dir;
    const dvec3 facing = -dir;  // n = normalize(R_i − C_i), well defined also as D_i → 0
    dvec3 mirror(0);
    if (specular) {
      const dvec3 v = -ray_dir;  // toward the eye
      mirror = 2.0 * glm::dot(facing, v) * facing - v;
    }
    for (const auto& l : lights_) {
      const double prof = l.model->profile(C);
      if (!(prof > 0)) continue;
      const double vis = l.visibility->visible(C, st.stats.shadow_queries);
      if (!(vis > 0)) continue;
      double D_sp = 0;
      const dvec3 to = l.model->to_light(C, D_sp);
      if (l.model->at_infinity()) D_sp = l.model->light().distance;
      const double cos_s = std::clamp(glm::dot(facing, to), -1.0, 1.0);
      const double cos_r = specular ? std::clamp(glm::dot(mirror, to), -1.0, 1.0) : 0.0;
      // T_sp: the paper's App. A form d̄ / |C_i − R_i| (in units, the paper's unit space),
      // or Sun's physical β·D_sp; clamped because the paper form diverges (docs/render.md).
      auto radiance = [&](double b) {
        const double T_sp = paper_tsp ? paper_T_sp : std::clamp(b * D_sp, model_.t_sp_min, model_.t_sp_max);
        // Eq. 9 with I0 = cone profile × V(C_i) (no distance falloff: Eq. 9 has its own 1/D_sp²).
        double Lp = 0.0;
        if (diffuse && paper_tsp) {
          if (!row) row = sun_->surface_row(T_sp);
          Lp = row->radiance(1.0, model_.k_d, b, D_sp, cos_s).total();
        } else if (diffuse) {
          Lp = surface_lp(model_.k_d, b, T_sp, D_sp, cos_s);
        }
        if (specular)  // Eq. 8's second line, which the paper dropped
          Lp += sun_->specular_radiance(1.0, model_.k_s, model_.phong_n, b, T_sp, D_sp, cos_r).total();
        return Lp;
      };
      if (grey) {
        const double Lp = radiance(beta.x);
        if (std::isfinite(Lp)) is += l.model->power() * (prof * vis * Lp);
      } else {
        dvec3 Lp(radiance(beta.x), radiance(beta.y), radiance(beta.z));
        for (int c = 0; c < 3; ++c)
          if (!std::isfinite(Lp[c])) Lp[c] = 0;
        is += l.model->power() * (prof * vis) * Lp;
      }
    }
  }
  // Radiometric units: the neighbours' light is scattered toward the eye by the local dust,
  // σ_s(d̄)/(4π), as I_o is.
  if (radiometric_) is *= sigma_ref_ * (dbar / model_.io_reference);
  is *= model_.is_gain * w / double(n);
}

void PaperIntegrator::cached_light(State& st, const glm::ivec3& v, int e, float* out) const {
  const glm::ivec3 key(v.x >> 3, v.y >> 3, v.z >> 3);
  State::CacheSlot& slot = st.cache_slots[(uint32_t(key.x) ^ (uint32_t(key.y) << 1) ^ (uint32_t(key.z) << 2)) & 7u];
  if (!slot.block || slot.key != key) {
    slot.key = key;
    slot.block = light_cache_->block(key);
  }
  auto* block = static_cast<LightCache::Block*>(slot.block);
  const int i = ((v.x & 7) << 6) | ((v.y & 7) << 3) | (v.z & 7);
  std::atomic<uint8_t>& state = block->state[i][e - 1];
  float* value = block->value[i][e - 1];
  if (state.load(std::memory_order_acquire) == 2) {
    out[0] = value[0];
    out[1] = value[1];
    out[2] = value[2];
    return;
  }
  // Counted only by the thread that stores the entry, so the counters do not depend on the
  // schedule.
  const MarchStats saved = st.stats;
  const dvec3 x = st.sampler->voxel_centre(v);
  dvec3 io, is;
  gather(st, x, light_cache_->node_dbar[e], io, is, dvec3(0), kDiffuse);
  for (int c = 0; c < 3; ++c) out[c] = float(is[c]);
  uint8_t expected = 0;
  if (state.compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
    for (int c = 0; c < 3; ++c) value[c] = out[c];
    state.store(2, std::memory_order_release);
    ++st.stats.cached_voxels;
  } else {
    st.stats = saved;
  }
}

void PaperIntegrator::shade(State& st, const dvec3& R, float dbar, dvec3& io, dvec3& is, const dvec3& ray_dir) const {
  if (!light_cache_) return sample(st, R, dbar, io, is, ray_dir);
  // I_o (one shadow lookup) and the view-dependent specular I_s at R itself, as without
  // the cache: caching I_o would cost 8 entries per sample for a term this cheap.
  double w = 0;
  gather(st, R, dbar, io, is, ray_dir, kIo | kIoWeight | kSpecular, &w);
  // The diffuse I_s: R's own voxel (whose directions the exact term uses), linear in Eq. 1's
  // weight w(d̄) between the two d̄ nodes around R's d̄.
  if (!(w > 0) || !(model_.is_gain > 0)) return;
  const glm::ivec3 v = st.sampler->voxel(R);
  const std::vector<double>& nw = light_cache_->node_w;
  // The interval [node j, node j + 1] holding w (nodes ascending in w).
  const int j = std::clamp(int(std::upper_bound(nw.begin() + 1, nw.end(), w) - nw.begin()) - 1, 0,
                           LightCache::kNodes - 1);
  const double span = nw[j + 1] - nw[j];
  const double t = span > 0 ? std::clamp((w - nw[j]) / span, 0.0, 1.0) : 1.0;
  float e[3];
  dvec3 lo(0);
  if (j > 0) {
    cached_light(st, v, j, e);
    lo = dvec3(e[0], e[1], e[2]);
  }
  cached_light(st, v, j + 1, e);
  is += lo + t * (dvec3(e[0], e[1], e[2]) - lo);
}

void PaperIntegrator::march(State& st, const dvec3& o, const dvec3& d, double t_end, double jitter,
                       RayResult& out) const {
  out = RayResult{};
  // The lights' reach along the ray: the hull of each light's (dilated) interval.
  double lit0 = 0, lit1 = t_end;
  {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& l : lights_) {
      double a = 0, b = t_end;
      if (l.model->clip(o, d, reach_, a, b)) {
        lo = std::min(lo, a);
        hi = std::max(hi, b);
      }
    }
    if (!(hi > lo)) return;
    lit0 = std::max(0.0, lo);
    lit1 = std::min(t_end, hi);
    if (!(lit1 > lit0)) return;
  }
  st.sampler->spans(o, d, lit0, lit1, st.spans);
  const bool trilinear = render_.filter == DensityFilter::kTrilinear;
  // Model only what the scene requires: where every light is shadowed within the neighbour
  // reach, neither I_o nor any I_s can be non-zero, so the step is skipped before its density
  // lookup (exactly: same image; docs/render.md "Shadow modes"). No light: nothing to test.
  const bool skip_dark = render_.skip_dark && !lights_.empty();
  auto dark = [&](const dvec3& R) {
    for (const auto& l : lights_)
      if (!l.visibility->dark_within(R, reach_)) return false;
    return true;
  };
  // Runs of kDarkRun lattice points are first tested as one segment (dark_along): a dark
  // run is skipped whole, so unlit space costs a test per run, not per step.
  constexpr double kDarkRun = 16;  // measured: 8 and 24 save less of the dark steps' cost
  auto dark_run = [&](const dvec3& A, const dvec3& B) {
    for (const auto& l : lights_)
      if (!l.visibility->dark_along(A, B, reach_)) return false;
    return true;
  };
  const double inv = 1.0 / step_;
  for (const Span& s : st.spans) {
    // Lattice points t_k = (k + jitter)·Δ inside [t0, t1).
    const double k0 = std::ceil(s.t0 * inv - jitter), k1 = std::ceil(s.t1 * inv - jitter);
    double run_end = -1;  // the lattice points before this one are in a run that was tested
    for (double k = std::max(0.0, k0); k < k1; k += 1.0) {
      const double t = (k + jitter) * step_;
      const dvec3 R = o + t * d;
      if (skip_dark && k >= run_end) {
        run_end = std::min(k + kDarkRun, k1);
        if (run_end - k >= 2 && dark_run(R, o + ((run_end - 1 + jitter) * step_) * d)) {
          k = run_end - 1;
          continue;
        }
      }
      if (skip_dark && dark(R)) continue;
      bool active = false;
      float dbar = st.sampler->density(R, trilinear, active);
      if (!active) continue;
      // A soft boundary (domain.falloff, docs/model.md "Edges only where the dust ends"): the
      // bake stored d̄·p, p the ramp to the domain's surface. The paper's model reads the dust
      // as it is inside (d̄ = stored / p) and weights the whole sample, I_o and I_s, by p: the
      // dust thins out toward the faces instead of turning into sparse dust, which the
      // paper's T_sp makes brighter.
      double weight = step_;
      if (has_boundary_) {
        const double p = st.sampler->presence(R);
        if (!(p > 0)) continue;
        dbar = float(std::min(1.0, double(dbar) / p));
        weight *= p;
      }
      ++out.steps;  // the samples evaluated: active and not provably dark
      dvec3 io, is;
      shade(st, R, dbar, io, is, d);
      out.io += io * weight;  // Eq. 1 × Δ: a Riemann sum that converges as Δ → 0
      out.is += is * weight;
    }
  }
  st.stats.steps += out.steps;
}

}  // namespace shaft
