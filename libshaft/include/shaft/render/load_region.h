// The part of the world a render can read density in (render.load_clip, docs/render.md
// "Reading only the leaves a render reads"): the loader reads the buffers of the leaf nodes
// it contains and leaves the others unallocated (their topology is kept).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "shaft/core/math.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/scene.h"

namespace shaft {

/// Index space to world space of a grid: world = m · index + t (an affine map).
struct IndexToWorld {
  double m[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  dvec3 t{0};
};

class LoadRegion {
 public:
  /// The region of a render of `scene` over `pixels` (the whole image when none): the rays
  /// of its camera (the lens, every time of an open shutter that moves it), and with the
  /// physical model the paths from those rays toward every light. nullopt when
  /// render.load_clip is off.
  static std::optional<LoadRegion> of_scene(const Scene& scene, const std::optional<PixelRegion>& pixels);
  /// True when a point within `pad` of the box [lo, hi] may lie in the region.
  bool keep(const dvec3& lo, const dvec3& hi, double pad) const;
  /// How far around a point of the region a render reads density, world units, for a grid
  /// of this voxel size and particle cell (info: voxel_size, unit_voxels, trilinear_field):
  /// the lookup's stencil, the paper model's neighbours, the light volume's lattice.
  double pad(const MediumInfo& info) const;
  /// The light volume's cell `pad` allowed for (0: no light volume); a render whose volume
  /// plans a coarser cell must load without the clip.
  double light_cell(const MediumInfo& info) const;
  /// The longest time from the frame, seconds, at which a sample reads moved dust (an open
  /// shutter): the loader grows the pad by it times the largest velocity.
  double motion_seconds() const { return motion_seconds_; }
  /// What the region follows, for the report: "the view" or "the view and the lights".
  const std::string& what() const { return what_; }

  /// Called by a clipped load once the density's topology is read and before any leaf
  /// buffer is: how many of its leaf nodes it will read, of all (the caller's memory check
  /// and heap preparation for that share of the grids).
  std::function<void(uint64_t read, uint64_t total)> before_read;

  /// Half-spaces n·x ≤ h (|n| = 1) whose intersection holds one convex piece of the region.
  struct Axis {
    dvec3 n;
    double h;
  };
  using Piece = std::vector<Axis>;

 private:
  std::vector<Piece> pieces_;
  ModelParams model_;
  RenderParams render_;
  double motion_seconds_ = 0;
  std::string what_;
};

/// The per-leaf test of a load: a leaf node at index origin o (8³ voxels) is read when its
/// world box grown by `pad` meets the region. Leaves come in tree order, so the verdict on
/// their 128³ parent node is kept for its siblings. Not thread-safe: one per grid read.
class LeafTest {
 public:
  LeafTest(const LoadRegion& region, const IndexToWorld& xf, double pad) : region_(region), xf_(xf), pad_(pad) {}
  bool operator()(int x, int y, int z);

 private:
  bool box_keeps(int x, int y, int z, int size) const;
  const LoadRegion& region_;
  IndexToWorld xf_;
  double pad_;
  bool have_parent_ = false, parent_keep_ = true;
  int parent_[3] = {0, 0, 0};
};

}  // namespace shaft
