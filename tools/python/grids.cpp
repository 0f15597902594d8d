// shaft.Grids: the density and direction grids of a bake, a .vdb file or numpy arrays.
#include <array>
#include <cmath>
#include <memory>
#include <optional>

#include <openvdb/tools/Dense.h>
#include <openvdb/tree/LeafManager.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "common.h"
#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/core/output_file.h"
#include "shaft/core/version.h"
#include "shaft/io/vdb_io.h"

namespace shaft::python {
namespace {

struct Grids {
  BakedGrids grids;               // density, direction (may be null); stats when baked
  std::optional<Recipe> recipe;   // set when baked: written as shaft-bake writes it
  openvdb::MetaMap file_meta;     // read or from_numpy: the file-level metadata to write
  std::string source;             // where they came from, for messages and repr
};

std::string index_text(const std::vector<py::ssize_t>& idx) {
  std::string s = "[";
  for (size_t i = 0; i < idx.size(); ++i) s += (i ? ", " : "") + std::to_string(idx[i]);
  return s + "]";
}

// A numpy array argument: float32 or float64 (native byte order), C-contiguous, of the
// expected rank (and trailing dimension), every value finite.
py::array checked_array(const py::handle& obj, const std::string& name, int rank, py::ssize_t last_dim) {
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(name + ": expected a numpy array, found " +
                         py::str(py::type::handle_of(obj).attr("__name__")).cast<std::string>());
  py::array a = py::reinterpret_borrow<py::array>(obj);
  const bool f32 = a.dtype().equal(py::dtype::of<float>()), f64 = a.dtype().equal(py::dtype::of<double>());
  if (!f32 && !f64)
    raise_input_error(name + ": expected dtype float32 or float64 (native byte order), found " +
                      py::str(a.dtype()).cast<std::string>());
  if (a.ndim() != rank || (last_dim > 0 && a.shape(rank - 1) != last_dim)) {
    std::string shape = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape(i));
    shape += a.ndim() == 1 ? ",)" : ")";
    raise_input_error(name + ": expected a " + std::to_string(rank) + "-dimensional array" +
                      (last_dim > 0 ? " of shape (nx, ny, nz, 3)" : " of shape (nx, ny, nz)") + ", found shape " +
                      shape);
  }
  for (int i = 0; i < rank; ++i)
    if (a.shape(i) < 1 || a.shape(i) > (py::ssize_t(1) << 20))
      raise_input_error(name + ": dimension " + std::to_string(i) + " is " + std::to_string(a.shape(i)) +
                        ": expected 1 to 2^20 voxels");
  if (!(a.flags() & py::array::c_style))
    raise_input_error(name + ": expected a C-contiguous array (numpy.ascontiguousarray(" + name + "))");
  const py::ssize_t n = a.size();
  auto first_bad = [&](auto* p) -> py::ssize_t {
    for (py::ssize_t i = 0; i < n; ++i)
      if (!std::isfinite(p[i])) return i;
    return -1;
  };
  const py::ssize_t bad = f32 ? first_bad(static_cast<const float*>(a.data())) : first_bad(static_cast<const double*>(a.data()));
  if (bad >= 0) {
    std::vector<py::ssize_t> idx(static_cast<size_t>(rank), 0);
    py::ssize_t r = bad;
    for (int i = rank - 1; i >= 0; --i) {
      idx[size_t(i)] = r % a.shape(i);
      r /= a.shape(i);
    }
    const double v = f32 ? double(static_cast<const float*>(a.data())[bad]) : static_cast<const double*>(a.data())[bad];
    raise_input_error(name + index_text(idx) + " = " + (std::isnan(v) ? "nan" : v > 0 ? "inf" : "-inf") +
                      ": expected finite values");
  }
  return a;
}

double positive_number(const py::handle& v, const std::string& name) {
  if (!py::isinstance<py::float_>(v) && !(py::isinstance<py::int_>(v) && !py::isinstance<py::bool_>(v)))
    throw py::type_error(name + ": expected a number, found " +
                         py::str(py::type::handle_of(v).attr("__name__")).cast<std::string>());
  const double x = v.cast<double>();
  if (!(x > 0) || !std::isfinite(x))
    raise_input_error(name + " " + py::str(v).cast<std::string>() + ": expected a positive, finite number of world units");
  return x;
}

std::array<double, 3> vec3_arg(const py::handle& v, const std::string& name) {
  std::array<double, 3> out{};
  py::sequence s;
  try {
    s = py::reinterpret_borrow<py::sequence>(v);
    if (!py::isinstance<py::sequence>(v) || py::len(s) != 3) throw py::type_error("");
    for (int i = 0; i < 3; ++i) out[size_t(i)] = s[size_t(i)].cast<double>();
  } catch (const py::cast_error&) {
    throw py::type_error(name + ": expected three numbers (x, y, z)");
  } catch (const py::type_error&) {
    throw py::type_error(name + ": expected three numbers (x, y, z)");
  }
  for (double x : out)
    if (!std::isfinite(x)) raise_input_error(name + ": expected three finite numbers, found " + py::str(v).cast<std::string>());
  return out;
}

template <class T>
openvdb::FloatGrid::Ptr density_from(const T* data, const openvdb::CoordBBox& box) {
  openvdb::tools::Dense<T> dense(box, const_cast<T*>(data));
  auto grid = openvdb::FloatGrid::create(0.f);
  openvdb::tools::copyFromDense(dense, *grid, T(0));  // zeros stay inactive background
  return grid;
}

template <class T>
void fill_direction(openvdb::Vec3SGrid& grid, const T* data, const openvdb::CoordBBox& box) {
  const openvdb::Coord dim = box.dim();
  openvdb::tree::LeafManager<openvdb::Vec3STree> leaves(grid.tree());
  leaves.foreach([&](openvdb::Vec3STree::LeafNodeType& leaf, size_t) {
    for (auto it = leaf.beginValueOn(); it; ++it) {
      const openvdb::Coord c = it.getCoord();
      const size_t i = (size_t(c.x()) * size_t(dim.y()) + size_t(c.y())) * size_t(dim.z()) + size_t(c.z());
      it.setValue(openvdb::Vec3s(float(data[3 * i]), float(data[3 * i + 1]), float(data[3 * i + 2])));
    }
  });
}

template <class T>
void check_unit(const T* data, const py::array& a) {
  const py::ssize_t n = a.size() / 3;
  for (py::ssize_t i = 0; i < n; ++i) {
    const double x = data[3 * i], y = data[3 * i + 1], z = data[3 * i + 2];
    const double len = std::sqrt(x * x + y * y + z * z);
    if (len == 0 || std::fabs(len - 1) <= 1e-3) continue;
    py::ssize_t r = i;
    std::vector<py::ssize_t> idx(3);
    for (int d = 2; d >= 0; --d) {
      idx[size_t(d)] = r % a.shape(d);
      r /= a.shape(d);
    }
    raise_input_error("direction" + index_text(idx) + " has length " + std::to_string(len) +
                      ": expected unit vectors (or 0 where there is none)");
  }
}

Grids from_numpy(const py::handle& density_obj, const py::handle& direction_obj, const py::handle& voxel_size_obj,
                 const py::handle& origin_obj, const py::handle& unit_obj, const std::string& density_name,
                 const std::string& direction_name) {
  const py::array d = checked_array(density_obj, "density", 3, 0);
  std::optional<py::array> v;
  if (!direction_obj.is_none()) {
    v = checked_array(direction_obj, "direction", 4, 3);
    for (int i = 0; i < 3; ++i)
      if (v->shape(i) != d.shape(i))
        raise_input_error("direction: shape (" + std::to_string(v->shape(0)) + ", " + std::to_string(v->shape(1)) +
                          ", " + std::to_string(v->shape(2)) + ", 3) does not match density's (" +
                          std::to_string(d.shape(0)) + ", " + std::to_string(d.shape(1)) + ", " +
                          std::to_string(d.shape(2)) + ")");
    if (v->dtype().equal(py::dtype::of<float>())) check_unit(static_cast<const float*>(v->data()), *v);
    else check_unit(static_cast<const double*>(v->data()), *v);
  }
  const double vs = positive_number(voxel_size_obj, "voxel_size");
  const std::array<double, 3> origin = vec3_arg(origin_obj, "origin");
  const double unit = unit_obj.is_none() ? 0.0 : positive_number(unit_obj, "unit");
  if (density_name.empty() || direction_name.empty() || density_name == direction_name)
    raise_input_error("density_name, direction_name: expected two different, non-empty names");
  const openvdb::CoordBBox box(openvdb::Coord(0), openvdb::Coord(int(d.shape(0)) - 1, int(d.shape(1)) - 1,
                                                                 int(d.shape(2)) - 1));
  // The grids' memory, at worst every voxel active: 4 (density) + 12 (direction) bytes each.
  check_memory(double(d.size()) * (v ? 16.0 : 4.0) * 1.1, 0, "shaft.Grids.from_numpy: the grids", "use smaller arrays");
  Grids g;
  // Everything of Python read before the GIL is released.
  const bool d32 = d.dtype().equal(py::dtype::of<float>()), v32 = v && v->dtype().equal(py::dtype::of<float>());
  const void* d_data = d.data();
  const void* v_data = v ? v->data() : nullptr;
  {
    py::gil_scoped_release release;
    auto transform = openvdb::math::Transform::createLinearTransform(vs);
    transform->postTranslate(openvdb::Vec3d(origin[0], origin[1], origin[2]));
    g.grids.density = d32 ? density_from(static_cast<const float*>(d_data), box)
                          : density_from(static_cast<const double*>(d_data), box);
    g.grids.density->setTransform(transform);
    g.grids.density->setName(density_name);
    g.grids.density->setGridClass(openvdb::GRID_FOG_VOLUME);
    if (unit > 0) g.grids.density->insertMeta("shaft:unit", openvdb::DoubleMetadata(unit));
    if (v) {
      auto dir = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.f));
      dir->tree().topologyUnion(g.grids.density->tree());
      if (v32) fill_direction(*dir, static_cast<const float*>(v_data), box);
      else fill_direction(*dir, static_cast<const double*>(v_data), box);
      dir->setTransform(transform->copy());
      dir->setName(direction_name);
      dir->setGridClass(openvdb::GRID_UNKNOWN);
      dir->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
      if (unit > 0) dir->insertMeta("shaft:unit", openvdb::DoubleMetadata(unit));
      g.grids.direction = dir;
    }
  }
  g.file_meta.insertMeta("creator", openvdb::StringMetadata("shaft (python) " + version()));
  g.file_meta.insertMeta("shaft:libraries", openvdb::StringMetadata(library_versions()));
  g.source = "(numpy arrays)";
  if (g.grids.density->activeVoxelCount() == 0)
    raise_input_error("density: every value is 0: no active voxel (nothing would render)");
  return g;
}

Grids read(const std::string& path, const std::string& density_name, const std::optional<std::string>& direction_name) {
  Grids g;
  py::gil_scoped_release release;
  openvdb::io::File file = open_vdb(path);
  const bool has_direction = direction_name && file.hasGrid(*direction_name);
  if (file.getMetadata()) g.file_meta = *file.getMetadata();
  file.close();
  g.grids.density = read_float_grid(path, density_name);
  if (has_direction) {
    const BufferedVdb buffered(path);
    openvdb::GridBase::Ptr base = buffered.read_grid(*direction_name);
    if (!base) {
      openvdb::io::File second = open_vdb(path);
      base = second.readGrid(*direction_name);
      second.close();
    }
    g.grids.direction = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base);
    const auto store = base->getMetadata<openvdb::StringMetadata>("shaft:direction_store");
    if (!g.grids.direction && store && store->value() == octahedral::store_name())
      g.grids.direction_octahedral = openvdb::gridPtrCast<openvdb::Int32Grid>(base);
    if (!g.grids.direction && !g.grids.direction_octahedral)
      throw InputError(path + ": grid \"" + *direction_name + "\": expected a Vec3SGrid, found " + base->valueType() +
                       " grid");
  } else {
    g.grids.hashed = read_hashed_directions(*g.grids.density, path + ": grid \"" + density_name + "\"");
  }
  g.source = path;
  return g;
}

openvdb::CoordBBox bbox_arg(const Grids& g, const py::handle& bbox) {
  if (bbox.is_none()) return g.grids.density->evalActiveVoxelBoundingBox();
  std::array<int, 6> c{};
  try {
    auto outer = bbox.cast<py::sequence>();
    if (py::len(outer) != 2) throw py::cast_error();
    for (int i = 0; i < 2; ++i) {
      auto inner = outer[size_t(i)].cast<py::sequence>();
      if (py::len(inner) != 3) throw py::cast_error();
      for (int k = 0; k < 3; ++k) c[size_t(3 * i + k)] = inner[size_t(k)].cast<int>();
    }
  } catch (const py::cast_error&) {
    throw py::type_error("bbox: expected ((i0, j0, k0), (i1, j1, k1)), inclusive voxel indices");
  }
  for (int k = 0; k < 3; ++k)
    if (c[size_t(3 + k)] < c[size_t(k)])
      raise_input_error("bbox: (" + std::to_string(c[3]) + ", " + std::to_string(c[4]) + ", " + std::to_string(c[5]) +
                        ") is below (" + std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " +
                        std::to_string(c[2]) + "): expected ((i0, j0, k0), (i1, j1, k1)) with i1 >= i0, ...");
  return openvdb::CoordBBox(openvdb::Coord(c[0], c[1], c[2]), openvdb::Coord(c[3], c[4], c[5]));
}

bool has_directions(const Grids& g) { return g.grids.direction || g.grids.direction_octahedral || g.grids.hashed; }

// Compact directions as the renderer reads them (docs/bake.md "Stored directions"): hashed
// ones at the active density voxels, octahedral codes decoded; zero elsewhere.
void fill_compact(const Grids& g, const openvdb::CoordBBox& box, float* data) {
  const auto dacc = g.grids.density->getConstAccessor();
  std::optional<openvdb::Int32Grid::ConstAccessor> cacc;
  if (g.grids.direction_octahedral) cacc.emplace(g.grids.direction_octahedral->getConstAccessor());
  size_t n = 0;
  for (int x = box.min().x(); x <= box.max().x(); ++x)
    for (int y = box.min().y(); y <= box.max().y(); ++y)
      for (int z = box.min().z(); z <= box.max().z(); ++z, n += 3) {
        std::array<float, 3> d{0.f, 0.f, 0.f};
        if (cacc) d = octahedral::decode(cacc->getValue({x, y, z}));
        else if (dacc.isValueOn({x, y, z})) d = g.grids.hashed->at(x, y, z);
        for (int a = 0; a < 3; ++a) data[n + size_t(a)] = d[size_t(a)];
      }
}

py::array dense_array(const Grids& g, const py::handle& bbox, bool direction) {
  if (direction && !has_directions(g)) raise_input_error(g.source + ": no direction grid");
  const openvdb::CoordBBox box = bbox_arg(g, bbox);
  if (box.empty()) return direction ? py::array_t<float>(std::vector<py::ssize_t>{0, 0, 0, 3}) : py::array_t<float>(std::vector<py::ssize_t>{0, 0, 0});
  const openvdb::Coord dim = box.dim();
  const double bytes = double(dim.x()) * dim.y() * dim.z() * (direction ? 12.0 : 4.0);
  check_memory(bytes, 0, "the dense array of " + std::to_string(dim.x()) + "×" + std::to_string(dim.y()) + "×" +
                             std::to_string(dim.z()) + " voxels",
               "ask for a smaller bbox");
  std::vector<py::ssize_t> shape{dim.x(), dim.y(), dim.z()};
  if (direction) shape.push_back(3);
  py::array_t<float> out(shape);
  float* data = out.mutable_data();
  {
    py::gil_scoped_release release;
    if (direction && !g.grids.direction) {
      fill_compact(g, box, data);
    } else if (direction) {
      openvdb::tools::Dense<openvdb::Vec3s> dense(box, reinterpret_cast<openvdb::Vec3s*>(data));
      openvdb::tools::copyToDense(*g.grids.direction, dense);
    } else {
      openvdb::tools::Dense<float> dense(box, data);
      openvdb::tools::copyToDense(*g.grids.density, dense);
    }
  }
  return std::move(out);
}

py::object meta_value(const openvdb::Metadata& m) {
  if (auto* s = dynamic_cast<const openvdb::StringMetadata*>(&m)) return py::str(s->value());
  if (auto* d = dynamic_cast<const openvdb::DoubleMetadata*>(&m)) return py::float_(d->value());
  if (auto* f = dynamic_cast<const openvdb::FloatMetadata*>(&m)) return py::float_(f->value());
  if (auto* i = dynamic_cast<const openvdb::Int64Metadata*>(&m)) return py::int_(i->value());
  if (auto* i = dynamic_cast<const openvdb::Int32Metadata*>(&m)) return py::int_(i->value());
  if (auto* b = dynamic_cast<const openvdb::BoolMetadata*>(&m)) return py::bool_(b->value());
  return py::str(m.str());
}

py::dict metadata(const Grids& g) {
  py::dict out;
  if (g.recipe) {
    out["shaft:recipe"] = g.recipe->resolved.dump();
    out["shaft:source"] = g.recipe->source;
    out["shaft:seed"] = g.recipe->seed;
    out["shaft:unit"] = g.recipe->domain.unit;
    return out;
  }
  for (auto it = g.file_meta.beginMeta(); it != g.file_meta.endMeta(); ++it) out[py::str(it->first)] = meta_value(*it->second);
  for (auto it = g.grids.density->beginMeta(); it != g.grids.density->endMeta(); ++it)
    if (!out.contains(it->first)) out[py::str(it->first)] = meta_value(*it->second);
  return out;
}

// A parsed recipe and what its sequence carries (shaft.bake, shaft.Baker).
struct Baker {
  Baker(const py::handle& recipe_obj, const py::handle& seed_obj, const std::vector<std::string>& overrides,
        const py::handle& threads_obj, const py::handle& max_memory_obj)
      : threads(threads_arg(threads_obj)) {
    std::optional<uint64_t> seed;
    if (!seed_obj.is_none()) {
      if (!py::isinstance<py::int_>(seed_obj) || py::isinstance<py::bool_>(seed_obj))
        throw py::type_error("seed: expected an integer");
      long long v = -1;
      try {
        v = seed_obj.cast<long long>();
      } catch (const py::cast_error&) {
      }
      if (v < 0 || v > (1LL << 53))
        raise_input_error("seed " + py::str(seed_obj).cast<std::string>() + ": expected an integer in [0, 2^53]");
      seed = uint64_t(v);
    }
    if (py::isinstance<py::str>(max_memory_obj))
      max_memory = parse_memory_size(max_memory_obj.cast<std::string>(), "max_memory");
    else if (!max_memory_obj.is_none())
      max_memory = positive_number(max_memory_obj, "max_memory");
    if (recipe_obj.is_none()) {
      recipe = load_recipe("", overrides, seed ? &*seed : nullptr);
    } else if (py::isinstance<py::dict>(recipe_obj)) {
      Json doc = to_json(recipe_obj, "recipe");
      for (const auto& o : overrides) apply_override(doc, o);
      if (seed) doc["seed"] = *seed;
      recipe = parse_recipe(doc, "(recipe dict)", overrides);
    } else {
      recipe = load_recipe(path_arg(recipe_obj, "recipe"), overrides, seed ? &*seed : nullptr);
    }
  }

  std::shared_ptr<Grids> bake(const py::handle& frame_obj, const py::object& progress) {
    int64_t frame = recipe.motion.start_frame;
    if (!frame_obj.is_none()) {
      if (!py::isinstance<py::int_>(frame_obj) || py::isinstance<py::bool_>(frame_obj))
        throw py::type_error("frame: expected an integer");
      frame = frame_obj.cast<int64_t>();
    }
    auto g = std::make_shared<Grids>();
    g->recipe = recipe;
    run_job(threads, progress, [&](Progress& p) { g->grids = bake_frame(recipe, frame, carry, p, max_memory); },
            false);
    g->source = recipe.source;
    return g;
  }

  Recipe recipe;
  BakeCarry carry;
  int threads = 0;
  double max_memory = 0;
};

}  // namespace

void bind_grids(py::module_& m) {
  py::class_<Grids, std::shared_ptr<Grids>>(m, "Grids", R"(The density grid (d̄) and the direction grid of a bake, a .vdb file or numpy arrays.

Index space: voxel (i, j, k) is centred at origin + voxel_size·(i, j, k); numpy arrays are
indexed [i, j, k] (x, y, z), C order (z fastest).)")
      .def_static("from_numpy", &from_numpy, py::arg("density"), py::arg("direction") = py::none(), py::kw_only(),
                  py::arg("voxel_size"), py::arg("origin") = py::make_tuple(0.0, 0.0, 0.0),
                  py::arg("unit") = py::none(), py::arg("density_name") = "density",
                  py::arg("direction_name") = "direction",
                  R"(Grids from a dense density array (nx, ny, nz) of d̄ and optionally a direction array
(nx, ny, nz, 3) of unit vectors, float32 or float64, C-contiguous, finite. Voxels whose
density is 0 stay inactive. `origin` is the world position of voxel [0, 0, 0]'s centre;
`unit` the particle cell in world units (default: the voxel size, as shaft-render reads it).)")
      .def("write", [](const Grids& g, const py::handle& path_obj) {
        const std::string path = path_arg(path_obj, "path");
        py::gil_scoped_release release;
        if (g.recipe) {
          write_baked(*g.recipe, g.grids, path);
        } else {
          openvdb::GridPtrVec list{g.grids.density};
          if (g.grids.direction) list.push_back(g.grids.direction);
          if (g.grids.direction_octahedral) list.push_back(g.grids.direction_octahedral);
          write_vdb(path, list, g.file_meta, VdbCompression::kNone);
        }
      }, py::arg("path"), "Writes the grids to a .vdb file (a temporary name, then a rename), as shaft-bake writes them.")
      .def("density_array", [](const Grids& g, const py::handle& bbox) { return dense_array(g, bbox, false); },
           py::arg("bbox") = py::none(),
           "A dense float32 copy (nx, ny, nz) of the density over bbox ((i0, j0, k0), (i1, j1, k1)), inclusive voxel "
           "indices; default: the active voxels' bounds.")
      .def("direction_array", [](const Grids& g, const py::handle& bbox) { return dense_array(g, bbox, true); },
           py::arg("bbox") = py::none(), "A dense float32 copy (nx, ny, nz, 3) of the directions over bbox (hashed or octahedral ones as the renderer reads them).")
      .def_property_readonly("voxel_size", [](const Grids& g) { return g.grids.density->voxelSize()[0]; })
      .def_property_readonly("has_direction", [](const Grids& g) { return has_directions(g); })
      .def_property_readonly("active_voxels", [](const Grids& g) { return g.grids.density->activeVoxelCount(); })
      .def_property_readonly("index_bounds", [](const Grids& g) {
        const openvdb::CoordBBox b = g.grids.density->evalActiveVoxelBoundingBox();
        return py::make_tuple(py::make_tuple(b.min().x(), b.min().y(), b.min().z()),
                              py::make_tuple(b.max().x(), b.max().y(), b.max().z()));
      }, "Inclusive voxel indices of the active voxels' bounds.")
      .def_property_readonly("world_bounds", [](const Grids& g) {
        const openvdb::CoordBBox b = g.grids.density->evalActiveVoxelBoundingBox();
        const openvdb::Vec3d lo = g.grids.density->indexToWorld(b.min().asVec3d() - openvdb::Vec3d(0.5));
        const openvdb::Vec3d hi = g.grids.density->indexToWorld(b.max().asVec3d() + openvdb::Vec3d(0.5));
        return py::make_tuple(py::make_tuple(lo.x(), lo.y(), lo.z()), py::make_tuple(hi.x(), hi.y(), hi.z()));
      }, "The active voxels' outer edges, world units (as shaft-bake reports them).")
      .def_property_readonly("metadata", &metadata)
      .def_property_readonly("recipe", [](const Grids& g) { return g.recipe ? from_json(g.recipe->resolved) : py::object(py::none()); },
                             "The resolved recipe of a bake (None for grids read or made from arrays).")
      .def_property_readonly("frame", [](const Grids& g) { return g.grids.frame; })
      .def_property_readonly("time", [](const Grids& g) { return g.grids.time; })
      .def_property_readonly("stats", [](const Grids& g) {
        const BakeStats& s = g.grids.stats;
        py::dict d;
        d["active_voxels"] = s.active_voxels;
        d["leaves"] = s.leaves;
        d["density_min"] = s.density_min;
        d["density_max"] = s.density_max;
        d["density_mean"] = s.density_mean;
        d["memory_bytes"] = s.memory_bytes;
        d["seconds"] = s.seconds;
        return d;
      }, "The bake's statistics (zeros for grids that were not baked).")
      .def("__repr__", [](const Grids& g) {
        return "<shaft.Grids " + g.source + ": " + std::to_string(g.grids.density->activeVoxelCount()) +
               " active voxels, voxel " + std::to_string(g.grids.density->voxelSize()[0]) +
               (has_directions(g) ? ", with direction>" : ", no direction>");
      });

  m.def("read", [](const py::handle& path_obj, const std::string& density, const std::optional<std::string>& direction) {
    return std::make_shared<Grids>(read(path_arg(path_obj, "path"), density, direction));
  }, py::arg("path"), py::arg("density") = "density", py::arg("direction") = "direction",
        "Reads the density grid (a FloatGrid) and, when the file has it, the direction grid (a Vec3SGrid; None: "
        "skip it) of a .vdb file, with the checks shaft-render makes.");

  m.def("bake", [](const py::handle& recipe_obj, const py::handle& frame_obj, const py::handle& seed_obj,
                   const std::vector<std::string>& overrides, const py::handle& threads_obj, const py::object& progress,
                   const py::handle& max_memory_obj) {
    Baker baker(recipe_obj, seed_obj, overrides, threads_obj, max_memory_obj);
    return baker.bake(frame_obj, progress);
  }, py::arg("recipe") = py::none(), py::kw_only(), py::arg("frame") = py::none(), py::arg("seed") = py::none(),
        py::arg("overrides") = std::vector<std::string>{}, py::arg("threads") = py::none(),
        py::arg("progress") = py::none(), py::arg("max_memory") = py::none(),
        R"(Bakes a recipe (a dict, a path, or None for the built-in default) as shaft-bake does:
`overrides` are --set assignments ("density.mu=2"), `seed` is --seed, `frame` a frame of the
recipe's motion. Returns Grids; grids.write(path) writes the file shaft-bake writes.)");
  py::class_<Baker>(m, "Baker", R"(A recipe baked frame after frame, as shaft-bake --frames bakes a sequence: a
turbulent flow's checkpoint is carried from one frame to the next (docs/bake.md), so the
cost per frame does not grow along the shot. Each frame is bit-identical to shaft.bake of
that frame alone.)")
      .def(py::init<const py::handle&, const py::handle&, const std::vector<std::string>&, const py::handle&,
                    const py::handle&>(),
           py::arg("recipe") = py::none(), py::kw_only(), py::arg("seed") = py::none(),
           py::arg("overrides") = std::vector<std::string>{}, py::arg("threads") = py::none(),
           py::arg("max_memory") = py::none())
      .def("bake", &Baker::bake, py::arg("frame") = py::none(), py::kw_only(), py::arg("progress") = py::none(),
           "Bakes one frame (default: the recipe's motion.start_frame); returns Grids.")
      .def_property_readonly("recipe", [](const Baker& b) { return from_json(b.recipe.resolved); },
                             "The resolved recipe (a dict).");
  m.def("recipe_reference", &recipe_reference, "The recipe key reference (shaft-bake --help-recipe).");
}

}  // namespace shaft::python
