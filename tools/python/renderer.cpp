// shaft.Renderer and shaft.Frame: what a frame needs (the grids as a Medium, the Embree
// geometry, the lights' shadow maps, light cache and light volumes in a RenderCache; the
// Sun05 tables are per process),
// kept across renders and rebuilt only when a change of the scene invalidates it.
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <memory>
#include <optional>

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "common.h"
#include "scene_obj.h"
#include "shaft/core/error.h"
#include "shaft/core/file_digest.h"
#include "shaft/core/frames.h"
#include "shaft/core/version.h"
#include "shaft/core/output_file.h"
#include "shaft/io/image_io.h"
#include "shaft/render/diagnostics.h"
#include "shaft/render/fingerprint.h"
#include "shaft/render/sequence.h"
#include "shaft/render/geometry.h"
#include "shaft/render/medium.h"
#include "shaft/render/region.h"
#include "shaft/render/render.h"

namespace shaft::python {
namespace {

struct FrameObj {
  Frame frame;
  Scene scene;  // as rendered (the header records it)
  MediumInfo medium;
  std::string scene_file;  // "" for a scene made from a dict
  std::vector<std::string> inputs;
  std::optional<PixelRegion> region;
  py::dict rebuilt;  // what the renderer rebuilt for this frame
};

// Identity of a file's content as the file system sees it: a rewrite (shaft-bake's rename)
// or an edit changes it.
std::string file_state(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return path + ":missing;";
  char buf[160];
  std::snprintf(buf, sizeof buf, ":%llu:%llu:%lld:%lld.%09ld;", (unsigned long long)st.st_dev,
                (unsigned long long)st.st_ino, (long long)st.st_size, (long long)st.st_mtim.tv_sec,
                (long)st.st_mtim.tv_nsec);
  return path + buf;
}

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g,", v);
  return buf;
}

// What the loaded Medium depends on.
std::string medium_key(const Scene& s) {
  const VolumeDesc& v = s.volume;
  return file_state(v.path) + v.density_grid + ";" + v.direction_grid + ";" + num(v.translate.x) + num(v.translate.y) +
         num(v.translate.z) + num(v.scale) + (needs_direction(s.model) ? "dir" : "nodir") +
         (s.camera.shutter_is_open() ? ";velocity:" + v.velocity_grid : "");
}

// What the Embree geometry depends on: the resolved items and the OBJ files' content.
std::string geometry_key(const Scene& s) {
  std::string k = s.resolved.contains("geometry") ? s.resolved["geometry"].dump() : std::string();
  for (const auto& g : s.geometry)
    if (g.kind == GeometryKind::kObj) k += file_state(g.path);
  return k;
}

// The renderer's cache: the shadow maps, and (keep_medium_light) the light cache and the
// light volumes, kept across renders while what feeds them stays the same.
std::unique_ptr<RenderCache> fresh_cache() {
  auto c = std::make_unique<RenderCache>();
  c->keep_medium_light = true;
  return c;
}

struct Renderer {
  std::shared_ptr<SceneObj> scene;
  int threads = 0;
  py::object progress;
  std::unique_ptr<Medium> medium;
  std::string medium_id;
  std::unique_ptr<Geometry> geometry;
  std::string geometry_id;
  std::unique_ptr<RenderCache> cache = fresh_cache();
  size_t medium_loads = 0, geometry_builds = 0;
  bool busy = false;  // a render in progress (guarded by the GIL)

  std::shared_ptr<FrameObj> render(const std::optional<PixelRegion>& region, const std::optional<int64_t>& frame,
                                   double scale, const PixelLattice& lattice = {}, const Scene* as_of = nullptr) {
    if (busy) throw py::value_error("this Renderer is rendering already (in another thread); use one Renderer per thread");
    busy = true;
    struct Idle {
      bool& b;
      ~Idle() { b = false; }
    } idle{busy};
    auto out = std::make_shared<FrameObj>();
    out->scene = as_of ? *as_of : scene->scene;
    out->scene_file = scene->from_file ? scene->file : std::string();
    out->region = region;
    Scene& frame_scene = out->scene;
    if (frame) {
      // As shaft-render --frames N: the frame's file for volume.path's '#' run, keys applied.
      if (*frame < 0 || *frame > kMaxFrame)
        raise_input_error("frame " + std::to_string(*frame) + ": expected a frame in [0, " + std::to_string(kMaxFrame) + "]");
      frame_scene.volume.path = frame_path(frame_scene.volume.path, *frame);
      apply_keys(frame_scene, *frame);
      if (!std::filesystem::exists(frame_scene.volume.path))
        throw InputError(scene->file + ": volume.path: frame " + std::to_string(*frame) + ": " +
                         frame_scene.volume.path + " does not exist");
    } else if (has_frame_pattern(frame_scene.volume.path)) {
      throw InputError(scene->file + ": volume.path " + frame_scene.volume.path +
                       " is a frame pattern ('#'); give frame=N");
    }
    if (scale != 1.0) {
      // A coarse frame: the same camera at a fraction of the resolution (the kept grids,
      // geometry and shadow maps serve it as they serve the full one).
      if (!(scale > 0 && scale < 1)) raise_input_error("scale " + std::to_string(scale) + ": expected a number in (0, 1]");
      if (region) raise_input_error("scale and region: give one of them");
      Camera& c = frame_scene.camera;
      c.width = std::max(1, int(std::lround(c.width * scale)));
      c.height = std::max(1, int(std::lround(c.height * scale)));
      frame_scene.resolved = scene_to_json(frame_scene);
    }
    const Scene& s = out->scene;
    const std::string mid = medium_key(s), gid = geometry_key(s);
    const bool load = !medium || mid != medium_id, build = !geometry || gid != geometry_id;
    const size_t built_before = cache->built, lc_before = cache->light_cache_reused,
                 lv_before = cache->light_volumes_reused;
    bool new_cache = false;
    run_job(threads, progress, [&](Progress& p) {
      const bool need_direction = needs_direction(s.model);
      // As shaft-render: the frame, the shadow maps and (when they are loaded) the grids
      // against the machine's available memory, before anything large is allocated.
      const double frame_bytes = estimate_frame_memory(s, region);
      const double grid_bytes = load ? estimate_grid_memory(s.volume, need_direction, s.camera.shutter_is_open()) : 0.0;
      check_memory(frame_bytes + grid_bytes, 0,
                   scene->file + ": this render (frame and " + std::to_string(s.lights.size()) + " shadow map(s) " +
                       format_bytes(frame_bytes) + ", grids " + format_bytes(grid_bytes) + ")",
                   "lower camera.resolution or render.shadow_map_size, or use a coarser grid");
      if (load || build) {  // the maps were of other grids or geometry
        cache = fresh_cache();
        new_cache = true;
      }
      if (build) {
        geometry.reset();
        geometry_id.clear();
        geometry = std::make_unique<Geometry>(s.geometry);
        geometry_id = gid;
        ++geometry_builds;
      }
      if (load) {
        medium.reset();
        medium_id.clear();
        medium = std::make_unique<Medium>(s.volume, need_direction, s.camera.shutter_is_open());
        medium_id = mid;
        ++medium_loads;
      }
      out->frame = shaft::render(s, *medium, *geometry, p, region, cache.get(), lattice);
    }, true);
    out->medium = medium->info();
    if (load || build)  // shaft-render's warnings before a render (a dark light, one that misses the dust, ...)
      for (const std::string& w : render_warnings(s, *medium))
        if (PyErr_WarnEx(PyExc_RuntimeWarning, w.c_str(), 1) != 0) throw py::error_already_set();
    out->inputs.clear();
    if (!out->scene_file.empty()) out->inputs.push_back(out->scene_file);
    out->inputs.push_back(s.volume.path);
    for (const auto& g : s.geometry)
      if (g.kind == GeometryKind::kObj) out->inputs.push_back(g.path);
    out->rebuilt["medium"] = load;
    out->rebuilt["geometry"] = build;
    out->rebuilt["shadow_maps"] = new_cache ? cache->built > 0 : cache->built != built_before;
    // What the model built from the grids and lights (where it builds one): rebuilt unless
    // it took the one of an earlier render over.
    if (s.model.kind == ModelKind::kShaft && s.render.light_cache)
      out->rebuilt["light_cache"] = new_cache || cache->light_cache_reused == lc_before;
    if (s.model.kind == ModelKind::kPhysical && s.render.transmittance == LightTransmittance::kVolume)
      out->rebuilt["light_volumes"] = new_cache || cache->light_volumes_reused == lv_before;
    if (!lattice.whole()) {  // the lattice's picture: its EXR is that of a camera of its size
      out->scene.camera.width = out->frame.width;
      out->scene.camera.height = out->frame.height;
      out->scene.resolved = scene_to_json(out->scene);
    }
    return out;
  }

  // render(progressive=f): the lattices of every step-th pixel (step ≈ 1/coarse, phase
  // step/2), then of every (step/2)-th while the step is even, then all pixels; each level
  // renders only the pixels the one before did not, takes those over (merge_lattice) and
  // goes to f, but the last, which is returned: the plain render's pixels, rendered once.
  std::shared_ptr<FrameObj> progressive(const std::optional<int64_t>& frame, double coarse, const py::object& f) {
    const int first = int(std::clamp<long>(std::lround(1.0 / coarse), 2, 1 << 20));
    std::vector<PixelLattice> levels{{first, first / 2, 0, 0}};
    for (int t = first; t > 1;) {
      t = t % 2 == 0 ? t / 2 : 1;
      levels.push_back({t, (first / 2) % t, levels.back().step, levels.back().phase});
    }
    const Scene as_of = scene->scene;  // every level renders the scene as it was at the call (f may change it)
    std::shared_ptr<FrameObj> last;
    for (size_t k = 0; k < levels.size(); ++k) {
      std::shared_ptr<FrameObj> cur = render(std::nullopt, frame, 1.0, levels[k], &as_of);
      if (last) {
        merge_lattice(cur->frame, levels[k], last->frame, levels[k - 1]);
        for (const auto& [what, built] : last->rebuilt)  // what this progressive render rebuilt
          if (built.cast<bool>()) cur->rebuilt[what] = true;
      }
      if (k + 1 < levels.size()) f(cur);
      last = cur;
    }
    return last;
  }
};

py::array layer(const py::object& self, std::vector<float>& data, int channels) {
  FrameObj& f = self.cast<FrameObj&>();
  std::vector<py::ssize_t> shape{f.frame.height, f.frame.width};
  if (channels > 1) shape.push_back(channels);
  py::array a(py::dtype::of<float>(), shape, {}, data.data(), self);  // a view: the Frame is its base
  a.attr("flags").attr("writeable") = false;
  return a;
}

bool ends_with_exr(const std::string& path) {
  if (path.size() < 4) return false;
  std::string ext = path.substr(path.size() - 4);
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".exr";
}

std::string default_command_line() {
  const py::module_ sys = py::module_::import("sys");
  py::list argv;
  argv.append(sys.attr("executable"));
  for (const auto& a : sys.attr("argv")) argv.append(a);
  return "python: " + py::module_::import("shlex").attr("join")(argv).cast<std::string>();
}

void write_exr_file(const FrameObj& f, const std::string& path, const std::string& preview,
                    const std::string& command_line) {
  if (!ends_with_exr(path))
    raise_input_error(path + ": the output is a multi-layer float EXR; name it *.exr (for a picture give "
                      "preview=NAME.png or NAME.jpg)");
  if (!preview.empty() && preview_format(preview) == PreviewFormat::kUnknown)
    raise_input_error("preview " + preview + ": expected a name ending in .png, .jpg or .jpeg");
  py::gil_scoped_release release;
  refuse_output_over_input(path, f.inputs, "path");
  if (!preview.empty()) refuse_output_over_input(preview, f.inputs, "preview");
  const RenderFingerprint fp = fingerprint(f.scene);
  Json hashes = Json::object();  // shaft:input_hashes, as shaft-render's digests make it
  for (const auto& in : f.inputs)
    hashes[std::filesystem::absolute(in).lexically_normal().string()] = file_sha256(in);
  RenderJob job;  // what the header records of the run
  job.scene_file = f.scene_file;
  job.tool = "shaft-render " + version();
  job.command_line = command_line;
  const std::map<std::string, std::array<double, 16>> matrices{{"worldToCamera", world_to_camera(f.scene.camera)},
                                                                 {"worldToNDC", world_to_ndc(f.scene.camera)}};
  write_exr(path, f.frame, frame_attributes(f.scene, f.frame.stats, job, fp, hashes.dump(), f.region), matrices,
            f.scene.camera.pixel_aspect);
  if (!preview.empty())
    write_preview(preview, f.frame, f.scene.render.exposure_auto ? auto_exposure(f.frame) : f.scene.render.exposure);
}

std::optional<PixelRegion> region_arg(const Scene& s, const py::handle& region) {
  if (region.is_none()) return std::nullopt;
  if (py::isinstance<py::str>(region)) return parse_region(region.cast<std::string>(), s.camera.width, s.camera.height);
  std::vector<int> r;
  try {
    r = region.cast<std::vector<int>>();
  } catch (const py::cast_error&) {
  }
  if (r.size() != 4) throw py::type_error("region: expected (x0, y0, x1, y1) or \"X0,Y0,X1,Y1\"");
  return parse_region(std::to_string(r[0]) + "," + std::to_string(r[1]) + "," + std::to_string(r[2]) + "," +
                          std::to_string(r[3]),
                      s.camera.width, s.camera.height);
}

}  // namespace

void bind_renderer(py::module_& m) {
  py::class_<FrameObj, std::shared_ptr<FrameObj>>(m, "Frame", R"(A rendered frame: its layers as read-only float32 numpy views (no copy; the
Frame stays alive while a view does), row 0 the top of the image.)")
      .def_property_readonly("beauty", [](py::object self) { return layer(self, self.cast<FrameObj&>().frame.rgba, 4); },
                             "R, G, B, A (h, w, 4)")
      .def_property_readonly("io", [](py::object self) { return layer(self, self.cast<FrameObj&>().frame.io, 3); },
                             "Io.R/G/B (h, w, 3)")
      .def_property_readonly("is_", [](py::object self) { return layer(self, self.cast<FrameObj&>().frame.is, 3); },
                             "Is.R/G/B (h, w, 3) (also frame.layers['is'])")
      .def_property_readonly("depth", [](py::object self) { return layer(self, self.cast<FrameObj&>().frame.depth, 1); },
                             "depth.Z (h, w): distance to the first visible surface, inf where none")
      .def_property_readonly("steps", [](py::object self) { return layer(self, self.cast<FrameObj&>().frame.steps, 1); },
                             "steps.Y (h, w): march samples per camera ray")
      .def_property_readonly("layers", [](py::object self) {
        FrameObj& f = self.cast<FrameObj&>();
        py::dict d;
        d["beauty"] = layer(self, f.frame.rgba, 4);
        d["io"] = layer(self, f.frame.io, 3);
        d["is"] = layer(self, f.frame.is, 3);
        d["depth"] = layer(self, f.frame.depth, 1);
        d["steps"] = layer(self, f.frame.steps, 1);
        return d;
      })
      .def_property_readonly("width", [](const FrameObj& f) { return f.frame.width; })
      .def_property_readonly("height", [](const FrameObj& f) { return f.frame.height; })
      .def_property_readonly("origin", [](const FrameObj& f) { return py::make_tuple(f.frame.x0, f.frame.y0); },
                             "The buffers' top-left pixel in the full frame (a region render).")
      .def_property_readonly("medium", [](const FrameObj& f) {
        const MediumInfo& m = f.medium;
        py::dict d;
        d["path"] = m.path;
        d["density_grid"] = m.density_grid;
        d["direction_grid"] = m.has_direction ? py::object(py::str(m.direction_grid)) : py::object(py::none());
        d["active_voxels"] = m.active_voxels;
        d["world_bounds"] = py::make_tuple(py::make_tuple(m.world_min.x, m.world_min.y, m.world_min.z),
                                           py::make_tuple(m.world_max.x, m.world_max.y, m.world_max.z));
        d["value_range"] = py::make_tuple(m.value_min, m.value_max);
        d["out_of_range"] = m.out_of_range;
        d["voxel_size"] = m.voxel_size;
        return d;
      }, "What was loaded (as shaft-render reports it): the file, grids, active voxels, world bounds, the density's "
         "range and how many active voxels lie outside [0, 1].")
      .def_property_readonly("scene", [](const FrameObj& f) { return from_json(f.scene.resolved); },
                             "The resolved scene it was rendered from.")
      .def_property_readonly("stats", [](const FrameObj& f) {
        const RenderStats& s = f.frame.stats;
        py::dict d;
        d["pixels"] = s.pixels;
        d["camera_rays"] = s.camera_rays;
        d["surface_hits"] = s.surface_hits;
        d["steps"] = s.steps;
        d["shadow_queries"] = s.shadow_queries;
        d["neighbours"] = s.neighbours;
        d["segment_queries"] = s.segment_queries;
        d["cached_voxels"] = s.cached_voxels;
        d["nonfinite"] = s.nonfinite;
        d["seconds"] = s.seconds;
        d["setup_seconds"] = s.setup_seconds;
        d["peak_memory"] = s.peak_memory;
        d["shadow"] = s.shadow;
        d["rebuilt"] = f.rebuilt;
        return d;
      })
      .def("write_exr", [](const FrameObj& f, const py::handle& path, const py::handle& preview, const py::object& command_line) {
        write_exr_file(f, path_arg(path, "path"), preview.is_none() ? std::string() : path_arg(preview, "preview"),
                       command_line.is_none() ? default_command_line() : command_line.cast<std::string>());
      }, py::arg("path"), py::arg("preview") = py::none(), py::arg("command_line") = py::none(),
         "Writes the EXR shaft-render writes (same layers, same header attributes), and optionally the sRGB "
         "preview (PNG or JPEG, the scene's render.exposure).")
      .def("write_preview", [](const FrameObj& f, const py::handle& path, const py::object& exposure) {
        const std::string p = path_arg(path, "path");
        const double e = !exposure.is_none() ? exposure.cast<double>()
                         : f.scene.render.exposure_auto ? auto_exposure(f.frame) : f.scene.render.exposure;
        py::gil_scoped_release release;
        write_preview(p, f.frame, e);
      }, py::arg("path"), py::arg("exposure") = py::none(),
         "Writes the exposed, tone-mapped sRGB preview (exposure in stops; default: the scene's).")
      .def("auto_exposure", [](const FrameObj& f) { return auto_exposure(f.frame); });

  py::class_<Renderer, std::shared_ptr<Renderer>>(m, "Renderer", R"(Renders a Scene, keeping what frames share.

Kept across render() calls and rebuilt only when the scene's change invalidates it: the
grids (volume.* or the .vdb file changes), the Embree geometry (geometry changes), the
lights' shadow maps (the library's RenderCache key: lights, shadow knobs, the volume's
bounds, neighbour reach, ray offset), and with them the paper model's light cache
(render.light_cache: voxels) and the physical model's light volumes (rebuilt when a key
declared as feeding them changes). Images are bit-identical to a fresh Renderer's.)")
      .def(py::init([](const std::shared_ptr<SceneObj>& scene, const py::handle& threads, const py::object& progress) {
             auto r = std::make_shared<Renderer>();
             r->scene = scene;
             r->threads = threads_arg(threads);
             r->progress = progress;
             return r;
           }),
           py::arg("scene"), py::kw_only(), py::arg("threads") = py::none(), py::arg("progress") = py::none())
      .def("render", [](Renderer& r, const py::handle& region, const std::optional<int64_t>& frame, double scale,
                        const py::object& progressive, double coarse) {
        const std::optional<PixelRegion> reg = region_arg(r.scene->scene, region);
        if (!progressive.is_none()) {
          // A progressive render: a coarse frame to the callback first, then the frame
          // itself (the plain render's bits: the coarse one only fills what both share).
          if (!PyCallable_Check(progressive.ptr())) throw py::type_error("progressive: expected a callable(frame)");
          if (scale != 1.0 || reg) raise_input_error("progressive and scale or region: give one of them");
          if (!(coarse > 0 && coarse < 1))
            raise_input_error("coarse " + std::to_string(coarse) + ": expected a number in (0, 1)");
          return r.progressive(frame, coarse, progressive);
        }
        return r.render(reg, frame, scale);
      }, py::arg("region") = py::none(), py::kw_only(), py::arg("frame") = py::none(), py::arg("scale") = 1.0,
         py::arg("progressive") = py::none(), py::arg("coarse") = 0.25,
           "Renders the scene as it is now (the whole frame, or region (x0, y0, x1, y1)); returns a Frame. frame=N: "
           "frame N of a sequence, as shaft-render --frames N (volume.path's '#' run, keys). scale < 1: a coarse frame "
           "at that fraction of the resolution. progressive=f: f(coarse_frame) is called with the frame at `coarse` "
           "of the resolution first, then the full frame is rendered and returned (the same bits as without "
           "progressive). The GIL is released; Ctrl-C raises shaft.Cancelled (a KeyboardInterrupt).")
      .def_property_readonly("scene", [](const Renderer& r) { return r.scene; })
      .def_property("threads", [](const Renderer& r) { return r.threads > 0 ? py::object(py::int_(r.threads)) : py::object(py::none()); },
                    [](Renderer& r, const py::handle& t) { r.threads = threads_arg(t); })
      .def_property("progress", [](const Renderer& r) { return r.progress; },
                    [](Renderer& r, const py::object& p) { r.progress = p; })
      .def_property_readonly("counts", [](const Renderer& r) {
        py::dict d;
        d["medium_loads"] = r.medium_loads;
        d["geometry_builds"] = r.geometry_builds;
        d["shadow_maps_built"] = r.cache->built;
        d["shadow_maps_reused"] = r.cache->reused;
        d["light_cache_reused"] = r.cache->light_cache_reused;
        d["light_volumes_reused"] = r.cache->light_volumes_reused;
        return d;
      }, "How often the grids were loaded, the geometry built, and the shadow maps built or reused (since the last "
         "load or build).")
      .def("clear", [](Renderer& r) {
        r.cache = fresh_cache();
        r.medium.reset();
        r.geometry.reset();
        r.medium_id.clear();
        r.geometry_id.clear();
      }, "Drops everything kept (the next render loads and builds afresh).");
}

}  // namespace shaft::python
