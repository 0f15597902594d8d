// Checkpointed flow maps (flow_map.h, docs/bake.md "Motion: a flat cost per frame") against
// the direct RK4 trace to t = 0. With the checkpoint interval equal to the trace step, the
// chain takes the direct trace's own RK4 steps; what differs is interpolation. At a node,
// checkpoint k's value is checkpoint k−1's map interpolated at the node's back-step:
//   E_k = I[E_{k−1}](q) + ε_{k−1}(q),  ε_j = I[Φ_j] − Φ_j, the trilinear error of the exact map Φ_j,
// and a convex combination does not amplify, so |E_K| ≤ Σ_{j<K} max|ε_j| and a point
// between nodes adds max|ε_K|. The test measures each ε_j independently (the direct trace
// at the stencil's nodes, interpolated, against the direct trace at the point) and checks
// the composed map against that sum.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "shaft/bake/flow_map.h"
#include "shaft/bake/motion.h"

namespace {

using shaft::Vec3d;

double distance(const Vec3d& a, const Vec3d& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

// The exact map Φ(t) interpolated trilinearly between the nodes (spacing h) around p.
Vec3d lattice_trace(const shaft::Flow& flow, const Vec3d& p, double t, double h) {
  double f[3];
  double i[3];
  for (int j = 0; j < 3; ++j) {
    i[j] = std::floor(p[j] / h);
    f[j] = p[j] / h - i[j];
  }
  Vec3d d{0, 0, 0};
  for (int c = 0; c < 8; ++c) {
    const int a = (c >> 2) & 1, b = (c >> 1) & 1, e = c & 1;
    const double w = (a ? f[0] : 1 - f[0]) * (b ? f[1] : 1 - f[1]) * (e ? f[2] : 1 - f[2]);
    const Vec3d n{(i[0] + a) * h, (i[1] + b) * h, (i[2] + e) * h};
    const Vec3d q = flow.trace_back(n, t);
    for (int j = 0; j < 3; ++j) d[j] += w * (q[j] - n[j]);
  }
  return {p[0] + d[0], p[1] + d[1], p[2] + d[2]};
}

struct Setup {
  shaft::MotionSpec spec;
  double vs = 0.01;
  int spacing = 2;
  std::vector<openvdb::Coord> leaves;
  Setup() {
    spec.enabled = true;
    spec.turbulence = 0.05;
    spec.length_scale = 0.5;  // 50 voxels: the automatic trace lattice is 2 voxels
    spec.time_scale = 2.0;
    for (int x = 0; x < 64; x += 8)
      for (int y = 0; y < 64; y += 8)
        for (int z = 0; z < 64; z += 8) leaves.emplace_back(x, y, z);
  }
};

std::vector<Vec3d> interior_points(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.15, 0.49);
  std::vector<Vec3d> p(static_cast<size_t>(n));
  for (auto& q : p) q = {u(rng), u(rng), u(rng)};
  return p;
}

TEST(FlowMap, ComposedMapIsWithinTheSumOfTheInterpolationErrors) {
  const Setup s;
  const shaft::Flow flow(s.spec, 7);
  shaft::FlowCheckpoints cp(flow, s.leaves, s.vs, s.spacing);
  ASSERT_DOUBLE_EQ(cp.interval(), flow.step_seconds());  // 0.25 s
  const int K = 16;                                       // t = 4 s: 1.5 eddy renewals
  const double h = s.vs * s.spacing, t = K * cp.interval();
  cp.advance_to(K);
  EXPECT_LT(cp.direct_nodes(), cp.nodes() / 10);  // only the lattice's outer layer flows in
  const auto pts = interior_points(150, 3);
  double bound = 0;  // Σ_j max ε_j, j = 1..K
  double eps_K = 0;
  for (int j = 1; j <= K; ++j) {
    double eps = 0;
    for (size_t i = 0; i < pts.size(); i += 3)
      eps = std::max(eps, distance(lattice_trace(flow, pts[i], j * cp.interval(), h), flow.trace_back(pts[i], j * cp.interval())));
    bound += eps;
    if (j == K) eps_K = eps;
  }
  double worst = 0, mean = 0, moved = 0;
  for (const auto& p : pts) {
    const Vec3d direct = flow.trace_back(p, t);
    const double e = distance(cp.origin(p, t), direct);
    worst = std::max(worst, e);
    mean += e / double(pts.size());
    moved += distance(p, direct) / double(pts.size());
  }
  // The sampled maxima under-estimate the true ones: a factor 1.5 of slack.
  EXPECT_LT(worst, 1.5 * bound) << "bound " << bound << " eps_K " << eps_K;
  // And in voxels: the composed map is off by a small fraction of a voxel while the dust
  // moved several voxels (the trace lattice alone, today's error, is eps_K).
  EXPECT_LT(worst, 0.1 * s.vs) << "mean " << mean / s.vs << " voxels, eps_K " << eps_K / s.vs;
  EXPECT_GT(moved, 3 * s.vs);
  std::printf("composed map vs direct trace at t = %g s: worst %.4f voxels, mean %.4f; sum of eps_j %.4f, "
              "eps_K %.4f; dust moved %.2f voxels; %zu nodes, %llu traced directly\n",
              t, worst / s.vs, mean / s.vs, bound / s.vs, eps_K / s.vs, moved / s.vs, cp.nodes(),
              (unsigned long long)cp.direct_nodes());
}

// Advancing checkpoint by checkpoint, jumping, and going back all give the same map.
TEST(FlowMap, ACheckpointIsAPureFunctionOfItsLevel) {
  const Setup s;
  const shaft::Flow flow(s.spec, 11);
  shaft::FlowCheckpoints a(flow, s.leaves, s.vs, s.spacing), b(flow, s.leaves, s.vs, s.spacing);
  for (int k = 1; k <= 6; ++k) a.advance_to(k);
  b.advance_to(9);
  b.advance_to(6);  // backwards: rebuilt from t = 0
  const double t = 6 * a.interval() + 0.1;
  for (const auto& p : interior_points(200, 5)) {
    const Vec3d x = a.origin(p, t), y = b.origin(p, t);
    for (int j = 0; j < 3; ++j) ASSERT_EQ(x[j], y[j]);
  }
  EXPECT_EQ(a.level_of(t), 6);
  EXPECT_EQ(a.level_of(-t), -6);
  EXPECT_EQ(a.level_of(0.5 * a.interval()), 0);
}

// Before the first checkpoint the origin is the direct trace itself; negative times use
// checkpoints at negative times the same way.
TEST(FlowMap, NegativeTimesAndTheFirstIntervalTraceDirectly) {
  const Setup s;
  const shaft::Flow flow(s.spec, 13);
  shaft::FlowCheckpoints cp(flow, s.leaves, s.vs, s.spacing);
  const Vec3d p{0.3, 0.31, 0.32};
  const double t0 = 0.5 * cp.interval();
  const Vec3d x = cp.origin(p, t0), y = flow.trace_back(p, t0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(x[j], y[j]);
  cp.advance_to(-8);
  const double t = -8 * cp.interval() - 0.05;
  EXPECT_LT(distance(cp.origin(p, t), flow.trace_back(p, t)), 0.1 * s.vs);
}

}  // namespace
