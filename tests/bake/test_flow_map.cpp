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

struct Lattice {
  shaft::MotionSpec spec;
  double vs = 0.01;
  int spacing = 2;
  std::vector<openvdb::Coord> leaves;
  explicit Lattice(int voxels) {
    spec.enabled = true;
    spec.turbulence = 0.05;
    spec.length_scale = 0.5;  // 50 voxels: the automatic trace lattice is 2 voxels
    spec.time_scale = 2.0;
    for (int x = 0; x < voxels; x += 8)
      for (int y = 0; y < voxels; y += 8)
        for (int z = 0; z < voxels; z += 8) leaves.emplace_back(x, y, z);
  }
};

std::vector<Vec3d> points(int n, double lo, double hi, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<Vec3d> p(static_cast<size_t>(n));
  for (auto& q : p) q = {u(rng), u(rng), u(rng)};
  return p;
}

// Σ_{j=1..K} max over `pts` of ε_j, the exact map's trilinear error at t = sign·j·Δ.
double sum_of_interpolation_errors(const shaft::Flow& flow, const std::vector<Vec3d>& pts, int K, double delta,
                                   double h, double sign, double* last) {
  double sum = 0, eps = 0;
  for (int j = 1; j <= K; ++j) {
    eps = 0;
    const double t = sign * j * delta;
    for (const auto& p : pts) eps = std::max(eps, distance(lattice_trace(flow, p, t, h), flow.trace_back(p, t)));
    sum += eps;
  }
  *last = eps;
  return sum;
}

struct Errors {
  double worst = 0, mean = 0, moved = 0;
};

Errors errors(const shaft::FlowCheckpoints& cp, const shaft::Flow& flow, const std::vector<Vec3d>& pts, double t) {
  Errors e;
  for (const auto& p : pts) {
    const Vec3d direct = flow.trace_back(p, t);
    const double d = distance(cp.origin(p, t), direct);
    e.worst = std::max(e.worst, d);
    e.mean += d / double(pts.size());
    e.moved += distance(p, direct) / double(pts.size());
  }
  return e;
}

TEST(FlowMap, ComposedMapIsWithinTheSumOfTheInterpolationErrors) {
  const Lattice s(48);
  const shaft::Flow flow(s.spec, 7);
  shaft::FlowCheckpoints cp(flow, s.leaves, s.vs, s.spacing);
  ASSERT_DOUBLE_EQ(cp.interval(), flow.step_seconds());  // 0.25 s
  const int K = 16;                                       // t = 4 s: two eddy renewals
  const double h = s.vs * s.spacing, t = K * cp.interval();
  cp.advance_to(K);
  EXPECT_LT(cp.direct_nodes(), cp.nodes() / 5);  // only the lattice's outer layer flows in
  const auto pts = points(120, 0.1, 0.38, 3);
  double eps_K = 0;
  const double bound = sum_of_interpolation_errors(flow, {pts.begin(), pts.begin() + 40}, K, cp.interval(), h, 1, &eps_K);
  const Errors e = errors(cp, flow, pts, t);
  // The sampled maxima under-estimate the true ones: a factor 1.5 of slack.
  EXPECT_LT(e.worst, 1.5 * bound) << "bound " << bound << " eps_K " << eps_K;
  // The error grows with the number of checkpoints (the bound is ~K/2 times the trace
  // lattice's own ε_K) but stays small against the motion.
  EXPECT_GT(e.worst, eps_K);
  EXPECT_LT(e.mean, 0.1 * e.moved);
  std::printf("composed map vs direct trace at t = %g s (%d checkpoints): worst %.3f voxels, mean %.3f; "
              "sum of eps_j %.3f, eps_K %.3f; dust moved %.2f voxels; %zu nodes, %llu traced directly\n",
              t, K, e.worst / s.vs, e.mean / s.vs, bound / s.vs, eps_K / s.vs, e.moved / s.vs, cp.nodes(),
              (unsigned long long)cp.direct_nodes());
}

// Advancing checkpoint by checkpoint, jumping, and going back all give the same map.
TEST(FlowMap, ACheckpointIsAPureFunctionOfItsLevel) {
  const Lattice s(32);
  const shaft::Flow flow(s.spec, 11);
  shaft::FlowCheckpoints a(flow, s.leaves, s.vs, s.spacing), b(flow, s.leaves, s.vs, s.spacing);
  for (int k = 1; k <= 4; ++k) a.advance_to(k);
  b.advance_to(6);
  b.advance_to(4);  // backwards: rebuilt from t = 0
  const double t = 4 * a.interval() + 0.1;
  for (const auto& p : points(200, 0.0, 0.32, 5)) {
    const Vec3d x = a.origin(p, t), y = b.origin(p, t);
    for (int j = 0; j < 3; ++j) ASSERT_EQ(x[j], y[j]);
  }
  EXPECT_EQ(a.level_of(t), 4);
  EXPECT_EQ(a.level_of(-t), -4);
  EXPECT_EQ(a.level_of(0.5 * a.interval()), 0);
}

// Before the first checkpoint the origin is the direct trace itself; negative times use
// checkpoints at negative times, within the same bound.
TEST(FlowMap, NegativeTimesAndTheFirstIntervalTraceDirectly) {
  const Lattice s(32);
  const shaft::Flow flow(s.spec, 13);
  shaft::FlowCheckpoints cp(flow, s.leaves, s.vs, s.spacing);
  const Vec3d p{0.15, 0.16, 0.17};
  const double t0 = 0.5 * cp.interval();
  const Vec3d x = cp.origin(p, t0), y = flow.trace_back(p, t0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(x[j], y[j]);
  const int K = 6;
  cp.advance_to(-K);
  const auto pts = points(60, 0.06, 0.26, 9);
  double eps_K = 0;
  const double bound = sum_of_interpolation_errors(flow, pts, K, cp.interval(), s.vs * s.spacing, -1, &eps_K);
  EXPECT_LT(errors(cp, flow, pts, -K * cp.interval()).worst, 1.5 * bound);
}

}  // namespace
