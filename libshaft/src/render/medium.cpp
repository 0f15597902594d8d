// Loading and sampling the dust grids (docs/model.md "Grids written by shaft-bake").
// The only place of shaft-render that includes OpenVDB (it compiles slowly).
#include "shaft/render/medium.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <optional>
#include <sstream>

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/RayIntersector.h>
#include <tbb/task_group.h>

#include "shaft/core/domain_shape.h"
#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"

namespace shaft {
namespace {

using Intersector = openvdb::tools::VolumeRayIntersector<openvdb::MaskGrid, 0>;
using VdbRay = openvdb::math::Ray<double>;

std::string type_list(const openvdb::io::File& f) {
  std::string names;
  auto grids = const_cast<openvdb::io::File&>(f).readAllGridMetadata();
  for (const auto& g : *grids) names += (names.empty() ? "" : ", ") + ("\"" + g->getName() + "\" (" + g->valueType() + ")");
  return names.empty() ? "none" : names;
}

openvdb::GridBase::Ptr read_grid(openvdb::io::File& file, const std::string& path, const std::string& name) {
  if (!file.hasGrid(name))
    throw InputError(path + ": no grid named \"" + name + "\"; the file holds " + type_list(file));
  return file.readGrid(name);
}

std::string vec_text(const openvdb::Vec3d& v) {
  std::ostringstream os;
  os.precision(6);
  os << "(" << v[0] << ", " << v[1] << ", " << v[2] << ")";
  return os.str();
}

// A uniform linear transform with the scene's volume scale and translation applied. A
// mirrored (negative-scale) or rotated transform is fine: lookups and the ray intersector
// go through the full affine map, and voxel lengths are the columns' norms.
openvdb::math::Transform::Ptr place(const openvdb::math::Transform& xf, const VolumeDesc& d,
                                    const std::string& grid) {
  if (!xf.isLinear())
    throw InputError(d.path + ": grid \"" + grid + "\": expected a linear (affine) transform, found " +
                     xf.mapType());
  if (!xf.hasUniformScale())
    throw InputError(d.path + ": grid \"" + grid + "\": expected uniform (cubic) voxels, found voxel size " +
                     vec_text(xf.voxelSize()) + "; resample the grid (e.g. vdb_tool or Houdini's VDB Resample)");
  auto out = xf.copy();
  if (d.scale != 1.0) out->postScale(d.scale);
  out->postTranslate(openvdb::Vec3d(d.translate.x, d.translate.y, d.translate.z));
  return out;
}

// The direction of a voxel belongs to the density voxel at the same index (docs/model.md): the
// two grids must share one transform.
void check_same_transform(const openvdb::GridBase& density, const openvdb::GridBase& direction, const VolumeDesc& d) {
  if (density.transform() == direction.transform()) return;
  throw InputError(d.path + ": grid \"" + d.direction_grid + "\" has a different transform from grid \"" +
                   d.density_grid + "\" (voxel size " + vec_text(direction.voxelSize()) + " vs " +
                   vec_text(density.voxelSize()) + ", index origin at world " +
                   vec_text(direction.indexToWorld(openvdb::Vec3d(0))) + " vs " +
                   vec_text(density.indexToWorld(openvdb::Vec3d(0))) + "); they must match voxel for voxel");
}

std::string coord_text(const openvdb::Coord& c) {
  return "(" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " + std::to_string(c.z()) + ")";
}

// The active values of a tree, leaf by leaf from the leaves' buffers, then its active
// tiles: block(values, n) on each fully active leaf's buffer, one(value, voxel count) on
// the other active values. Far cheaper than a value iterator; the order differs, which no
// caller sees.
template <class Tree, class Block, class One>
void for_each_active_value(const Tree& tree, Block&& block, One&& one) {
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const auto* v = it->buffer().data();
    const auto& mask = it->getValueMask();
    if (mask.isOn()) {
      block(v, size_t(Tree::LeafNodeType::SIZE));
    } else {
      for (auto m = mask.beginOn(); m; ++m) one(v[m.pos()], 1);
    }
  }
  auto tiles = tree.cbeginValueOn();
  tiles.setMaxDepth(Tree::ValueOnCIter::LEAF_DEPTH - 1);  // above the leaves' voxels
  for (; tiles; ++tiles) one(*tiles, tiles.getVoxelCount());
}

bool finite_bits(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  return (b & 0x7f800000u) != 0x7f800000u;
}

// One pass over the active density values: range, voxels outside [0, 1], no NaN or Inf.
void scan_density(const openvdb::FloatGrid& g, const VolumeDesc& d, MediumInfo& info) {
  const std::string where = d.path + ": grid \"" + d.density_grid + "\": ";
  if (!std::isfinite(g.background()))
    throw InputError(where + "non-finite background value; expected d̄ in [0, 1]");
  // Eight independent lanes over a full leaf (a multiple of 8 values): no loop-carried
  // dependency between neighbouring values.
  constexpr int L = 8;
  float lo[L], hi[L];
  uint64_t outside[L] = {};
  uint32_t bad = 0;
  for (int k = 0; k < L; ++k) lo[k] = std::numeric_limits<float>::infinity(), hi[k] = -lo[k];
  const auto one = [&](float v, uint64_t count) {
    bad |= uint32_t(!finite_bits(v));
    lo[0] = v < lo[0] ? v : lo[0];
    hi[0] = v > hi[0] ? v : hi[0];
    outside[0] += (v < 0.f || v > 1.f) ? count : 0;
  };
  const auto block = [&](const float* v, size_t n) {
    uint32_t out[L] = {};
    for (size_t i = 0; i < n; i += L)
      for (int k = 0; k < L; ++k) {
        const float x = v[i + size_t(k)];
        bad |= uint32_t(!finite_bits(x));
        lo[k] = x < lo[k] ? x : lo[k];
        hi[k] = x > hi[k] ? x : hi[k];
        out[k] += uint32_t(x < 0.f) | uint32_t(x > 1.f);
      }
    for (int k = 0; k < L; ++k) outside[k] += out[k];
  };
  for_each_active_value(g.tree(), block, one);
  if (bad)  // the first one in the tree's order names the voxel
    for (auto it = g.cbeginValueOn(); it; ++it)
      if (!std::isfinite(*it))
        throw InputError(where + "non-finite value (" + std::to_string(*it) + ") at voxel " +
                         coord_text(it.getCoord()) + "; expected d̄ in [0, 1]");
  for (int k = 1; k < L; ++k) {
    lo[0] = std::min(lo[0], lo[k]);
    hi[0] = std::max(hi[0], hi[k]);
    outside[0] += outside[k];
  }
  info.out_of_range += outside[0];
  // + 0: a −0 among the values reads as 0 whichever lane saw it first.
  info.value_min = double(lo[0]) + 0.0;
  info.value_max = double(hi[0]) + 0.0;
}

void scan_direction(const openvdb::Vec3SGrid& g, const VolumeDesc& d) {
  const std::string where = d.path + ": grid \"" + d.direction_grid + "\": ";
  const auto finite = [](const openvdb::Vec3s& v) {
    return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
  };
  if (!finite(g.background())) throw InputError(where + "non-finite background value; expected a unit vector or 0");
  uint32_t bad = 0;
  const auto block = [&](const openvdb::Vec3s* v, size_t n) {
    const float* f = v->asPointer();
    for (size_t i = 0; i < 3 * n; ++i) bad |= uint32_t(!finite_bits(f[i]));
  };
  const auto one = [&](const openvdb::Vec3s& v, uint64_t) { bad |= uint32_t(!finite(v)); };
  for_each_active_value(g.tree(), block, one);
  if (!bad) return;
  for (auto it = g.cbeginValueOn(); it; ++it)  // the first one in the tree's order names the voxel
    if (!finite(*it))
      throw InputError(where + "non-finite vector at voxel " + coord_text(it.getCoord()) +
                       "; expected a unit vector or 0");
}

// The particle cell shaft-bake recorded (docs/model.md "Units and spaces"), world units of the
// file: the grid's own "shaft:unit", else the file's "shaft:domain.unit"; 0 when neither.
double recorded_unit(const openvdb::GridBase& grid, const openvdb::MetaMap* file_meta) {
  for (const openvdb::MetaMap* m : {static_cast<const openvdb::MetaMap*>(&grid), file_meta}) {
    if (!m) continue;
    for (const char* key : {"shaft:unit", "shaft:domain.unit"}) {
      const auto v = m->getMetadata<openvdb::DoubleMetadata>(key);
      if (v && std::isfinite(v->value()) && v->value() > 0) return v->value();
    }
  }
  return 0;
}

}  // namespace

namespace {
void build_leaf_table(Medium::Impl& impl);
void build_direction_table(Medium::Impl& impl);
bool build_span_table(Medium::Impl& impl);
}  // namespace

struct Medium::Impl {
  openvdb::FloatGrid::Ptr density;
  openvdb::Vec3SGrid::Ptr direction;
  openvdb::MaskGrid::Ptr span_mask;          // the dilated active topology (spans), without a span table
  std::unique_ptr<Intersector> intersector;  // its master; samplers hold shallow copies
  double voxel_size = 1;
  // The density's leaf nodes in a dense table over their bounding box, indexed by leaf
  // coordinate (origin / 8): a sampler's leaf lookup is index arithmetic instead of a tree
  // walk. Empty (samplers walk the tree) when the box would hold more than kMaxLeafTable cells.
  static constexpr size_t kMaxLeafTable = size_t(1) << 21;  // 16 MiB of pointers
  struct LeafEntry {
    const openvdb::FloatTree::LeafNodeType* leaf;
    const float* values;  // leaf->buffer().data(), loaded (no delayed loading)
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

Medium::Medium(const VolumeDesc& desc, bool need_direction) : impl_(std::make_unique<Impl>()) {
  // open_vdb bounds-checks the header and grid descriptors before OpenVDB parses them (a
  // missing, truncated or corrupted file is an InputError, never a crash or a hang).
  openvdb::io::File file = open_vdb(desc.path);
  // The grids are parsed through BufferedVdb (no system calls per leaf node); a grid it
  // leaves to File (an instance, a shared name) goes through `file`.
  const BufferedVdb buffered(desc.path);
  // The two grids are read concurrently: the direction grid (three times the density's
  // bytes) as a TBB task (a second core when --threads allows one; with one thread it runs
  // in turn at the wait). Every error is kept and rethrown after both reads in the order of
  // a serial load: the density's first.
  tbb::task_group group;
  try {
    const bool has_direction = file.hasGrid(desc.direction_grid);
    openvdb::GridBase::Ptr dbase, vbase;
    std::exception_ptr derr, verr;
    if (has_direction)
      group.run([&] {
        try {
          vbase = buffered.read_grid(desc.direction_grid);
          if (!vbase) {
            openvdb::io::File second = open_vdb(desc.path);
            vbase = second.readGrid(desc.direction_grid);
            second.close();
          }
        } catch (...) {
          verr = std::current_exception();
        }
      });
    try {
      if (file.hasGrid(desc.density_grid)) dbase = buffered.read_grid(desc.density_grid);
      if (!dbase) dbase = read_grid(file, desc.path, desc.density_grid);
    } catch (...) {
      derr = std::current_exception();
    }
    group.wait();
    if (derr) std::rethrow_exception(derr);
    impl_->density = openvdb::gridPtrCast<openvdb::FloatGrid>(dbase);
    if (!impl_->density)
      throw InputError(desc.path + ": grid \"" + desc.density_grid + "\": expected a FloatGrid, found " +
                       dbase->valueType() + " grid");
    if (has_direction) {
      if (verr) std::rethrow_exception(verr);
      impl_->direction = openvdb::gridPtrCast<openvdb::Vec3SGrid>(vbase);
      if (!impl_->direction)
        throw InputError(desc.path + ": grid \"" + desc.direction_grid + "\": expected a Vec3SGrid, found " +
                         vbase->valueType() + " grid");
    } else if (need_direction) {
      throw InputError(desc.path + ": no grid named \"" + desc.direction_grid +
                       "\" (needed by the I_s term; set model.is_gain=0 to render without it); the file holds " +
                       type_list(file));
    }
  const openvdb::MetaMap::Ptr file_meta = file.getMetadata();
    const double unit = recorded_unit(*impl_->density, file_meta.get());
    // In voxels of the file's own transform, so that volume.scale scales both alike.
    if (unit > 0) info_.unit_voxels = unit / impl_->density->voxelSize()[0];
    if (unit > 0 && !(info_.unit_voxels >= 1e-6 && info_.unit_voxels <= 1e6))
      throw InputError(desc.path + ": grid \"" + desc.density_grid + "\": metadata shaft:unit = " + std::to_string(unit) +
                       ": expected a particle cell within 1e6 of the voxel size " +
                       std::to_string(impl_->density->voxelSize()[0]));
    // The soft boundary (docs/model.md "Edges only where the dust ends"): the grid's own entry.
    impl_->file_voxel = impl_->density->voxelSize()[0];
    if (const auto b = impl_->density->getMetadata<openvdb::StringMetadata>("shaft:boundary")) {
      try {
        double falloff = 0;
        const DomainShape shape = DomainShape::from_json(Json::parse(b->value()), falloff);
        if (!(falloff > 0) || !std::isfinite(falloff)) throw std::invalid_argument("falloff not positive");
        impl_->boundary = shape;
        impl_->boundary_falloff = falloff;
      } catch (const std::exception& e) {
        throw InputError(desc.path + ": grid \"" + desc.density_grid + "\": metadata shaft:boundary: expected the " +
                         "domain shaft-bake records (" + e.what() + ")");
      }
    }
  } catch (const openvdb::Exception& e) {
    throw InputError(desc.path + ": cannot read grids (" + e.what() + ")");
  }
  file.close();

  auto& dg = *impl_->density;
  if (impl_->direction) check_same_transform(dg, *impl_->direction, desc);
  dg.setTransform(place(dg.transform(), desc, desc.density_grid));
  if (impl_->direction)
    impl_->direction->setTransform(place(impl_->direction->transform(), desc, desc.direction_grid));
  impl_->voxel_size = dg.voxelSize()[0];
  if (!(impl_->voxel_size > 0) || !std::isfinite(impl_->voxel_size))
    throw InputError(desc.path + ": grid \"" + desc.density_grid + "\": voxel size is not positive");

  info_.path = desc.path;
  info_.density_grid = desc.density_grid;
  info_.direction_grid = desc.direction_grid;
  info_.has_direction = bool(impl_->direction);
  info_.voxel_size = impl_->voxel_size;
  if (impl_->boundary) info_.boundary_falloff = impl_->boundary_falloff * impl_->voxel_size / impl_->file_voxel;
  info_.active_voxels = dg.activeVoxelCount();
  if (info_.active_voxels == 0)
    throw InputError(desc.path + ": grid \"" + desc.density_grid + "\" has no active voxels; nothing to render");
  // The direction scan runs beside the density's scan and the span dilation below; its error,
  // if any, after theirs (the serial order).
  std::exception_ptr direction_error;
  if (impl_->direction)
    group.run([&] {
      try {
        scan_direction(*impl_->direction, desc);
      } catch (...) {
        direction_error = std::current_exception();
      }
    });
  struct Join {  // no task outlives this frame, whatever throws
    tbb::task_group& g;
    ~Join() { g.wait(); }
  } join{group};
  scan_density(dg, desc, info_);
  const openvdb::CoordBBox box = dg.evalActiveVoxelBoundingBox();
  const openvdb::Vec3d lo = dg.indexToWorld(box.min().asVec3d() - openvdb::Vec3d(0.5));
  const openvdb::Vec3d hi = dg.indexToWorld(box.max().asVec3d() + openvdb::Vec3d(0.5));
  for (int i = 0; i < 3; ++i) {
    info_.world_min[i] = std::min(lo[i], hi[i]);
    info_.world_max[i] = std::max(lo[i], hi[i]);
  }
  // Active tiles (files from other tools: a constant region stored as one value) hold no
  // leaf voxels, and the intersector's one-voxel dilation skips tiles, so the shell around
  // them that trilinear lookups reach went unmarched (issue 17: a tiled grid rendered 13%
  // dimmer than the same values stored as voxels). Tiles become voxels here; the memory
  // check already counted every active voxel as stored.
  if (dg.tree().activeTileCount() > 0) dg.tree().voxelizeActiveTiles();
  // The spans: leaf nodes of the active topology dilated by one voxel across faces, edges
  // and vertices. A sample at index x has its stencil at b = floor(x) … b + 1 (trilinear)
  // or its nearest voxel in b … b + 1 (nearest), and the intersector's leaf cells are
  // [origin, origin + 8), so x is inside a span iff voxel b is in the dilated topology:
  // b is one of the 26 neighbours of an active voxel. (Face neighbours alone missed the
  // strips along edges where two low faces of the active region lie on leaf boundaries.)
  // The dilation is a table of leaf cells when their box is small enough (build_span_table),
  // else a mask grid for OpenVDB's intersector.
  build_leaf_table(*impl_);
  if (!build_span_table(*impl_)) {
    impl_->span_mask = openvdb::MaskGrid::create();
    impl_->span_mask->setTransform(dg.transformPtr());
    impl_->span_mask->tree().topologyUnion(dg.tree());
    openvdb::tools::dilateActiveValues(impl_->span_mask->tree(), 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::PRESERVE_TILES);
    impl_->intersector = std::make_unique<Intersector>(*impl_->span_mask, 0);
  }
  group.wait();
  if (direction_error) std::rethrow_exception(direction_error);
  build_direction_table(*impl_);
}

Medium::~Medium() = default;

namespace {

// The box of the density's leaf cells (leaf coordinates, origin / 8) with one cell of
// margin (the stencils and dilation at the leaves' edges reach the cells next to them):
// its first cell, its size per axis and its cell count; false without leaves or when it
// would hold more than max_cells.
bool leaf_box(const openvdb::FloatTree& tree, size_t max_cells, openvdb::Coord& lo, int dim[3], size_t& cells) {
  if (tree.leafCount() == 0) return false;
  lo = openvdb::Coord::max();
  openvdb::Coord hi = openvdb::Coord::min();
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = it->origin() >> 3;
    lo.minComponent(c);
    hi.maxComponent(c);
  }
  lo = lo.offsetBy(-1);
  hi = hi.offsetBy(1);
  cells = 1;
  for (int i = 0; i < 3; ++i) {
    const int64_t n = int64_t(hi[i]) - lo[i] + 1;
    if (n <= 0 || n > int64_t(max_cells)) return false;
    cells *= size_t(n);
    if (cells > max_cells) return false;
    dim[i] = int(n);
  }
  return true;
}

// Cell (x, y, z) of a table over a box of leaf cells, x slowest.
size_t cell_index(const int dim[3], size_t x, size_t y, size_t z) { return (x * dim[1] + y) * dim[2] + z; }

// Calls f(index, origin) on every cell of the table at `lo` (leaf coordinates) not marked in
// `has_leaf`, whose voxel origin lies in the index range: the cells a tile or the background
// covers. Margin cells past the range keep the table's default.
template <class HasLeaf, class F>
void for_each_leafless_cell(const openvdb::Coord& lo, const int dim[3], HasLeaf&& has_leaf, F&& f) {
  for (int x = 0; x < dim[0]; ++x)
    for (int y = 0; y < dim[1]; ++y)
      for (int z = 0; z < dim[2]; ++z) {
        const size_t i = cell_index(dim, size_t(x), size_t(y), size_t(z));
        if (has_leaf(i)) continue;
        const int64_t o[3] = {8 * (int64_t(lo.x()) + x), 8 * (int64_t(lo.y()) + y), 8 * (int64_t(lo.z()) + z)};
        bool inside = true;
        for (int64_t v : o) inside = inside && v >= std::numeric_limits<int32_t>::min() && v <= std::numeric_limits<int32_t>::max();
        if (inside) f(i, openvdb::Coord(int32_t(o[0]), int32_t(o[1]), int32_t(o[2])));
      }
}

void build_leaf_table(Medium::Impl& impl) {
  const auto& tree = impl.density->tree();
  openvdb::Coord lo;
  int dim[3];
  size_t cells = 0;
  if (!leaf_box(tree, Medium::Impl::kMaxLeafTable, lo, dim, cells)) return;
  std::vector<Medium::Impl::LeafEntry> table(cells, {nullptr, nullptr});
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    table[cell_index(dim, size_t(c.x()), size_t(c.y()), size_t(c.z()))] = {&*it, it->buffer().data()};
  }
  // A cell without a leaf lies in one tile (or the background): one value, one state
  // (margin cells past the index range: 0, off).
  auto acc = impl.density->getConstAccessor();
  for_each_leafless_cell(lo, dim, [&](size_t i) { return table[i].leaf != nullptr; },
                         [&](size_t i, const openvdb::Coord& o) { table[i].tile_on = acc.probeValue(o, table[i].tile); });
  impl.leaf_table = std::move(table);
  impl.leaf_lo = lo;
  for (int i = 0; i < 3; ++i) impl.leaf_dim[i] = dim[i];
}

void build_direction_table(Medium::Impl& impl) {
  if (!impl.direction || impl.leaf_table.empty()) return;
  const int* dim = impl.leaf_dim;
  const openvdb::Coord lo = impl.leaf_lo;
  const auto& tree = impl.direction->tree();
  // Every cell starts as the background; its leaf (a loaded buffer, never null) or its tile
  // replaces that.
  std::vector<Medium::Impl::DirectionEntry> table(impl.leaf_table.size(), {nullptr, tree.background()});
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    if (unsigned(c.x()) >= unsigned(dim[0]) || unsigned(c.y()) >= unsigned(dim[1]) || unsigned(c.z()) >= unsigned(dim[2]))
      continue;
    table[cell_index(dim, size_t(c.x()), size_t(c.y()), size_t(c.z()))].values = it->buffer().data();
  }
  auto acc = impl.direction->getConstAccessor();
  for_each_leafless_cell(lo, dim, [&](size_t i) { return table[i].values != nullptr; },
                         [&](size_t i, const openvdb::Coord& o) { table[i].tile = acc.getValue(o); });
  impl.direction_table = std::move(table);
}

bool build_span_table(Medium::Impl& impl) {
  // Every leaf node of the density's tree marks its cell (as the topology union of the
  // intersector's mask does), and the cells of the 26-neighbour dilation of its active
  // voxels: the neighbour cell at offset δ is reached iff an active voxel lies on the leaf's
  // face, edge or corner toward δ. A voxel's bit in the value mask is x·64 + y·8 + z, so word
  // x holds the (y, z) plane x of the leaf.
  const auto& tree = impl.density->tree();
  openvdb::Coord lo;
  int dim[3];
  size_t cells = 0;
  if (!leaf_box(tree, 8 * Medium::Impl::kMaxLeafTable, lo, dim, cells)) return false;  // 16 MiB of flags
  impl.span_table.assign(cells, 0);
  for (int i = 0; i < 3; ++i) impl.span_dim[i] = dim[i];
  impl.span_lo = lo;
  constexpr uint64_t kAll = ~uint64_t(0), kY0 = 0xFFull, kY7 = 0xFFull << 56, kZ0 = 0x0101010101010101ull,
                     kZ7 = 0x8080808080808080ull;
  for (auto it = tree.cbeginLeaf(); it; ++it) {
    const openvdb::Coord c = (it->origin() >> 3) - lo;
    const auto& mask = it->getValueMask();
    uint64_t any = 0;
    for (openvdb::Index n = 0; n < 8; ++n) any |= mask.template getWord<uint64_t>(n);
    const uint64_t wx[3] = {mask.template getWord<uint64_t>(0), any, mask.template getWord<uint64_t>(7)};
    const uint64_t my[3] = {kY0, kAll, kY7}, mz[3] = {kZ0, kAll, kZ7};
    for (int dx = 0; dx < 3; ++dx)
      for (int dy = 0; dy < 3; ++dy)
        for (int dz = 0; dz < 3; ++dz) {
          const bool self = dx == 1 && dy == 1 && dz == 1;
          if (!self && !(wx[dx] & my[dy] & mz[dz])) continue;
          impl.span_table[cell_index(dim, size_t(c.x() + dx - 1), size_t(c.y() + dy - 1), size_t(c.z() + dz - 1))] = 1;
        }
  }
  return true;
}

class VdbSampler final : public Medium::Sampler {
  using Leaf = openvdb::FloatTree::LeafNodeType;

 public:
  VdbSampler(const Medium::Impl& m, float max_value)
      : VdbSampler(*m.density, m.direction.get(), m.intersector.get(), m.voxel_size, max_value) {
    if (!m.leaf_table.empty()) {
      table_ = m.leaf_table.data();
      if (!m.direction_table.empty()) direction_table_ = m.direction_table.data();
      table_lo_ = m.leaf_lo;
      for (int i = 0; i < 3; ++i) table_dim_[i] = unsigned(m.leaf_dim[i]);
    }
    if (!m.span_table.empty()) {
      span_table_ = m.span_table.data();
      for (int i = 0; i < 3; ++i) span_dim_[i] = m.span_dim[i], span_lo_[i] = m.span_lo[i];
    }
    if (m.boundary) {
      boundary_ = &*m.boundary;
      boundary_falloff_ = m.boundary_falloff;
      file_voxel_ = m.file_voxel;
    }
  }
  VdbSampler(const openvdb::FloatGrid& density, const openvdb::Vec3SGrid* direction, const Intersector* master,
             double voxel_size, float max_value)
      : max_value_(max_value),
        density_(density),
        dacc_(density.getConstAccessor()),
        direction_(direction),
        voxel_size_(voxel_size) {
    if (master) inter_.emplace(*master);
    if (direction_) vacc_ = std::make_unique<openvdb::Vec3SGrid::ConstAccessor>(direction_->getConstAccessor());
    fwd_ = density.transform().baseMap()->getAffineMap()->getMat4();
    inv_ = fwd_.inverse();
    if (direction_) dinv_ = direction_->transform().baseMap()->getAffineMap()->getMat4().inverse();
  }

  openvdb::Vec3d to_index(const dvec3& p) const { return inv_.transform(openvdb::Vec3d(p.x, p.y, p.z)); }

  // BoxSampler's interpolation step: (b − a)·w in double, rounded to float, added to a.
  static float lerp(float a, float b, double w) { return a + float((b - a) * w); }
  // d̄ is a fraction: interpolation and foreign grids can leave [0, 1] (docs/model.md).
  float clamp(float v) const {
    if (!(v > 0.f)) return 0.f;
    return v < max_value_ ? v : max_value_;
  }

  static openvdb::Coord nearest(const openvdb::Vec3d& x) {
    return openvdb::Coord(int(std::floor(x[0] + 0.5)), int(std::floor(x[1] + 0.5)), int(std::floor(x[2] + 0.5)));
  }

  float density(const dvec3& p, bool trilinear, bool& active) override {
    const openvdb::Vec3d x = to_index(p);
    last_p_ = p;
    last_voxel_ = nearest(x);
    float v = 0.f;
    if (!trilinear) {
      active = dacc_.probeValue(last_voxel_, v);
      if (!active) return 0.f;
      return clamp(v);
    }
    // Trilinear: OpenVDB's field, over its full support. The point is sampled wherever any
    // of the 8 voxels of its stencil is active, so the ramp into inactive (zero) voxels
    // beyond a hard edge counts, as in vdb_render and Cycles; all-inactive stencils read 0.
    // Leaf-local: the stencil's values and active bits come straight from the leaf nodes'
    // buffers, and consecutive steps of a ray mostly reuse the previous step's leaves
    // without a tree walk. The arithmetic is BoxSampler's, term for term (bit-identical).
    const openvdb::Coord b(int(std::floor(x[0])), int(std::floor(x[1])), int(std::floor(x[2])));
    const openvdb::Coord origin(b.x() & ~7, b.y() & ~7, b.z() & ~7);
    if (origin != block_origin_ || !block_valid_) {
      block_origin_ = origin;
      block_valid_ = true;
      block_fetched_ = 0;
    }
    const double u = x[0] - b.x(), w1 = x[1] - b.y(), w2 = x[2] - b.z();
    const int ex = (b.x() & 7) == 7, ey = (b.y() & 7) == 7, ez = (b.z() & 7) == 7;
    if (!(ex | ey | ez)) {
      const Leaf* leaf = block_leaf(0);
      if (leaf) {
        const openvdb::Index o = Leaf::coordToOffset(b);
        const auto& mask = leaf->getValueMask();
        active = mask.isOn(o) || mask.isOn(o + 1) || mask.isOn(o + 8) || mask.isOn(o + 9) || mask.isOn(o + 64) ||
                 mask.isOn(o + 65) || mask.isOn(o + 72) || mask.isOn(o + 73);
        if (!active) return 0.f;
        const float* val = block_values_[0];
        const float d000 = val[o], d001 = val[o + 1], d010 = val[o + 8], d011 = val[o + 9], d100 = val[o + 64],
                    d101 = val[o + 65], d110 = val[o + 72], d111 = val[o + 73];
        v = lerp(lerp(lerp(d000, d001, w2), lerp(d010, d011, w2), w1),
                 lerp(lerp(d100, d101, w2), lerp(d110, d111, w2), w1), u);
        return clamp(v);
      }
    }
    // The stencil crosses leaf boundaries (or lies in a tile): each corner from the leaf of
    // the 2×2×2 block of leaves at `origin` it falls in, fetched once per block; corners in
    // no leaf (tiles, background) through the accessor.
    float d[2][2][2];
    active = false;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        for (int k = 0; k < 2; ++k) {
          const openvdb::Coord c = b.offsetBy(i, j, k);
          const int which = ((b.x() & 7) + i > 7) | (((b.y() & 7) + j > 7) << 1) | (((b.z() & 7) + k > 7) << 2);
          const Leaf* leaf = block_leaf(which);
          if (leaf) {
            const openvdb::Index o = Leaf::coordToOffset(c);
            d[i][j][k] = block_values_[which][o];
            active = active || leaf->isValueOn(o);
          } else {
            d[i][j][k] = block_tile_[which];
            active = active || block_tile_on_[which];
          }
        }
    if (!active) return 0.f;
    v = lerp(lerp(lerp(d[0][0][0], d[0][0][1], w2), lerp(d[0][1][0], d[0][1][1], w2), w1),
             lerp(lerp(d[1][0][0], d[1][0][1], w2), lerp(d[1][1][0], d[1][1][1], w2), w1), u);
    return clamp(v);
  }

  dvec3 direction(const dvec3& p, const glm::ivec3& off) override {
    if (!vacc_) return dvec3(0);
    // Density and direction share one transform (checked on load), so the voxel of the
    // last density lookup at p is the one this would compute.
    const openvdb::Coord c = (p == last_p_ ? last_voxel_ : nearest(dinv_.transform(openvdb::Vec3d(p.x, p.y, p.z))))
                                 .offsetBy(off.x, off.y, off.z);
    const openvdb::Vec3s v = direction_value(c);
    const double len = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
    if (!(len > 1e-6) || !std::isfinite(len)) return dvec3(0);
    return dvec3(v[0], v[1], v[2]) / len;
  }

  glm::ivec3 voxel(const dvec3& p) const override {
    const openvdb::Coord c = p == last_p_ ? last_voxel_ : nearest(to_index(p));
    return {c.x(), c.y(), c.z()};
  }

  glm::ivec3 cell(const dvec3& p, double unit_voxels) const override {
    // The cell of p's voxel, as shaft-bake assigns it (bake.cpp cell_of; wraps past 2^31).
    const openvdb::Coord c = nearest(to_index(p));
    auto of = [&](int i) { return int32_t(uint32_t(int64_t(std::floor(double(i) / unit_voxels + 0.5)))); };
    return {of(c.x()), of(c.y()), of(c.z())};
  }

  dvec3 cell_direction(const glm::ivec3& c, double unit_voxels) override {
    if (!vacc_) return dvec3(0);
    const openvdb::Vec3s v = direction_value(nearest(openvdb::Vec3d(c.x, c.y, c.z) * unit_voxels));
    const double len = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
    if (!(len > 1e-6) || !std::isfinite(len)) return dvec3(0);
    return dvec3(v[0], v[1], v[2]) / len;
  }

  double presence(const dvec3& p) const override {
    if (!boundary_) return 1.0;
    // The file's world point: the grid's index (through the scene's placement) times its voxel.
    const openvdb::Vec3d x = to_index(p) * file_voxel_;
    return boundary_->ramp(x[0], x[1], x[2], boundary_falloff_);
  }

  dvec3 voxel_centre(const glm::ivec3& c) const override {
    const openvdb::Vec3d w = fwd_.transform(openvdb::Vec3d(c.x, c.y, c.z));
    return {w[0], w[1], w[2]};
  }

  void spans(const dvec3& o, const dvec3& d, double tmin, double tmax, std::vector<Span>& out) override {
    out.clear();
    if (!(tmax > tmin)) return;
    if (span_table_) return table_spans(o, d, tmin, tmax, out);
    const VdbRay ray(openvdb::Vec3d(o.x, o.y, o.z), openvdb::Vec3d(d.x, d.y, d.z), tmin, tmax);
    if (!inter_ || !inter_->setWorldRay(ray)) return;
    hits_.clear();
    inter_->hits(hits_);
    for (const auto& h : hits_) {
      // Index-ray times → world times: the index ray's unit is one voxel.
      const double a = std::max(tmin, h.t0 * voxel_size_), b = std::min(tmax, h.t1 * voxel_size_);
      if (!(b > a)) continue;
      if (!out.empty() && a <= out.back().t1 + 1e-9 * voxel_size_) {
        out.back().t1 = std::max(out.back().t1, b);
      } else {
        out.push_back({a, b});
      }
    }
  }

  // spans() over the span table: a 3D DDA (Amanatides & Woo 1987) through the cells of
  // 8³ voxels, [8·c, 8·c + 8) per axis in continuous index space like the intersector's
  // leaf boxes, in world t directly (x(t) = inv(o) + t·inv₃ₓ₃(d) is the world ray in index
  // space). Consecutive marked cells make one span. The ends agree with the intersector's
  // up to rounding, which moves no sample: an active sample lies inside a marked cell.
  void table_spans(const dvec3& o, const dvec3& d, double tmin, double tmax, std::vector<Span>& out) const {
    const openvdb::Vec3d e = inv_.transform(openvdb::Vec3d(o.x, o.y, o.z));
    const openvdb::Vec3d v = inv_.transform3x3(openvdb::Vec3d(d.x, d.y, d.z));
    // Clip [tmin, tmax] to the table's box (slabs).
    double t0 = tmin, t1 = tmax;
    for (int i = 0; i < 3; ++i) {
      const double lo = 8.0 * span_lo_[i], hi = 8.0 * (double(span_lo_[i]) + span_dim_[i]);
      if (v[i] == 0.0) {
        if (!(e[i] >= lo && e[i] < hi)) return;
        continue;
      }
      double a = (lo - e[i]) / v[i], b = (hi - e[i]) / v[i];
      if (a > b) std::swap(a, b);
      t0 = std::max(t0, a);
      t1 = std::min(t1, b);
    }
    if (!(t1 > t0)) return;
    // The cell just after the clipped start (a start on a face belongs to the cell ahead),
    // then one face crossing at a time.
    int c[3], step[3];
    double t_next[3], t_delta[3];
    const double tm = t0 + 1e-9 * std::min(t1 - t0, 8.0 * voxel_size_);
    for (int i = 0; i < 3; ++i) {
      const double x = e[i] + tm * v[i];
      c[i] = std::clamp(int(std::floor(x / 8.0)) - span_lo_[i], 0, span_dim_[i] - 1);
      if (v[i] > 0) {
        step[i] = 1;
        t_delta[i] = 8.0 / v[i];
        t_next[i] = (8.0 * (double(span_lo_[i]) + c[i] + 1) - e[i]) / v[i];
      } else if (v[i] < 0) {
        step[i] = -1;
        t_delta[i] = -8.0 / v[i];
        t_next[i] = (8.0 * (double(span_lo_[i]) + c[i]) - e[i]) / v[i];
      } else {
        step[i] = 0;
        t_delta[i] = t_next[i] = std::numeric_limits<double>::infinity();
      }
    }
    const double merge = 1e-9 * voxel_size_;
    double t = t0;
    while (t < t1) {
      const int k = t_next[0] < t_next[1] ? (t_next[0] < t_next[2] ? 0 : 2) : (t_next[1] < t_next[2] ? 1 : 2);
      const double t_exit = std::min(t1, t_next[k]);
      if (t_exit > t && span_table_[(size_t(c[0]) * span_dim_[1] + size_t(c[1])) * span_dim_[2] + size_t(c[2])]) {
        if (!out.empty() && t <= out.back().t1 + merge) out.back().t1 = std::max(out.back().t1, t_exit);
        else out.push_back({t, t_exit});
      }
      t = std::max(t, t_exit);
      c[k] += step[k];
      if (c[k] < 0 || c[k] >= span_dim_[k]) break;
      t_next[k] += t_delta[k];
    }
  }
  const uint8_t* span_table_ = nullptr;
  int span_dim_[3] = {0, 0, 0}, span_lo_[3] = {0, 0, 0};

 private:
  float max_value_;
  const openvdb::FloatGrid& density_;
  openvdb::FloatGrid::ConstAccessor dacc_;
  const openvdb::Vec3SGrid* direction_;
  std::unique_ptr<openvdb::Vec3SGrid::ConstAccessor> vacc_;
  std::optional<Intersector> inter_;  // without a span table only
  double voxel_size_;
  const DomainShape* boundary_ = nullptr;  // the recorded soft boundary, if any
  double boundary_falloff_ = 0, file_voxel_ = 1;
  openvdb::Mat4d fwd_, inv_, dinv_;
  std::vector<VdbRay::TimeSpan> hits_;
  // The 2×2×2 block of leaf nodes at block_origin_ (+8 per axis) of the last trilinear
  // lookup: bit k of block_fetched_ says whether block_[k] (null: no leaf) was looked up.
  const Leaf* block_leaf(int k) {
    if (!(block_fetched_ >> k & 1)) fetch_block(k);
    return block_[k];
  }
  // Out of line: block_leaf's check stays small enough to inline in density().
  __attribute__((noinline)) void fetch_block(int k) {
    const openvdb::Coord origin = block_origin_.offsetBy(k & 1 ? 8 : 0, k & 2 ? 8 : 0, k & 4 ? 8 : 0);
    const Medium::Impl::LeafEntry* e = table_ ? table_entry(origin) : nullptr;
    if (e) {
      block_[k] = e->leaf;
      block_values_[k] = e->values;
      block_tile_[k] = e->tile;
      block_tile_on_[k] = e->tile_on;
    } else {
      block_[k] = dacc_.probeConstLeaf(origin);
      block_values_[k] = block_[k] ? block_[k]->buffer().data() : nullptr;
      // No leaf: one value and one active state over the whole 8³ block (a tile or the
      // background), read once.
      if (!block_[k]) block_tile_on_[k] = dacc_.probeValue(origin, block_tile_[k]);
    }
    block_fetched_ |= 1u << k;
  }
  // The medium's leaf-table entry of the cell at `origin` (a multiple of 8), null outside the
  // table (unsigned wrap-around rejects both sides of its box).
  const Medium::Impl::LeafEntry* table_entry(const openvdb::Coord& origin) const {
    const size_t i = table_cell(origin);
    return i == kNoCell ? nullptr : &table_[i];
  }
  // The index in the medium's tables of the leaf cell holding voxel c; kNoCell outside the
  // tables' box (unsigned wrap-around rejects both sides of it).
  static constexpr size_t kNoCell = ~size_t(0);
  size_t table_cell(const openvdb::Coord& c) const {
    const unsigned i = unsigned((c.x() >> 3) - table_lo_.x()), j = unsigned((c.y() >> 3) - table_lo_.y()),
                   k = unsigned((c.z() >> 3) - table_lo_.z());
    if (i >= table_dim_[0] || j >= table_dim_[1] || k >= table_dim_[2]) return kNoCell;
    return (size_t(i) * table_dim_[1] + j) * table_dim_[2] + k;
  }
  // The direction grid's value at voxel c: from the direction table inside its box, else
  // through the accessor (the same value either way).
  openvdb::Vec3s direction_value(const openvdb::Coord& c) {
    const size_t i = direction_table_ ? table_cell(c) : kNoCell;
    if (i == kNoCell) return vacc_->getValue(c);
    const Medium::Impl::DirectionEntry& e = direction_table_[i];
    return e.values ? e.values[openvdb::Vec3STree::LeafNodeType::coordToOffset(c)] : e.tile;
  }
  const Medium::Impl::LeafEntry* table_ = nullptr;
  const Medium::Impl::DirectionEntry* direction_table_ = nullptr;
  openvdb::Coord table_lo_;
  unsigned table_dim_[3] = {0, 0, 0};
  const Leaf* block_[8] = {};
  const float* block_values_[8] = {};  // block_[k]'s voxel values (loaded: no delayed loading)
  float block_tile_[8] = {};           // where block_[k] is null: the tile's (or background) value
  bool block_tile_on_[8] = {};         // and whether that tile is active
  unsigned block_fetched_ = 0;
  openvdb::Coord block_origin_;
  bool block_valid_ = false;
  dvec3 last_p_{std::numeric_limits<double>::quiet_NaN()};
  openvdb::Coord last_voxel_;
};

}  // namespace

std::unique_ptr<Medium::Sampler> Medium::make_sampler(float max_value) const {
  return std::make_unique<VdbSampler>(*impl_, max_value);
}

double estimate_grid_memory(const VolumeDesc& desc, bool need_direction) {
  double bytes = 0;
  bool unknown = false;
  for (const GridInfo& g : read_grid_infos(desc.path)) {
    if (g.name != desc.density_grid && !(need_direction && g.name == desc.direction_grid)) continue;
    const double value_bytes = g.name == desc.density_grid ? 4.0 : 12.0;
    if (g.mem_bytes > 0)
      bytes += double(g.mem_bytes);
    else if (g.active_voxels > 0)
      bytes += 2.0 * double(g.active_voxels) * value_bytes;  // leaf nodes at least half full
    else
      unknown = true;
  }
  std::error_code ec;
  if (unknown) bytes = std::max(bytes, 4.0 * double(std::filesystem::file_size(desc.path, ec)));
  return bytes;
}

std::string grid_report(const std::string& path) {
  openvdb::io::File file = open_vdb(path);  // the structural checks, as in Medium
  openvdb::GridPtrVecPtr grids;
  try {
    grids = file.getGrids();
    file.close();
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read the .vdb file (" + e.what() + ")");
  }
  std::ostringstream os;
  os << path << ": " << grids->size() << " grid(s)\n";
  for (const auto& g : *grids) {
    const openvdb::CoordBBox box = g->evalActiveVoxelBoundingBox();
    os << "  " << g->getName() << "  type=" << g->valueType() << "  class=" << openvdb::GridBase::gridClassToString(g->getGridClass())
       << "  active=" << g->activeVoxelCount() << "  voxel=" << g->voxelSize()[0];
    if (!box.empty()) {
      const auto lo = g->indexToWorld(box.min().asVec3d() - openvdb::Vec3d(0.5));
      const auto hi = g->indexToWorld(box.max().asVec3d() + openvdb::Vec3d(0.5));
      os << "  index=[" << box.min() << " .. " << box.max() << "]  world=[" << lo << " .. " << hi << "]";
    } else {
      os << "  (empty)";
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace shaft
