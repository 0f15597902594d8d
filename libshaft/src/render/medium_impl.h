// Medium internals shared by its loading (medium.cpp), its tables (medium_tables.cpp) and
// its sampler (medium_sampler.cpp). Not installed; include only from those files.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <openvdb/openvdb.h>
#include <openvdb/tools/RayIntersector.h>

#include "shaft/io/direction_store.h"
#include "shaft/core/domain_shape.h"
#include "shaft/render/medium.h"

namespace shaft {

using Intersector = openvdb::tools::VolumeRayIntersector<openvdb::MaskGrid, 0>;
using VdbRay = openvdb::math::Ray<double>;

struct Medium::Impl {
  ~Impl();  // on an out-of-memory path, frees the trees without allocating
  openvdb::FloatGrid::Ptr density;
  openvdb::Vec3SGrid::Ptr direction;
  // Compact directions (docs/bake.md "Stored directions"), only without a Vec3f grid:
  // recomputed from the density grid's metadata, or decoded from octahedral codes.
  std::optional<HashedDirections> hashed;
  openvdb::Int32Grid::Ptr direction_codes;
  openvdb::Vec3SGrid::Ptr velocity;          // an open shutter and a velocity grid in the file: world units/s
  openvdb::MaskGrid::Ptr span_mask;          // the dilated active topology (spans), without a span table
  std::unique_ptr<Intersector> intersector;  // its master; samplers hold shallow copies
  double voxel_size = 1;
  // The density's leaf nodes in a dense table over their bounding box, indexed by leaf
  // coordinate (origin / 8): a sampler's leaf lookup is index arithmetic instead of a tree
  // walk. Empty (samplers walk the tree) when the box would hold more than kMaxLeafTable cells.
  static constexpr size_t kMaxLeafTable = size_t(1) << 21;  // 16 MiB of pointers
  struct LeafEntry {
    const openvdb::FloatTree::LeafNodeType* leaf;
    const float* values;  // medium_detail::leaf_values(*leaf)
    float tile = 0;       // no leaf: the value of the tile (or background) over the cell
    bool tile_on = false;  // and its active state
  };
  std::vector<LeafEntry> leaf_table;
  openvdb::Coord leaf_lo;    // leaf coordinate of the table's first cell
  int leaf_dim[3] = {0, 0, 0};
  // The direction grid's leaves over the same cells (with a leaf table and a direction
  // grid): the voxel values of the leaf at each cell, or the tile (background) value there.
  // Its leaves outside the box are read through the accessor.
  struct DirectionEntry {
    const openvdb::Vec3s* values = nullptr;
    openvdb::Vec3s tile{0.f, 0.f, 0.f};
  };
  std::vector<DirectionEntry> direction_table;
  // The spans' leaf cells (the density's leaves and the 26-neighbour dilation of its active
  // voxels) as a dense table of flags over their bounding box (leaf coordinates):
  // Sampler::spans walks it cell by cell (a 3D DDA) instead of the intersector's tree walk.
  // Empty (span_mask and the intersector answer) when the box is too large.
  std::vector<uint8_t> span_table;
  openvdb::Coord span_lo;
  int span_dim[3] = {0, 0, 0};
  // The soft boundary recorded by shaft-bake, in the file's world units (index × file_voxel).
  std::optional<DomainShape> boundary;
  double boundary_falloff = 0;  // file world units
  double file_voxel = 1;        // the grid's voxel size in the file, before volume.scale
};

namespace medium_detail {

/// The samplers' accessors: they cache the internal nodes, not the leaves. OpenVDB's
/// leaf-caching accessor takes buffer().data() of every leaf it visits, which allocates an
/// uninitialised buffer for a leaf a clipped load skipped (render.load_clip); through this
/// one such a leaf's values read as zero and nothing is allocated.
template <class Tree>
using InnerAccessor = openvdb::tree::ValueAccessor2<const Tree, true, 1, 2>;

/// A leaf's voxel values. A leaf a clipped load skipped (render.load_clip) has no buffer
/// (buffer().data() would allocate an uninitialised one): it reads as zeros.
template <class Leaf>
const typename Leaf::ValueType* leaf_values(const Leaf& leaf) {
  static const typename Leaf::ValueType zeros[Leaf::SIZE] = {};  // static: zero-initialised
  return leaf.buffer().empty() ? zeros : leaf.buffer().data();
}

/// The density's leaves in Medium::Impl::leaf_table (empty when their box is too large).
void build_leaf_table(Medium::Impl& impl);
/// The direction grid's leaves over the leaf table's cells (needs the leaf table).
void build_direction_table(Medium::Impl& impl);
/// The spans' leaf cells as flags in Medium::Impl::span_table; false when the box is too
/// large (then the dilated mask and the intersector answer).
bool build_span_table(Medium::Impl& impl);

/// A view of Medium::Impl's span table for a sampler.
struct SpanTable {
  const uint8_t* flags = nullptr;
  int dim[3] = {0, 0, 0}, lo[3] = {0, 0, 0};
};

// spans() over the span table: a 3D DDA (Amanatides & Woo 1987) through the cells of
// 8³ voxels, [8·c, 8·c + 8) per axis in continuous index space like the intersector's
// leaf boxes, in world t directly (x(t) = inv(o) + t·inv₃ₓ₃(d) is the world ray in index
// space). Consecutive marked cells make one span. The ends agree with the intersector's
// up to rounding, which moves no sample: an active sample lies inside a marked cell.
void table_spans(const SpanTable& table, const openvdb::Mat4d& inv, double voxel_size, const dvec3& o,
                 const dvec3& d, double tmin, double tmax, std::vector<Span>& out);

}  // namespace medium_detail
}  // namespace shaft
