// Loading the dust grids (docs/model.md "Grids written by shaft-bake"): the checks, the
// concurrent reads and the value scans; the tables are medium_tables.cpp, the lookups
// medium_sampler.cpp. The only files of shaft-render that include OpenVDB (it compiles slowly).
#include "shaft/render/medium.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <optional>
#include <sstream>

#include <openvdb/openvdb.h>
#include <openvdb/tools/Morphology.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_group.h>

#include "medium_impl.h"
#include "shaft/core/error.h"
#include "shaft/core/math.h"
#include "shaft/io/vdb_io.h"
#include "shaft/render/load_region.h"

namespace shaft {
namespace {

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

std::string vec_text(const openvdb::Vec3d& v) { return shaft::vec_text(v[0], v[1], v[2]); }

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

// The velocity grid (motion blur), placed as the volume is: positions by the scene's scale
// and translation, velocities by its scale. Null when the file holds no such grid.
openvdb::Vec3SGrid::Ptr read_velocity(openvdb::io::File& file, const VolumeDesc& d) {
  if (d.velocity_grid.empty() || !file.hasGrid(d.velocity_grid)) return nullptr;
  const openvdb::GridBase::Ptr base = file.readGrid(d.velocity_grid);
  openvdb::Vec3SGrid::Ptr v = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base);
  if (!v)
    throw InputError(d.path + ": grid \"" + d.velocity_grid + "\": expected a Vec3SGrid of velocities, found " +
                     base->valueType() + " grid");
  v->setTransform(place(v->transform(), d, d.velocity_grid));
  for (auto it = v->beginValueAll(); it; ++it) {
    const openvdb::Vec3s u = it.getValue();
    if (!std::isfinite(u[0]) || !std::isfinite(u[1]) || !std::isfinite(u[2]))
      throw InputError(d.path + ": grid \"" + d.velocity_grid + "\": a non-finite velocity");
    if (d.scale != 1.0) it.setValue(u * float(d.scale));
  }
  return v;
}

std::string coord_text(const openvdb::Coord& c) {
  return "(" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " + std::to_string(c.z()) + ")";
}

// A leaf's active values from its buffer: block(values, n) on a fully active leaf, one(value,
// 1) on each active value of the others.
template <class Leaf, class Block, class One>
void for_leaf_values(const Leaf& leaf, Block&& block, One&& one) {
  if (leaf.buffer().empty()) return;  // a leaf a clipped load skipped
  const auto* v = leaf.buffer().data();
  const auto& mask = leaf.getValueMask();
  if (mask.isOn()) {
    block(v, size_t(Leaf::SIZE));
  } else {
    for (auto m = mask.beginOn(); m; ++m) one(v[m.pos()], 1);
  }
}

// A tree's active tiles above the leaves: one(value, voxel count).
template <class Tree, class One>
void for_each_active_tile(const Tree& tree, One&& one) {
  auto tiles = tree.cbeginValueOn();
  tiles.setMaxDepth(Tree::ValueOnCIter::LEAF_DEPTH - 1);  // above the leaves' voxels
  for (; tiles; ++tiles) one(*tiles, tiles.getVoxelCount());
}

// The active values of a tree, leaf by leaf from the leaves' buffers, then its active
// tiles. Far cheaper than a value iterator; the order differs, which no caller sees.
template <class Tree, class Block, class One>
void for_each_active_value(const Tree& tree, Block&& block, One&& one) {
  for (auto it = tree.cbeginLeaf(); it; ++it) for_leaf_values(*it, block, one);
  for_each_active_tile(tree, one);
}

bool finite_bits(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  return (b & 0x7f800000u) != 0x7f800000u;
}

// The range, the count of values outside [0, 1] and whether any is NaN or Inf, of a run of
// active density values: eight independent lanes over a full leaf (a multiple of 8 values),
// no loop-carried dependency between neighbouring values. Merges exactly in any order.
struct DensityScan {
  static constexpr int L = 8;
  float lo[L], hi[L];
  uint64_t outside[L] = {};
  uint32_t bad = 0;
  DensityScan() {
    for (int k = 0; k < L; ++k) lo[k] = std::numeric_limits<float>::infinity(), hi[k] = -lo[k];
  }
  void one(float v, uint64_t count) {
    bad |= uint32_t(!finite_bits(v));
    lo[0] = v < lo[0] ? v : lo[0];
    hi[0] = v > hi[0] ? v : hi[0];
    outside[0] += (v < 0.f || v > 1.f) ? count : 0;
  }
  void block(const float* v, size_t n) {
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
  }
  void leaf(const openvdb::FloatTree::LeafNodeType& leaf) {
    for_leaf_values(leaf, [this](const float* v, size_t n) { block(v, n); }, [this](float v, uint64_t c) { one(v, c); });
  }
  void join_lane(int k) {  // lane k into lane 0
    lo[0] = std::min(lo[0], lo[k]);
    hi[0] = std::max(hi[0], hi[k]);
    outside[0] += outside[k];
  }
  void join(const DensityScan& o) {
    bad |= o.bad;
    for (int k = 0; k < L; ++k) {
      lo[k] = std::min(lo[k], o.lo[k]);
      hi[k] = std::max(hi[k], o.hi[k]);
      outside[k] += o.outside[k];
    }
  }
};

// One pass over the active density values: range, voxels outside [0, 1], no NaN or Inf. The
// leaves in parallel (a 1e9-voxel grid holds 4 GB of them), then the active tiles.
void scan_density(const openvdb::FloatGrid& g, const VolumeDesc& d, MediumInfo& info) {
  const std::string where = d.path + ": grid \"" + d.density_grid + "\": ";
  if (!std::isfinite(g.background()))
    throw InputError(where + "non-finite background value; expected d̄ in [0, 1]");
  std::vector<const openvdb::FloatTree::LeafNodeType*> leaves;
  leaves.reserve(g.tree().leafCount());
  g.tree().getNodes(leaves);
  DensityScan scan = tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, leaves.size(), 256), DensityScan(),
      [&](const tbb::blocked_range<size_t>& r, DensityScan s) {
        for (size_t i = r.begin(); i < r.end(); ++i) s.leaf(*leaves[i]);
        return s;
      },
      [](DensityScan a, const DensityScan& b) {
        a.join(b);
        return a;
      });
  for_each_active_tile(g.tree(), [&](float v, uint64_t count) { scan.one(v, count); });
  if (scan.bad)  // the first one in the tree's order names the voxel
    for (auto it = g.cbeginValueOn(); it; ++it)
      if (!std::isfinite(*it))
        throw InputError(where + "non-finite value (" + std::to_string(*it) + ") at voxel " +
                         coord_text(it.getCoord()) + "; expected d̄ in [0, 1]");
  for (int k = 1; k < DensityScan::L; ++k) scan.join_lane(k);
  info.out_of_range += scan.outside[0];
  // + 0: a −0 among the values reads as 0 whichever lane saw it first.
  info.value_min = double(scan.lo[0]) + 0.0;
  info.value_max = double(scan.hi[0]) + 0.0;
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

// An octahedral direction grid (direction.store octahedral): an Int32Grid that says so.
openvdb::Int32Grid::Ptr octahedral_grid(const openvdb::GridBase::Ptr& base, const VolumeDesc& d) {
  auto codes = openvdb::gridPtrCast<openvdb::Int32Grid>(base);
  const auto store = base->getMetadata<openvdb::StringMetadata>("shaft:direction_store");
  if (!codes || !store || store->value() != octahedral::store_name())
    throw InputError(d.path + ": grid \"" + d.direction_grid + "\": expected a Vec3SGrid, found " + base->valueType() +
                     " grid (octahedral directions: an Int32Grid with metadata shaft:direction_store = \"" +
                     octahedral::store_name() + "\")");
  return codes;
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

// The particle cell of grid g as MediumInfo counts it (unit_voxels, in voxels of the file's
// own transform, so that volume.scale scales both alike; trilinear_field); returns the
// recorded unit (0: none).
double read_particle_cell(const openvdb::GridBase& g, const openvdb::MetaMap* file_meta, MediumInfo& info) {
  const double unit = recorded_unit(g, file_meta);
  if (unit > 0) info.unit_voxels = unit / g.voxelSize()[0];
  if (const auto f = g.getMetadata<openvdb::StringMetadata>("shaft:particle_field"))
    info.trilinear_field = f->value() == "trilinear";
  return unit;
}

// The clipped load's test for grid g (its transform, metadata and topology read): a leaf is
// read when its box, placed as the scene places the volume, lies within the region's pad
// plus `extra` of the region. Null (read every leaf) for a transform the checks refuse later.
BufferedVdb::LeafKeep leaf_keep(const openvdb::GridBase& g, const VolumeDesc& d, const LoadRegion& region,
                                const openvdb::MetaMap* file_meta, double extra) {
  const openvdb::math::Transform& xf0 = g.transform();
  if (!xf0.isLinear() || !xf0.hasUniformScale()) return nullptr;
  const openvdb::math::Transform::Ptr xf = place(xf0, d, g.getName());
  MediumInfo info;  // what the pad depends on
  info.voxel_size = xf->voxelSize()[0];
  read_particle_cell(g, file_meta, info);
  IndexToWorld m;
  const openvdb::Vec3d o = xf->indexToWorld(openvdb::Vec3d(0));
  for (int j = 0; j < 3; ++j) {
    const openvdb::Vec3d c = xf->indexToWorld(openvdb::Vec3d(j == 0, j == 1, j == 2)) - o;
    for (int i = 0; i < 3; ++i) m.m[i][j] = c[i];
  }
  m.t = dvec3(o[0], o[1], o[2]);
  auto test = std::make_shared<LeafTest>(region, m, region.pad(info) + extra);
  if (region.before_read && g.getName() == d.density_grid)
    if (const auto* f = dynamic_cast<const openvdb::FloatGrid*>(&g)) {  // a first pass counts the leaves read
      uint64_t read = 0;
      for (auto it = f->tree().cbeginLeaf(); it; ++it) read += (*test)(it->origin().x(), it->origin().y(), it->origin().z());
      region.before_read(read, f->tree().leafCount());
    }
  return [test](const openvdb::Coord& c) { return (*test)(c.x(), c.y(), c.z()); };
}

// The largest speed of a velocity grid (its active values and background), world units/s.
double max_speed(const openvdb::Vec3SGrid& v) {
  double top = v.background().length();
  for (auto it = v.cbeginValueOn(); it; ++it) top = std::max(top, double(it->length()));
  return top;
}

}  // namespace

using medium_detail::build_direction_table;
using medium_detail::build_leaf_table;
using medium_detail::build_span_table;

// Out of memory anywhere in the load (a read, a scan, a table): a RuntimeFailure naming the
// file, the half-built grids already released.
Medium::Medium(const VolumeDesc& desc, bool need_direction, bool need_velocity, const LoadRegion* region) try
    : impl_(std::make_unique<Impl>()) {
  static std::atomic<uint64_t> count{0};
  serial_ = ++count;
  // open_vdb bounds-checks the header and grid descriptors before OpenVDB parses them (a
  // missing, truncated or corrupted file is an InputError, never a crash or a hang).
  openvdb::io::File file = open_vdb(desc.path);
  // The grids are parsed through BufferedVdb (no system calls per leaf node); a grid it
  // leaves to File (an instance, a shared name) goes through `file`.
  const BufferedVdb buffered(desc.path);
  // The direction grid is read only when the model reads it (the I_s term): the physical
  // model and model.is_gain=0 never look at it, and it holds three times the density's bytes.
  // The two grids are read concurrently: the direction grid as a TBB task (a second core when --threads allows one; with one thread it runs
  // in turn at the wait). Every error is kept and rethrown after both reads in the order of
  // a serial load: the density's first.
  tbb::task_group group;
  try {
    const openvdb::MetaMap::Ptr file_meta = file.getMetadata();
    // A clipped load: moving dust is read where it moves from (the velocity grid first).
    BufferedVdb::LeafClip clip;
    BufferedVdb::LeafCount dcount, vcount;
    if (region) {
      if (need_velocity) impl_->velocity = read_velocity(file, desc);
      const double extra = impl_->velocity ? max_speed(*impl_->velocity) * region->motion_seconds() : 0.0;
      clip = [&desc, region, meta = file_meta.get(), extra](const openvdb::GridBase& g) {
        return leaf_keep(g, desc, *region, meta, extra);
      };
    }
    info_.direction_in_file = file.hasGrid(desc.direction_grid);
    const bool has_direction = need_direction && info_.direction_in_file;
    openvdb::GridBase::Ptr dbase, vbase;
    std::exception_ptr derr, verr;
    if (has_direction)
      group.run([&] {
        try {
          vbase = buffered.read_grid(desc.direction_grid, clip, vcount);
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
      if (file.hasGrid(desc.density_grid)) dbase = buffered.read_grid(desc.density_grid, clip, dcount);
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
      if (!impl_->direction) impl_->direction_codes = octahedral_grid(vbase, desc);
    } else if (need_direction) {
      impl_->hashed = read_hashed_directions(*impl_->density, desc.path + ": grid \"" + desc.density_grid + "\"");
      if (!impl_->hashed)
        throw InputError(desc.path + ": no grid named \"" + desc.direction_grid +
                         "\" (needed by the I_s term; set model.is_gain=0 to render without it) and no hashed " +
                         "directions recorded on grid \"" + desc.density_grid + "\"; the file holds " + type_list(file));
    }
    if (region && dcount.total > 0) {
      info_.leaves_read = dcount.read;
      info_.leaves_total = dcount.total;
      info_.clipped_to = region->what();
    }
    const double unit = read_particle_cell(*impl_->density, file_meta.get(), info_);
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
    if (need_velocity && !region) impl_->velocity = read_velocity(file, desc);
  } catch (const openvdb::Exception& e) {
    throw InputError(desc.path + ": cannot read grids (" + e.what() + ")");
  }
  file.close();

  auto& dg = *impl_->density;
  if (impl_->direction) check_same_transform(dg, *impl_->direction, desc);
  if (impl_->direction_codes) check_same_transform(dg, *impl_->direction_codes, desc);
  dg.setTransform(place(dg.transform(), desc, desc.density_grid));
  if (impl_->direction)
    impl_->direction->setTransform(place(impl_->direction->transform(), desc, desc.direction_grid));
  if (impl_->direction_codes)
    impl_->direction_codes->setTransform(place(impl_->direction_codes->transform(), desc, desc.direction_grid));
  impl_->voxel_size = dg.voxelSize()[0];
  if (!(impl_->voxel_size > 0) || !std::isfinite(impl_->voxel_size))
    throw InputError(desc.path + ": grid \"" + desc.density_grid + "\": voxel size is not positive");

  info_.path = desc.path;
  info_.density_grid = desc.density_grid;
  info_.direction_grid = desc.direction_grid;
  info_.has_direction = impl_->direction || impl_->direction_codes || impl_->hashed;
  info_.direction_store = impl_->direction ? "grid" : impl_->direction_codes ? "octahedral" : impl_->hashed ? "hashed" : "";
  info_.has_velocity = bool(impl_->velocity);
  if (impl_->boundary) info_.boundary_falloff = impl_->boundary_falloff * impl_->voxel_size / impl_->file_voxel;
  info_.voxel_size = impl_->voxel_size;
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
  info_.density_bytes = double(dg.memUsage());
  info_.direction_bytes = impl_->direction         ? double(impl_->direction->memUsage())
                          : impl_->direction_codes ? double(impl_->direction_codes->memUsage())
                                                   : 0.0;
  info_.table_bytes = double(impl_->leaf_table.capacity() * sizeof(Impl::LeafEntry) +
                             impl_->direction_table.capacity() * sizeof(Impl::DirectionEntry) +
                             impl_->span_table.capacity()) +
                      (impl_->span_mask ? double(impl_->span_mask->memUsage()) : 0.0);
} catch (const std::bad_alloc&) {
  throw RuntimeFailure(desc.path + ": out of memory loading grid \"" + desc.density_grid + "\"" +
                       (need_direction ? " and grid \"" + desc.direction_grid + "\"" : std::string()) +
                       "; use a coarser grid, a model that reads less (the physical model does not read "
                       "directions) or raise the memory limit");
}

Medium::~Medium() = default;

Medium::Impl::~Impl() {
  if (std::uncaught_exceptions() == 0) return;  // the trees' own (parallel) clear
  intersector.reset();
  for (openvdb::GridBase* g : {static_cast<openvdb::GridBase*>(density.get()), static_cast<openvdb::GridBase*>(direction.get()),
                               static_cast<openvdb::GridBase*>(direction_codes.get())})
    if (g) release_tree_serially(*g);
  if (span_mask) span_mask->tree().root().clear();
}

void Medium::for_each_leaf_box(const std::function<void(const dvec3& lo, const dvec3& hi)>& f) const {
  const openvdb::FloatGrid& g = *impl_->density;
  for (auto it = g.tree().cbeginLeaf(); it; ++it) {
    const openvdb::Vec3d o = it->origin().asVec3d() - openvdb::Vec3d(0.5);
    dvec3 lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
    for (int i = 0; i < 8; ++i) {
      const openvdb::Vec3d w = g.indexToWorld(o + openvdb::Vec3d(i & 1 ? 8 : 0, i & 2 ? 8 : 0, i & 4 ? 8 : 0));
      for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], w[k]), hi[k] = std::max(hi[k], w[k]);
    }
    f(lo, hi);
  }
}

double estimate_grid_memory(const VolumeDesc& desc, bool need_direction, bool need_velocity) {
  double bytes = 0;
  bool unknown = false;
  for (const GridInfo& g : read_grid_infos(desc.path)) {
    if (g.name != desc.density_grid && !(need_direction && g.name == desc.direction_grid) &&
        !(need_velocity && !desc.velocity_grid.empty() && g.name == desc.velocity_grid))
      continue;
    const double value_bytes = g.name == desc.density_grid ? 4.0 : 12.0;
    if (g.mem_bytes > 0)  // active tiles become voxels on loading: every active value is stored
      bytes += std::max(double(g.mem_bytes), double(g.active_voxels) * value_bytes);
    else if (g.active_voxels > 0)
      bytes += 2.0 * double(g.active_voxels) * value_bytes;  // leaf nodes at least half full
    else
      unknown = true;
  }
  std::error_code ec;
  if (unknown) bytes = std::max(bytes, 4.0 * double(std::filesystem::file_size(desc.path, ec)));
  return bytes;
}

}  // namespace shaft
