// Integrator internals shared by the paper's model (integrator.cpp) and the physical model
// (physical.cpp). Not installed; include only from those two files.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include <tbb/concurrent_unordered_map.h>

#include "shaft/core/hash.h"
#include "shaft/render/integrator.h"
#include "shaft/render/light_volume.h"
#include "shaft/sun05/sun05.h"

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

struct Integrator::Impl {
  /// render.light_cache "voxels" (paper's model): null when off.
  std::unique_ptr<LightCache> light_cache;
  // Built only when the I_s term is on (table mode builds its tables on first use).
  std::optional<sun05::Evaluator> sun;
  // Physical model, transmittance "volume": one light volume per light (null: no medium shadow work).
  std::vector<std::unique_ptr<LightVolume>> light_volumes;
  dvec3 sigma_s{0}, sigma_t{0};     // per unit d̄, per channel
  bool grey = true;                 // equal channels: one exp serves all three (bit-identical)
  // The light volumes hold τ for sigma_ref = the largest channel of σ_t; channel c is
  // τ · tau_ratio[c] (exactly τ for a grey medium).
  double sigma_ref = 0;
  dvec3 tau_ratio{1};
  double max_tau = 0;               // −ln(min_transmittance): rays and shadow rays stop beyond it
  // The paper's model: where the neighbour segment R → C needs an occlusion test (null: nowhere).
  std::unique_ptr<OccluderGrid> walls;

  /// `specular`: the Phong exponents whose G_n tables are built up front (lock-free lookups).
  Impl(bool needed, Sun05Mode mode, const std::vector<double>& specular = {}) {
    if (!needed) return;
    if (mode == Sun05Mode::kFine) {
      // 2× the nodes per axis of the default surface table: G0 error ~5e-5 (docs/sun05.md).
      sun05::TableResolution res;
      res.surface_t = 1024;
      res.surface_angle = 513;
      sun.emplace(res, specular);
    } else {
      sun.emplace(mode == Sun05Mode::kExact ? sun05::Mode::exact : sun05::Mode::table, specular);
    }
  }
  double Lp(double k_d, double beta, double T_sp, double D_sp, double cos_s) const {
    return sun->surface_radiance(1.0, k_d, beta, T_sp, D_sp, cos_s).total();
  }
};

/// Sets up the physical model's coefficients and light volumes (physical.cpp).
void build_physical(Integrator::Impl& impl, const ModelParams& model, const RenderParams& render,
                    const Medium& medium, const std::vector<LitLight>& lights, Progress* progress);

}  // namespace shaft
