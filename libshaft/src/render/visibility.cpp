#include "shaft/render/visibility.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shaft/core/math.h"

namespace shaft {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

class NoShadow final : public Visibility {
 public:
  double visible(const dvec3&, uint64_t&) const override { return 1.0; }
  bool trivial() const override { return true; }
  std::string describe() const override { return "none (no shadow casters)"; }
};

class ExactShadow final : public Visibility {
 public:
  ExactShadow(const Geometry& g, const LightModel& l, double eps) : geometry_(g), light_(l), eps_(eps) {}
  double visible(const dvec3& p, uint64_t& queries) const override {
    double dist = 0;
    const dvec3 d = light_.to_light(p, dist);
    ++queries;
    const double tmax = std::isfinite(dist) ? dist * (1 - 1e-6) - eps_ : kInf;
    if (!(tmax > eps_)) return 1.0;
    return geometry_.occluded(p, d, eps_, tmax) ? 0.0 : 1.0;
  }
  std::string describe() const override { return "exact (one Embree occlusion query per lookup)"; }

 private:
  const Geometry& geometry_;
  const LightModel& light_;
  double eps_;
};

// One square depth image: texel (i, j) holds the distance to the first caster along the
// texel's central ray; depth_of/project map a point to texel coordinates and its depth.
struct DepthImage {
  int n = 0;
  std::vector<float> depth;

  // Comparison at integer texel (clamped to the image): 1 = lit.
  double lit(int i, int j, double d, double bias) const {
    i = std::clamp(i, 0, n - 1);
    j = std::clamp(j, 0, n - 1);
    return d - bias <= double(depth[size_t(j) * n + i]) ? 1.0 : 0.0;
  }
  // PCF: a (2r+1)-texel box filter convolved with the bilinear tent, i.e. separable
  // weights over 2r+2 texels per axis ((1 − w), 1, …, 1, w), normalised by (2r+1)².
  // Where the min/max of the taps (build_tap_bounds) prove every tap lit or every tap dark,
  // no tap is read; the lit case sums the same weights in the same order (bit-identical).
  double pcf(double s, double t, double d, double bias, int r) const {
    // The presets' radii get loops of a fixed trip count (unrolled); the sums are the same.
    switch (r) {
      case 0: return pcf_r<0>(s, t, d, bias);
      case 1: return pcf_r<1>(s, t, d, bias);
      case 2: return pcf_r<2>(s, t, d, bias);
      default: break;
    }
    const double fs = s - 0.5, ft = t - 0.5;  // texel centres at integer + ½
    const int i0 = int(std::floor(fs)) - r, j0 = int(std::floor(ft)) - r;
    const double wx = fs - std::floor(fs), wy = ft - std::floor(ft);
    const int m = 2 * r + 2;
    bool all_lit = false;
    if (r == tap_r && i0 + r >= -1 && i0 + r < n && j0 + r >= -1 && j0 + r < n) {
      const size_t k = size_t(j0 + r + 1) * (n + 1) + size_t(i0 + r + 1);
      const double dd = d - bias;
      if (dd > double(tap_bounds[2 * k + 1])) return 0.0;  // every tap dark
      all_lit = dd <= double(tap_bounds[2 * k]);
    }
    if (all_lit) {  // every row sums the same weights: one row, then the rows, in the loop's order
      double row = 0, sum = 0;
      for (int a = 0; a < m; ++a) row += a == 0 ? 1 - wx : a == m - 1 ? wx : 1.0;
      for (int b = 0; b < m; ++b) sum += (b == 0 ? 1 - wy : b == m - 1 ? wy : 1.0) * row;
      return sum / double((2 * r + 1) * (2 * r + 1));
    }
    double sum = 0;
    for (int b = 0; b < m; ++b) {
      const double wyb = b == 0 ? 1 - wy : b == m - 1 ? wy : 1.0;
      double row = 0;
      for (int a = 0; a < m; ++a) {
        const double wxa = a == 0 ? 1 - wx : a == m - 1 ? wx : 1.0;
        row += wxa * lit(i0 + a, j0 + b, d, bias);
      }
      sum += wyb * row;
    }
    return sum / double((2 * r + 1) * (2 * r + 1));
  }

  // pcf() for a radius known at compile time: the same weights summed in the same order
  // (bit-identical), and away from the image's edge the taps read straight from the rows.
  template <int R>
  double pcf_r(double s, double t, double d, double bias) const {
    constexpr int m = 2 * R + 2;
    const double fs = s - 0.5, ft = t - 0.5;
    const double ffs = std::floor(fs), fft = std::floor(ft);
    const int i0 = int(ffs) - R, j0 = int(fft) - R;
    const double wx = fs - ffs, wy = ft - fft;
    const double dd = d - bias;
    double wxa[m], wyb[m];
    for (int a = 0; a < m; ++a) {
      wxa[a] = a == 0 ? 1 - wx : a == m - 1 ? wx : 1.0;
      wyb[a] = a == 0 ? 1 - wy : a == m - 1 ? wy : 1.0;
    }
    constexpr double norm = double((2 * R + 1) * (2 * R + 1));
    if (R == tap_r && i0 + R >= -1 && i0 + R < n && j0 + R >= -1 && j0 + R < n) {
      const size_t k = size_t(j0 + R + 1) * (n + 1) + size_t(i0 + R + 1);
      if (dd > double(tap_bounds[2 * k + 1])) return 0.0;  // every tap dark
      if (dd <= double(tap_bounds[2 * k])) {                // every tap lit
        double row = 0, sum = 0;
        for (int a = 0; a < m; ++a) row += wxa[a];
        for (int b = 0; b < m; ++b) sum += wyb[b] * row;
        return sum / norm;
      }
    }
    double sum = 0;
    if (i0 >= 0 && j0 >= 0 && i0 + m <= n && j0 + m <= n) {
      const float* p = &depth[size_t(j0) * n + size_t(i0)];
      for (int b = 0; b < m; ++b, p += n) {
        double row = 0;
        for (int a = 0; a < m; ++a) row += wxa[a] * (dd <= double(p[a]) ? 1.0 : 0.0);
        sum += wyb[b] * row;
      }
      return sum / norm;
    }
    for (int b = 0; b < m; ++b) {
      double row = 0;
      for (int a = 0; a < m; ++a) row += wxa[a] * lit(i0 + a, j0 + b, d, bias);
      sum += wyb[b] * row;
    }
    return sum / norm;
  }

  // Starts loading what pcf(s, t, …) reads first: the anchor's tap bounds.
  void prefetch(double s, double t) const {
    if (tap_r < 0) return;
    const int i = int(std::floor(s - 0.5)), j = int(std::floor(t - 0.5));
    if (i < -1 || i >= n || j < -1 || j >= n) return;
    __builtin_prefetch(&tap_bounds[2 * (size_t(j + 1) * (n + 1) + size_t(i + 1))]);
  }

  // Min and max depth over the (2r+2)² PCF taps of every anchor texel (floor(s − ½),
  // floor(t − ½)) ∈ [−1, n−1]², with the taps' clamping to the image: separable, O(n² r).
  int tap_r = -1;
  std::vector<float> tap_bounds;  // min, max interleaved (one cache line per lookup)
  void build_tap_bounds(int r) {
    const int m = 2 * r + 2, na = n + 1;
    std::vector<float> row_min(size_t(n) * na), row_max(size_t(n) * na);
    auto clampi = [&](int i) { return std::clamp(i, 0, n - 1); };
    tbb::parallel_for(0, n, [&](int j) {
      for (int a = -1; a < n; ++a) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (int q = 0; q < m; ++q) {
          const float v = depth[size_t(j) * n + size_t(clampi(a - r + q))];
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
        row_min[size_t(j) * na + size_t(a + 1)] = lo;
        row_max[size_t(j) * na + size_t(a + 1)] = hi;
      }
    });
    tap_bounds.assign(2 * size_t(na) * na, 0.f);
    tbb::parallel_for(-1, n, [&](int b) {
      for (int a = 0; a < na; ++a) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (int q = 0; q < m; ++q) {
          const size_t k = size_t(clampi(b - r + q)) * na + size_t(a);
          lo = std::min(lo, row_min[k]);
          hi = std::max(hi, row_max[k]);
        }
        tap_bounds[2 * (size_t(b + 1) * na + size_t(a))] = lo;
        tap_bounds[2 * (size_t(b + 1) * na + size_t(a)) + 1] = hi;
      }
    });
    tap_r = r;
  }

  // Max filter of the depth over (2R+1)² texels (van Herk / Gil–Werman, separable, O(n²)).
  std::vector<float> max_filtered(int R) const {
    std::vector<float> a = depth, out(depth.size());
    auto pass = [&](std::vector<float>& src, std::vector<float>& dst, bool rows) {
      std::vector<float> line(n), g(n), h(n);
      const int w = 2 * R + 1;
      for (int k = 0; k < n; ++k) {
        for (int i = 0; i < n; ++i) line[i] = rows ? src[size_t(k) * n + i] : src[size_t(i) * n + k];
        for (int i = 0; i < n; ++i) g[i] = (i % w == 0) ? line[i] : std::max(g[i - 1], line[i]);
        for (int i = n - 1; i >= 0; --i) h[i] = (i % w == w - 1 || i == n - 1) ? line[i] : std::max(h[i + 1], line[i]);
        for (int i = 0; i < n; ++i) {
          const int lo = std::max(0, i - R), hi = std::min(n - 1, i + R);
          // [lo, hi] spans at most two blocks: the suffix max of the first, the prefix max of the second.
          const float v = (lo / w == hi / w) ? *std::max_element(line.begin() + lo, line.begin() + hi + 1)
                                             : std::max(h[lo], g[hi]);
          (rows ? dst[size_t(k) * n + i] : dst[size_t(i) * n + k]) = v;
        }
      }
    };
    pass(a, out, true);
    pass(out, a, false);
    return a;
  }

  // Max pyramid of the depth (level k: max over 2^k × 2^k texels), for dark_within().
  // Perspective maps use it: their footprint in texels varies with the distance. Level 0
  // is `depth` itself (not a copy); `levels` holds levels 1 and up.
  std::vector<std::vector<float>> levels;
  std::vector<int> sizes;
  const std::vector<float>& level(size_t k) const { return k == 0 ? depth : levels[k - 1]; }
  void build_pyramid() {
    levels.clear();
    sizes = {n};
    while (sizes.back() > 1) {
      const int m = sizes.back(), h = (m + 1) / 2;
      const auto& src = level(sizes.size() - 1);
      std::vector<float> dst(size_t(h) * h);
      for (int j = 0; j < h; ++j)
        for (int i = 0; i < h; ++i) {
          float v = 0;
          for (int b = 0; b < 2; ++b)
            for (int a = 0; a < 2; ++a) {
              const int x = std::min(2 * i + a, m - 1), y = std::min(2 * j + b, m - 1);
              v = std::max(v, src[size_t(y) * m + x]);
            }
          dst[size_t(j) * h + i] = v;
        }
      levels.push_back(std::move(dst));
      sizes.push_back(h);
    }
  }
  // Max depth over texels [i0, i1] × [j0, j1]; +inf when the rectangle leaves the image.
  double max_over(int i0, int i1, int j0, int j1) const {
    if (sizes.empty() || i0 < 0 || j0 < 0 || i1 >= n || j1 >= n) return std::numeric_limits<double>::infinity();
    int k = 0;
    // The finest level at which the rectangle spans at most 4 × 4 texels: the covered area
    // is then at most twice the rectangle's extent per axis.
    while ((i1 >> k) - (i0 >> k) > 3 || (j1 >> k) - (j0 >> k) > 3) ++k;
    const int m = sizes[size_t(k)];
    const std::vector<float>& lv = level(size_t(k));
    double v = 0;
    for (int j = j0 >> k; j <= (j1 >> k); ++j)
      for (int i = i0 >> k; i <= (i1 >> k); ++i) v = std::max(v, double(lv[size_t(j) * m + i]));
    return v;
  }
};

// Perspective faces around a point or spot light (one face for a spot, six for a cube).
class PerspectiveShadowMap final : public Visibility {
 public:
  struct Face {
    dvec3 f, r, u;
    DepthImage image;
  };

  PerspectiveShadowMap(const Geometry& g, const LightModel& l, const VisibilityOptions& o, Progress& progress)
      : exact_(g, l, o.epsilon), light_(l), pcf_(o.pcf), eps_(o.epsilon) {
    const dvec3 origin = l.light().position;
    if (l.light().type == LightType::kSpot && l.light().cone_angle_deg <= 60.0) {
      tan_half_ = std::tan(std::min(89.0, l.light().cone_angle_deg * 1.05) * kDegree);
      const dvec3 f = l.light().direction;
      const dvec3 r = perpendicular(f);
      faces_.push_back({f, r, glm::cross(f, r), {}});
    } else {
      tan_half_ = 1.0;  // 90° faces of a cube map
      const dvec3 axes[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
      for (const auto& f : axes) {
        const dvec3 r = perpendicular(f);
        faces_.push_back({f, r, glm::cross(f, r), {}});
      }
    }
    const int n = o.map_size;
    progress.begin("shadow map", uint64_t(faces_.size()) * n);
    for (auto& face : faces_) {
      face.image.n = n;
      face.image.depth.assign(size_t(n) * n, 0.f);
      tbb::parallel_for(tbb::blocked_range<int>(0, n), [&](const tbb::blocked_range<int>& rows) {
        for (int j = rows.begin(); j < rows.end(); ++j) {
          progress.check_cancel();
          for (int i = 0; i < n; ++i) {
            const double x = ((i + 0.5) / n * 2 - 1) * tan_half_, y = ((j + 0.5) / n * 2 - 1) * tan_half_;
            const dvec3 d = glm::normalize(face.f + x * face.r + y * face.u);
            const double t = g.first_caster(origin, d, eps_, kInf);
            face.image.depth[size_t(j) * n + i] = std::isfinite(t) ? float(t) : std::numeric_limits<float>::max();
          }
          progress.advance(1);
        }
      });
    }
    progress.end();
    texel_angle_ = 2 * tan_half_ / n;
    for (auto& face : faces_) face.image.build_tap_bounds(pcf_);
    reach_ = o.reach;
    if (reach_ > 0 && o.dark_tests)
      for (auto& face : faces_) face.image.build_pyramid();
  }

  double visible(const dvec3& p, uint64_t& queries) const override {
    const dvec3 v = p - light_.light().position;
    const double dist = glm::length(v);
    if (!(dist > eps_)) return 1.0;
    // The face whose forward axis is closest to v (for a single spot face: that face).
    const Face* face = &faces_[0];
    double best = glm::dot(v, face->f);
    for (size_t k = 1; k < faces_.size(); ++k) {
      const double z = glm::dot(v, faces_[k].f);
      if (z > best) {
        best = z;
        face = &faces_[k];
      }
    }
    if (!(best > 0)) return exact_.visible(p, queries);
    const double x = glm::dot(v, face->r) / best / tan_half_, y = glm::dot(v, face->u) / best / tan_half_;
    if (std::fabs(x) > 1 || std::fabs(y) > 1) return exact_.visible(p, queries);
    const int n = face->image.n;
    // Bias: about two texel footprints at this distance (stretched off-axis), so that a
    // caster never shadows itself and the depth discretisation does not speckle.
    const double stretch = 1 + x * x + y * y;
    const double bias = 2.0 * dist * texel_angle_ * stretch + eps_;
    return face->image.pcf((x + 1) * 0.5 * n, (y + 1) * 0.5 * n, dist, bias, pcf_);
  }

  bool dark_within(const dvec3& p, double radius) const override {
    if (!(radius <= reach_) || !(reach_ > 0)) return false;
    const dvec3 v = p - light_.light().position;
    const double dist = glm::length(v);
    const Face* face = &faces_[0];
    double z = glm::dot(v, face->f);
    for (size_t k = 1; k < faces_.size(); ++k) {
      const double zk = glm::dot(v, faces_[k].f);
      if (zk > z) {
        z = zk;
        face = &faces_[k];
      }
    }
    if (!(z - radius > 0)) return false;
    const int n = face->image.n;
    const double x = glm::dot(v, face->r) / z / tan_half_, y = glm::dot(v, face->u) / z / tan_half_;
    // Footprint of the ball on the face: |ΔX| ≤ 2ρ/(z − ρ) in tangent units, i.e. rq texels;
    // plus the PCF taps and one texel of rounding.
    const double rq = radius * n / ((z - radius) * tan_half_) + pcf_ + 2;
    const double s = (x + 1) * 0.5 * n, t = (y + 1) * 0.5 * n;
    if (rq > n) return false;
    // A ball that reaches past the face (x or y beyond ±1) may be seen on another face:
    // max_over() then returns +inf, never "dark".
    const double m = face->image.max_over(int(std::floor(s - rq)), int(std::floor(s + rq)), int(std::floor(t - rq)),
                                          int(std::floor(t + rq)));
    const double bias_max = 2.0 * (dist + radius) * texel_angle_ * 3.0 + eps_;
    return dist - radius - bias_max > m;
  }

  // The segment's points project inside the bounding box of its ends' projections (z > 0
  // along it: z is linear), their footprints are at most that of the nearest end (rq falls
  // with z), and their distance to the light is at least the segment's: the rectangle's
  // max-pyramid reading proves every dark_within() along it (a coarser level only reads more).
  bool dark_along(const dvec3& a, const dvec3& b, double radius) const override {
    if (!(radius <= reach_) || !(reach_ > 0)) return false;
    const dvec3 L = light_.light().position, va = a - L, vb = b - L;
    const Face* face = &faces_[0];
    double za = glm::dot(va, face->f);
    for (size_t k = 1; k < faces_.size(); ++k) {
      const double zk = glm::dot(va, faces_[k].f);
      if (zk > za) {
        za = zk;
        face = &faces_[k];
      }
    }
    const double zb = glm::dot(vb, face->f), zmin = std::min(za, zb);
    if (!(zmin - radius > 0)) return false;
    const int n = face->image.n;
    const double rq = radius * n / ((zmin - radius) * tan_half_) + pcf_ + 2;
    if (rq > n) return false;
    auto st = [&](const dvec3& v, double z, double& s, double& t) {
      s = (glm::dot(v, face->r) / z / tan_half_ + 1) * 0.5 * n;
      t = (glm::dot(v, face->u) / z / tan_half_ + 1) * 0.5 * n;
    };
    double sa, ta, sb, tb;
    st(va, za, sa, ta);
    st(vb, zb, sb, tb);
    const double m = face->image.max_over(int(std::floor(std::min(sa, sb) - rq)), int(std::floor(std::max(sa, sb) + rq)),
                                          int(std::floor(std::min(ta, tb) - rq)), int(std::floor(std::max(ta, tb) + rq)));
    // Distance of the light to the segment (nearest point) and to its farther end.
    const dvec3 ab = b - a;
    const double len2 = glm::dot(ab, ab);
    const double u = len2 > 0 ? std::clamp(-glm::dot(va, ab) / len2, 0.0, 1.0) : 0.0;
    const double dmin = glm::length(va + u * ab), dmax = std::max(glm::length(va), glm::length(vb));
    const double bias_max = 2.0 * (dmax + radius) * texel_angle_ * 3.0 + eps_;
    return dmin - radius - bias_max - 1e-9 * (dmax + radius) > m;
  }

  std::string describe() const override {
    return "shadow map " + std::to_string(faces_[0].image.n) + "² × " + std::to_string(faces_.size()) +
           (faces_.size() == 1 ? " perspective face" : " cube faces") + ", PCF radius " + std::to_string(pcf_);
  }

 private:
  ExactShadow exact_;
  const LightModel& light_;
  std::vector<Face> faces_;
  double tan_half_ = 1, texel_angle_ = 0, reach_ = 0;
  int pcf_;
  double eps_;
};

// The rectangles (light-plane coordinates along r and u) an orthographic map must cover: the
// active clusters, as the probe finds them. Rays along f through a lattice of spacing h over
// the region's rectangle ask the probe whether they cross an active voxel: a lattice point
// that answers yes is the projection of a point of an active voxel (one that crosses only an
// active leaf, e.g. of an isolated voxel the lattice steps over, stands for the leaf). Those
// points, dilated by M = h + (voxel + reach)·|axis|₁ per light-plane axis (the lattice's
// gaps; how far a voxel, and the reach's box around it, extend in projection; a leaf's hit
// by 9 voxels more; D cells), form 8-connected components: the clusters. A cluster's
// rectangle is its points' bounding box grown by M, clipped to the region's own
// rectangle (the projection of the bounds dilated by the reach): a volume whose active
// voxels fill its bounds gets exactly the region's rectangle. Overlapping rectangles merge.
// Empty when there is no probe.
struct Rect {
  double x0, x1, y0, y1;
};
bool overlap(const Rect& A, const Rect& B) { return A.x0 <= B.x1 && B.x0 <= A.x1 && A.y0 <= B.y1 && B.y0 <= A.y1; }

std::vector<Rect> active_rects(const VisibilityOptions& o, const dvec3& f, const dvec3& r, const dvec3& u,
                               const Rect& region, double z0, double z1) {
  if (!o.probe || !(o.voxel_size > 0)) return {};
  const double vs = o.voxel_size;
  // h = 2 voxels, coarser only past 1024 lattice rays per axis (then an isolated voxel may be
  // missed: its lookups fall outside every tile and use exact queries, never a wrong map).
  const double h = std::max(2 * vs, std::max(region.x1 - region.x0, region.y1 - region.y0) / 1024);
  auto l1 = [](const dvec3& v) { return std::fabs(v.x) + std::fabs(v.y) + std::fabs(v.z); };
  const double Mx = h + (vs + o.dilate) * l1(r), My = h + (vs + o.dilate) * l1(u);
  // A ray through an active leaf that samples none of its active voxels (an isolated voxel
  // between the lattice's rays) stands for the whole leaf: 8 voxels, dilated by one.
  const double Lx = Mx + 9 * vs * l1(r), Ly = My + 9 * vs * l1(u);
  const int D = int(std::ceil(std::max(Lx, Ly) / h));
  const int nx = int(std::ceil((region.x1 - region.x0) / h)) + 1, ny = int(std::ceil((region.y1 - region.y0) / h)) + 1;
  const int W = nx + 2 * D, H = ny + 2 * D;
  std::vector<uint8_t> hit(size_t(W) * H, 0);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const dvec3 org = (region.x0 + i * h) * r + (region.y0 + j * h) * u + z0 * f;
      bool voxel = false;
      if (o.probe(org, f, z1 - z0, voxel)) hit[size_t(j + D) * W + size_t(i + D)] = voxel ? 2 : 1;
    }
  // Dilate by D cells (separable max), then label 8-connected components by flood fill.
  std::vector<uint8_t> a(hit.size(), 0), b(hit.size(), 0);
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i)
      for (int k = std::max(0, i - D); k <= std::min(W - 1, i + D) && !a[size_t(j) * W + i]; ++k)
        a[size_t(j) * W + i] = hit[size_t(j) * W + k];
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i)
      for (int k = std::max(0, j - D); k <= std::min(H - 1, j + D) && !b[size_t(j) * W + i]; ++k)
        b[size_t(j) * W + i] = a[size_t(k) * W + i];
  std::vector<Rect> rects;
  std::vector<int> stack;
  for (int start = 0; start < W * H; ++start) {
    if (!b[size_t(start)]) continue;
    int i0 = W, i1 = -1, j0 = H, j1 = -1, l0 = W, l1c = -1, k0 = H, k1 = -1;
    b[size_t(start)] = 0;
    stack = {start};
    while (!stack.empty()) {
      const int c = stack.back();
      stack.pop_back();
      const int ci = c % W, cj = c / W;
      if (hit[size_t(c)] == 2) i0 = std::min(i0, ci), i1 = std::max(i1, ci), j0 = std::min(j0, cj), j1 = std::max(j1, cj);
      if (hit[size_t(c)] == 1) l0 = std::min(l0, ci), l1c = std::max(l1c, ci), k0 = std::min(k0, cj), k1 = std::max(k1, cj);
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int ni = ci + di, nj = cj + dj;
          if (ni < 0 || nj < 0 || ni >= W || nj >= H || !b[size_t(nj) * W + ni]) continue;
          b[size_t(nj) * W + ni] = 0;
          stack.push_back(nj * W + ni);
        }
    }
    // Cell (i, j) is the lattice point region.x0 + (i − D)·h, region.y0 + (j − D)·h. A
    // cluster with sampled active voxels is fitted to them (its leaves' padding is empty);
    // one of leaf hits alone, to the leaves.
    if (i1 < 0) {
      rects.push_back({std::max(region.x0, region.x0 + (l0 - D) * h - Lx), std::min(region.x1, region.x0 + (l1c - D) * h + Lx),
                       std::max(region.y0, region.y0 + (k0 - D) * h - Ly), std::min(region.y1, region.y0 + (k1 - D) * h + Ly)});
      continue;
    }
    rects.push_back({std::max(region.x0, region.x0 + (i0 - D) * h - Mx), std::min(region.x1, region.x0 + (i1 - D) * h + Mx),
                     std::max(region.y0, region.y0 + (j0 - D) * h - My), std::min(region.y1, region.y0 + (j1 - D) * h + My)});
  }
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t p = 0; p < rects.size() && !merged; ++p)
      for (size_t q = p + 1; q < rects.size() && !merged; ++q)
        if (overlap(rects[p], rects[q])) {
          Rect& A = rects[p];
          const Rect& B = rects[q];
          A = {std::min(A.x0, B.x0), std::max(A.x1, B.x1), std::min(A.y0, B.y0), std::max(A.y1, B.y1)};
          rects.erase(rects.begin() + std::ptrdiff_t(q));
          merged = true;
        }
  }
  return rects;
}

}  // namespace

struct FitMemo {
  std::mutex mutex;
  std::map<std::string, std::vector<Rect>> rects;
};

std::shared_ptr<FitMemo> make_fit_memo() { return std::make_shared<FitMemo>(); }

namespace {

// The light frame of a directional light's map: axes, the region's rectangle on the light
// plane ([x0, x1] × [y0, y1]), its depth range (z0 also covers the casters) and the active
// clusters' rectangles.
struct OrthoFrame {
  dvec3 f, r, u;
  double x0 = kInf, x1 = -kInf, y0 = kInf, y1 = -kInf, z0 = kInf, z1 = -kInf;
  std::vector<Rect> rects;
};
OrthoFrame ortho_frame(const Geometry& g, const LightModel& l, const VisibilityOptions& o) {
  OrthoFrame fr;
  fr.f = l.light().direction;
  fr.r = perpendicular(fr.f);
  fr.u = glm::cross(fr.f, fr.r);
  auto corners = [](const dvec3& a, const dvec3& b, auto fn) {
    for (int i = 0; i < 8; ++i) fn(dvec3((i & 1) ? b.x : a.x, (i & 2) ? b.y : a.y, (i & 4) ? b.z : a.z));
  };
  corners(o.region_min, o.region_max, [&](const dvec3& c) {
    fr.x0 = std::min(fr.x0, glm::dot(c, fr.r));
    fr.x1 = std::max(fr.x1, glm::dot(c, fr.r));
    fr.y0 = std::min(fr.y0, glm::dot(c, fr.u));
    fr.y1 = std::max(fr.y1, glm::dot(c, fr.u));
    fr.z0 = std::min(fr.z0, glm::dot(c, fr.f));
    fr.z1 = std::max(fr.z1, glm::dot(c, fr.f));
  });
  if (o.fit_memo) {
    // The rectangles depend on the frame and the probe's medium only: the same light frame
    // asks for the same ones (bit-identical), found once.
    std::string key;
    char buf[32];
    for (double v : {fr.f.x, fr.f.y, fr.f.z, fr.r.x, fr.r.y, fr.r.z, fr.x0, fr.x1, fr.y0, fr.y1, fr.z0, fr.z1}) {
      std::snprintf(buf, sizeof buf, "%.17g,", v);
      key += buf;
    }
    std::lock_guard<std::mutex> lock(o.fit_memo->mutex);
    auto it = o.fit_memo->rects.find(key);
    if (it == o.fit_memo->rects.end())
      it = o.fit_memo->rects.emplace(key, active_rects(o, fr.f, fr.r, fr.u, {fr.x0, fr.x1, fr.y0, fr.y1}, fr.z0, fr.z1)).first;
    fr.rects = it->second;
  } else {
    fr.rects = active_rects(o, fr.f, fr.r, fr.u, {fr.x0, fr.x1, fr.y0, fr.y1}, fr.z0, fr.z1);
  }
  corners(g.caster_min(), g.caster_max(), [&](const dvec3& c) { fr.z0 = std::min(fr.z0, glm::dot(c, fr.f)); });
  return fr;
}

// An orthographic map for a directional light: one square tile over the region (the volume
// bounds dilated by the reach), or, when the active voxels form clusters whose rectangles
// allow a texel at least 1.25× finer, one tile per cluster at that common texel (a far,
// isolated voxel then gets a small tile of its own instead of coarsening the whole map).
// A lookup outside every tile uses an exact query; dark tests there say "not dark".
class OrthoShadowMap final : public Visibility {
 public:
  OrthoShadowMap(const Geometry& g, const LightModel& l, const VisibilityOptions& o, Progress& progress)
      : exact_(g, l, o.epsilon), pcf_(o.pcf), eps_(o.epsilon) {
    const OrthoFrame fr = ortho_frame(g, l, o);
    f_ = fr.f;
    r_ = fr.r;
    u_ = fr.u;
    const double x0 = fr.x0, x1 = fr.x1, y0 = fr.y0, y1 = fr.y1, z0 = fr.z0;
    const int n = o.map_size;
    const double box_pad = 1e-3 * std::max(x1 - x0, y1 - y0);
    const double box_extent = std::max(x1 - x0, y1 - y0) + 2 * box_pad;
    z0_ = z0 - box_pad - eps_;
    const std::vector<Rect>& rects = fr.rects;
    double big = 0;
    for (const Rect& q : rects) big = std::max(big, std::max(q.x1 - q.x0, q.y1 - q.y0));
    const double pad = 1e-3 * big, texel = (big + 2 * pad) / n;
    reach_ = o.reach;
    const int dark_r = int(std::ceil(reach_ / texel)) + pcf_ + 2;
    std::vector<Tile> plan;
    double texels = 0;
    for (const Rect& q : rects) {
      // A tile of at least 4 dark radii a side (else it could prove nothing dark), centred.
      const double w = std::max(q.x1 - q.x0, q.y1 - q.y0) + 2 * pad;
      const int nt = std::min(n, std::max(int(std::ceil(w / texel)), 4 * dark_r + 4));
      const double cx = 0.5 * (q.x0 + q.x1), cy = 0.5 * (q.y0 + q.y1);
      plan.push_back({cx - 0.5 * nt * texel, cy - 0.5 * nt * texel, {}, {}, 0});
      plan.back().image.n = nt;
      texels += double(nt) * nt;
    }
    // The tiles pay when the texel is ≥ 1.25× finer than the box's, within the memory of six
    // full maps (estimate_frame_memory's cube) and a short tile list (lookups scan it).
    const bool tiled = !rects.empty() && texel * 1.25 <= box_extent / n && texels <= 6.0 * n * n && plan.size() <= 16;
    tiled_ = tiled;
    if (tiled) {
      texel_ = texel;
      tiles_ = std::move(plan);
    } else {
      texel_ = box_extent / n;
      tiles_.resize(1);
      tiles_[0].x0 = x0 - box_pad;
      tiles_[0].y0 = y0 - box_pad;
      tiles_[0].image.n = n;
    }
    uint64_t rows_total = 0;
    for (const Tile& t : tiles_) rows_total += uint64_t(t.image.n);
    progress.begin("shadow map", rows_total);
    for (Tile& tile : tiles_) {
      const int nt = tile.image.n;
      tile.image.depth.assign(size_t(nt) * nt, 0.f);
      // The box tile keeps the historical texel-centre formula (bit-identical maps).
      const double ext = tiled ? texel_ * nt : box_extent;
      tbb::parallel_for(tbb::blocked_range<int>(0, nt), [&](const tbb::blocked_range<int>& rows) {
        for (int j = rows.begin(); j < rows.end(); ++j) {
          progress.check_cancel();
          for (int i0 = 0; i0 < nt; i0 += 16) {  // packets of 16 texels along the row: the same hits
            const int m = std::min(16, nt - i0);
            dvec3 org[16];
            double t[16];
            for (int q = 0; q < m; ++q)
              org[q] = (tile.x0 + (i0 + q + 0.5) / nt * ext) * r_ + (tile.y0 + (j + 0.5) / nt * ext) * u_ + z0_ * f_;
            g.first_casters(org, m, f_, 0.0, kInf, t);
            for (int q = 0; q < m; ++q)
              tile.image.depth[size_t(j) * nt + i0 + q] = std::isfinite(t[q]) ? float(t[q]) : std::numeric_limits<float>::max();
          }
          progress.advance(1);
        }
      });
      tile.image.build_tap_bounds(pcf_);
      // A fixed footprint in texels: the exact max filter of that radius is the tightest test.
      tile.dark_radius = int(std::ceil(reach_ / texel_)) + pcf_ + 2;
      if (reach_ > 0 && o.dark_tests && tile.dark_radius < nt / 4) {
        tile.dark.n = nt;  // the filtered depth and its max pyramid, for dark_within() and dark_along()
        tile.dark.depth = tile.image.max_filtered(tile.dark_radius);
        tile.dark.build_pyramid();
      }
    }
    progress.end();
  }

  double visible(const dvec3& p, uint64_t& queries) const override {
    const double pr = glm::dot(p, r_), pu = glm::dot(p, u_);
    const double d = glm::dot(p, f_) - z0_;
    if (d >= 0)
      for (const Tile& tile : tiles_) {
        const double s = (pr - tile.x0) / texel_, t = (pu - tile.y0) / texel_;
        const int n = tile.image.n;
        if (s < 0 || t < 0 || s > n || t > n) continue;
        return tile.image.pcf(s, t, d, 2.0 * texel_ + eps_, pcf_);
      }
    return exact_.visible(p, queries);
  }

  void prefetch(const dvec3& p) const override {
    const double pr = glm::dot(p, r_), pu = glm::dot(p, u_);
    for (const Tile& tile : tiles_) {
      const double s = (pr - tile.x0) / texel_, t = (pu - tile.y0) / texel_;
      const int n = tile.image.n;
      if (s < 0 || t < 0 || s > n || t > n) continue;
      tile.image.prefetch(s, t);
      return;
    }
  }

  bool dark_within(const dvec3& p, double radius) const override {
    if (!(radius <= reach_) || !(reach_ > 0)) return false;
    const double pr = glm::dot(p, r_), pu = glm::dot(p, u_);
    const double d = glm::dot(p, f_) - z0_;
    if (d - radius < 0) return false;
    const double m = radius / texel_ + pcf_ + 2;
    for (const Tile& tile : tiles_) {
      const double s = (pr - tile.x0) / texel_, t = (pu - tile.y0) / texel_;
      const int n = tile.image.n;
      if (tile.dark.depth.empty() || s < m || t < m || s > n - m || t > n - m) continue;
      const double bias = 2.0 * texel_ + eps_;
      return d - radius - bias > double(tile.dark.depth[size_t(t) * n + size_t(s)]);
    }
    return false;
  }

  // Along a segment s, t and d are linear: its points' texels lie in the bounding box of its
  // ends' texels and their depth is at least the nearer end's, so the box's max over the
  // filtered depth proves every dark_within() along it (in the first tile holding the box).
  bool dark_along(const dvec3& a, const dvec3& b, double radius) const override {
    if (!(radius <= reach_) || !(reach_ > 0)) return false;
    const double ar = glm::dot(a, r_), au = glm::dot(a, u_), br = glm::dot(b, r_), bu = glm::dot(b, u_);
    const double dmin = std::min(glm::dot(a, f_), glm::dot(b, f_)) - z0_;
    const double m = radius / texel_ + pcf_ + 2;
    for (const Tile& tile : tiles_) {
      if (tile.dark.sizes.empty()) continue;
      const double sa = (ar - tile.x0) / texel_, ta = (au - tile.y0) / texel_;
      const double sb = (br - tile.x0) / texel_, tb = (bu - tile.y0) / texel_;
      const int n = tile.image.n;
      const double s0 = std::min(sa, sb), s1 = std::max(sa, sb), t0 = std::min(ta, tb), t1 = std::max(ta, tb);
      if (!(s0 >= m && t0 >= m && s1 <= n - m && t1 <= n - m)) continue;
      const double mx = tile.dark.max_over(int(s0), int(s1), int(t0), int(t1));
      const double bias = 2.0 * texel_ + eps_;
      return dmin - radius - bias - 1e-9 * (std::fabs(dmin) + texel_) > mx;
    }
    return false;
  }

  std::string describe() const override {
    if (!tiled_)
      return "shadow map " + std::to_string(tiles_[0].image.n) + "² orthographic, PCF radius " + std::to_string(pcf_);
    std::string sizes;
    for (const Tile& t : tiles_) sizes += (sizes.empty() ? "" : ", ") + std::to_string(t.image.n) + "²";
    char texel[32];
    std::snprintf(texel, sizeof texel, "%.4g", texel_);
    return "shadow map orthographic, " + std::to_string(tiles_.size()) + " tile(s) fitted to the active voxels (" +
           sizes + "), texel " + texel + ", PCF radius " + std::to_string(pcf_);
  }

 private:
  struct Tile {
    double x0, y0;  // light-plane corner (along r_, u_) of texel (0, 0)
    DepthImage image;
    DepthImage dark;  // max filter of the depth (radius dark_radius texels) and its max pyramid
    int dark_radius;
  };
  ExactShadow exact_;
  dvec3 f_, r_, u_;
  double z0_ = 0, texel_ = 1;
  std::vector<Tile> tiles_;
  bool tiled_ = false;
  double reach_ = 0;
  int pcf_;
  double eps_;
};

}  // namespace

std::string fit_key(const Geometry& geometry, const LightModel& light, const VisibilityOptions& o) {
  if (!geometry.has_casters() || o.mode != ShadowMode::kShadowMap || !light.at_infinity() || !o.probe) return "";
  std::string k;
  char buf[32];
  for (const Rect& q : ortho_frame(geometry, light, o).rects)
    for (double v : {q.x0, q.x1, q.y0, q.y1}) {
      std::snprintf(buf, sizeof buf, "%.17g,", v);
      k += buf;
    }
  return k;
}

std::unique_ptr<Visibility> make_visibility(const Geometry& geometry, const LightModel& light,
                                            const VisibilityOptions& o, Progress& progress) {
  if (!geometry.has_casters() || o.mode == ShadowMode::kNone) return std::make_unique<NoShadow>();
  if (o.mode == ShadowMode::kExact) return std::make_unique<ExactShadow>(geometry, light, o.epsilon);
  if (light.at_infinity()) return std::make_unique<OrthoShadowMap>(geometry, light, o, progress);
  return std::make_unique<PerspectiveShadowMap>(geometry, light, o, progress);
}

}  // namespace shaft
