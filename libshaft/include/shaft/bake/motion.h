// Dust over time (docs/bake.md, "Motion"): the air's velocity field — wind, a slow settle
// and divergence-free curl-noise turbulence — and the back-trace that finds where the dust
// now at a point was at t = 0. Everything is a pure function of (spec, seed, position,
// time): frame N baked alone equals frame N of a sequence.
#pragma once

#include <array>
#include <cstdint>

namespace shaft {

using Vec3d = std::array<double, 3>;

/// The recipe's `motion` section. `enabled` is false when the recipe has none: the bake is
/// then exactly the still bake of earlier versions.
struct MotionSpec {
  bool enabled = false;
  double fps = 24.0;             ///< frames per second (> 0)
  int64_t start_frame = 1;       ///< the frame at t = 0 (the still field)
  Vec3d wind{0, 0, 0};           ///< uniform wind, world units/s
  double settle = 0.0;           ///< downward (−z) drift, world units/s
  double turbulence = 0.0;       ///< RMS speed of the curl-noise flow, world units/s (0: none)
  double length_scale = 0.5;     ///< size of the turbulent eddies, world units
  double time_scale = 2.0;       ///< time over which the eddies renew, s
  double step = 0.0;             ///< integration step of the back-trace, s (0: automatic)
  double trace_spacing = 0.0;    ///< lattice of the traced positions, voxels (1: every voxel, 0: automatic)
  double checkpoint = 0.0;       ///< interval of the turbulent flow-map checkpoints, s (0: automatic, the step)
  bool velocity = false;         ///< also write a `velocity` Vec3SGrid (world units/s)

  /// The time of a frame, seconds: (frame − start_frame) / fps.
  double time_of(int64_t frame) const { return double(frame - start_frame) / fps; }
};

/// 3D gradient noise (Perlin 2002's quintic fade, hashed unit gradients) with its analytic
/// gradient: the smooth potential the turbulence is the curl of.
class GradientNoise {
 public:
  explicit GradientNoise(uint64_t key) : key_(key) {}
  /// Value at p (lattice units) and, in `grad`, its gradient.
  double eval(double x, double y, double z, Vec3d& grad) const;

 private:
  uint64_t key_;
};

/// The air's velocity field and its flow map.
class Flow {
 public:
  Flow(const MotionSpec& spec, uint64_t seed);

  /// Velocity at world point p and time t (s), world units/s. Divergence-free.
  Vec3d velocity(const Vec3d& p, double t) const;
  /// Only the curl-noise part of velocity().
  Vec3d turbulence(const Vec3d& p, double t) const;
  /// Where the air at p at time t was at t = 0 (t may be negative). Exact for a uniform
  /// flow (wind and settle only); otherwise fourth-order Runge–Kutta in equal steps no
  /// longer than step_seconds().
  Vec3d trace_back(const Vec3d& p, double t) const { return trace(p, t, 0.0); }
  /// Where the air at p at time `from` is at time `to`: the same integration as
  /// trace_back (which is trace(p, t, 0)), over [to, from] in equal steps.
  Vec3d trace(const Vec3d& p, double from, double to) const;
  /// True when the flow is uniform in space and time (trace_back is a shift).
  bool uniform() const { return !(spec_.turbulence > 0.0); }
  /// The back-trace step: the recipe's, or min(time_scale, length_scale/turbulence)/8.
  double step_seconds() const { return step_; }
  /// The checkpoint interval of a turbulent flow (flow_map.h): the recipe's, or the step.
  double checkpoint_seconds() const { return spec_.checkpoint > 0.0 ? spec_.checkpoint : step_; }
  /// wind + (0, 0, −settle), world units/s.
  const Vec3d& drift() const { return drift_; }
  const MotionSpec& spec() const { return spec_; }

 private:
  Vec3d curl_at(const Vec3d& q, int64_t key) const;  // curl of the potential of time key
  MotionSpec spec_;
  uint64_t seed_;
  Vec3d drift_;   // wind + settle
  double step_;
  double scale_;  // turbulence / (length_scale · RMS of the unit curl)
};

/// Φ⁻¹, the standard normal quantile, for p in (0, 1): Acklam's rational approximation
/// refined by one Halley step on erfc (relative error ~1e-15).
double normal_quantile(double p);

}  // namespace shaft
