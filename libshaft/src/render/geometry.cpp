#include "shaft/render/geometry.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <embree3/rtcore.h>
#include <glm/geometric.hpp>

#include "shaft/core/error.h"
#include "shaft/core/math.h"

namespace shaft {
namespace {


// One OBJ vertex reference "i", "i/j", "i//k" or "i/j/k" → 0-based index.
uint32_t parse_index(const std::string& token, size_t count, const std::string& where) {
  const std::string head = token.substr(0, token.find('/'));
  char* end = nullptr;
  const long i = std::strtol(head.c_str(), &end, 10);
  if (head.empty() || *end != '\0' || i == 0)
    throw InputError(where + ": bad vertex reference \"" + token + "\" (expected a non-zero integer)");
  const long resolved = i > 0 ? i - 1 : long(count) + i;
  if (resolved < 0 || size_t(resolved) >= count)
    throw InputError(where + ": vertex index " + head + " out of range (" + std::to_string(count) +
                     " vertices so far)");
  return uint32_t(resolved);
}

dvec3 rotate_xyz(const dvec3& p, const dvec3& deg) {
  dvec3 q = p;
  const double ax = deg.x * kDegree, ay = deg.y * kDegree, az = deg.z * kDegree;
  q = {q.x, std::cos(ax) * q.y - std::sin(ax) * q.z, std::sin(ax) * q.y + std::cos(ax) * q.z};
  q = {std::cos(ay) * q.x + std::sin(ay) * q.z, q.y, -std::sin(ay) * q.x + std::cos(ay) * q.z};
  q = {std::cos(az) * q.x - std::sin(az) * q.y, std::sin(az) * q.x + std::cos(az) * q.y, q.z};
  return q;
}

void error_handler(void*, RTCError code, const char* str) {
  // Collected by the device; surfaced as RuntimeFailure where a call fails.
  (void)code;
  (void)str;
}

}  // namespace

namespace {

bool within_limit(const dvec3& v) {
  for (int i = 0; i < 3; ++i)
    if (!(std::fabs(v[i]) <= kMaxCoordinate)) return false;  // NaN fails too
  return true;
}

// "v x y z [w]": three finite numbers within ±kMaxCoordinate (the stream refuses nan and
// inf text, and 1e999 sets failbit).
dvec3 parse_vertex(std::istringstream& ss, const std::string& line, const std::string& where) {
  dvec3 v;
  if (!(ss >> v.x >> v.y >> v.z) || !std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
    throw InputError(where + ": expected \"v x y z\" with finite numbers, found \"" + line.substr(0, 80) + "\"");
  if (!within_limit(v))
    throw InputError(where + ": vertex " + vec_text(v) + " lies beyond the ±1e15 that the renderer's float "
                     "geometry can hold");
  return v;
}

// A triangle with a repeated vertex or collinear vertices (sin of the angle at the first
// vertex below 1e-12) has no area to hit. Long thin slivers are kept.
bool degenerate(const std::vector<dvec3>& v, const glm::uvec3& t) {
  const dvec3 e1 = v[t[1]] - v[t[0]], e2 = v[t[2]] - v[t[0]];
  return !(glm::length(glm::cross(e1, e2)) > 1e-12 * glm::length(e1) * glm::length(e2));
}

void check_obj_file(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) throw InputError(path + ": cannot open OBJ file for reading: no such file");
  if (!std::filesystem::is_regular_file(status))
    throw InputError(path + ": cannot open OBJ file for reading: not a regular file");
  const double bytes = double(std::filesystem::file_size(path, ec));
  if (ec) throw InputError(path + ": cannot open OBJ file for reading: " + ec.message());
  if (bytes == 0) throw InputError(path + ": the OBJ file is empty");
  if (bytes > kMaxObjBytes)
    throw InputError(path + ": the OBJ file is " + std::to_string(uint64_t(bytes)) +
                     " bytes, more than the 1 GiB (about 2^24 triangles) shaft-render reads");
}

// After the item's transform, every vertex must still fit the float geometry.
void check_world(const Mesh& m, const GeometryItem& g) {
  for (size_t i = 0; i < m.vertices.size(); ++i) {
    if (within_limit(m.vertices[i])) continue;
    const std::string what = g.kind == GeometryKind::kObj ? g.path + ": vertex " + std::to_string(i + 1)
                             : g.kind == GeometryKind::kBox ? std::string("box: corner")
                                                             : std::string("quad: corner");
    throw InputError(what + " lies at " + vec_text(m.vertices[i]) +
                     " in world space (after scale, rotate, translate), beyond the ±1e15 that the renderer's "
                     "float geometry can hold");
  }
}

}  // namespace

Mesh read_obj(const std::string& path, size_t max_triangles) {
  check_obj_file(path);
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open OBJ file for reading");
  Mesh mesh;
  std::string line;
  size_t lineno = 0;
  std::vector<uint32_t> idx;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream ss(line);
    std::string kw;
    if (!(ss >> kw)) continue;
    const std::string where = path + ":" + std::to_string(lineno);
    if (kw == "v") {
      if (mesh.vertices.size() >= 3 * max_triangles)
        throw InputError(where + ": more than " + std::to_string(3 * max_triangles) + " vertices (the limit is 3 per triangle of " +
                         std::to_string(max_triangles) + ")");
      mesh.vertices.push_back(parse_vertex(ss, line, where));
    } else if (kw == "f") {
      idx.clear();
      std::string tok;
      while (ss >> tok) idx.push_back(parse_index(tok, mesh.vertices.size(), where));
      if (idx.size() < 3) throw InputError(where + ": a face needs at least 3 vertices");
      for (size_t k = 1; k + 1 < idx.size(); ++k) {
        const glm::uvec3 t{idx[0], idx[k], idx[k + 1]};
        if (degenerate(mesh.vertices, t)) {
          ++mesh.degenerate;
          continue;
        }
        if (mesh.triangles.size() >= max_triangles)
          throw InputError(where + ": more than " + std::to_string(max_triangles) +
                           " triangles, the most shaft-render reads from one OBJ file (about 150 bytes each)");
        mesh.triangles.push_back(t);
      }
    } else if (kw == "vt" || kw == "vn" || kw == "vp" || kw == "g" || kw == "o" || kw == "s" || kw == "usemtl" ||
               kw == "mtllib" || kw == "l" || kw == "p") {
      continue;  // attributes and grouping do not matter to shading with one albedo
    } else {
      throw InputError(where + ": unknown OBJ statement \"" + kw.substr(0, 40) + "\"");
    }
  }
  if (in.bad()) throw InputError(path + ": read error");
  if (mesh.triangles.empty() && mesh.degenerate > 0)
    throw InputError(path + ": all " + std::to_string(mesh.degenerate) +
                     " triangles are degenerate (zero area); nothing to intersect");
  if (mesh.triangles.empty()) throw InputError(path + ": no faces in OBJ file");
  return mesh;
}

Mesh build_mesh(const GeometryItem& g) {
  Mesh m;
  if (g.kind == GeometryKind::kQuad) {
    m.vertices = {g.corner, g.corner + g.edge_u, g.corner + g.edge_u + g.edge_v, g.corner + g.edge_v};
    m.triangles = {{0, 1, 2}, {0, 2, 3}};
    check_world(m, g);
    return m;
  }
  dvec3 pivot(0);
  if (g.kind == GeometryKind::kObj) {
    m = read_obj(g.path);
    if (g.up_axis == UpAxis::kY)
      for (auto& v : m.vertices) v = dvec3(v.x, -v.z, v.y);  // Y-up file → Z-up world
  } else {
    const dvec3 a = g.box_min, b = g.box_max;
    pivot = 0.5 * (a + b);
    for (int i = 0; i < 8; ++i) m.vertices.push_back({(i & 1) ? b.x : a.x, (i & 2) ? b.y : a.y, (i & 4) ? b.z : a.z});
    // Two triangles per face (outward winding does not matter: shading is two-sided).
    const unsigned f[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : f) {
      m.triangles.push_back({q[0], q[1], q[2]});
      m.triangles.push_back({q[0], q[2], q[3]});
    }
  }
  for (auto& v : m.vertices) v = rotate_xyz((v - pivot) * g.scale, g.rotate_deg) + pivot + g.translate;
  check_world(m, g);
  return m;
}

struct Geometry::Impl {
  RTCDevice device = nullptr;
  RTCScene visible = nullptr, casters = nullptr;
  std::vector<dvec3> albedo;  // by geometry ID in the visible scene
  std::vector<std::pair<unsigned, size_t>> caster_meshes;  // (geometry ID, triangles) in `casters`
  ~Impl() {
    if (visible) rtcReleaseScene(visible);
    if (casters) rtcReleaseScene(casters);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {

unsigned attach(RTCDevice device, RTCScene scene, const Mesh& m) {
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                         3 * sizeof(float), m.vertices.size()));
  auto* t = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                            3 * sizeof(unsigned), m.triangles.size()));
  if (!v || !t) {
    rtcReleaseGeometry(geom);
    throw RuntimeFailure("Embree: cannot allocate geometry buffers");
  }
  for (size_t i = 0; i < m.vertices.size(); ++i)
    for (int k = 0; k < 3; ++k) v[3 * i + k] = float(m.vertices[i][k]);
  for (size_t i = 0; i < m.triangles.size(); ++i)
    for (int k = 0; k < 3; ++k) t[3 * i + k] = m.triangles[i][k];
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  return id;
}

RTCRayHit make_ray(const dvec3& o, const dvec3& d, double tmin, double tmax) {
  RTCRayHit rh{};
  rh.ray.org_x = float(o.x);
  rh.ray.org_y = float(o.y);
  rh.ray.org_z = float(o.z);
  rh.ray.dir_x = float(d.x);
  rh.ray.dir_y = float(d.y);
  rh.ray.dir_z = float(d.z);
  rh.ray.tnear = float(std::max(0.0, tmin));
  rh.ray.tfar = std::isfinite(tmax) ? float(tmax) : std::numeric_limits<float>::infinity();
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return rh;
}

}  // namespace

Geometry::Geometry(const std::vector<GeometryItem>& items) : impl_(std::make_unique<Impl>()) {
  impl_->device = rtcNewDevice("threads=0");
  if (!impl_->device) throw RuntimeFailure("Embree: cannot create a device");
  rtcSetDeviceErrorFunction(impl_->device, error_handler, nullptr);
  impl_->visible = rtcNewScene(impl_->device);
  impl_->casters = rtcNewScene(impl_->device);
  for (size_t i = 0; i < items.size(); ++i) {
    const GeometryItem& item = items[i];
    Mesh m;
    try {
      m = build_mesh(item);
    } catch (const InputError& e) {
      throw InputError("geometry[" + std::to_string(i) + "]: " + e.what());
    }
    degenerate_ += m.degenerate;
    if (item.visible || item.casts_shadow) triangles_ += m.triangles.size();
    if (item.visible) {
      const unsigned id = attach(impl_->device, impl_->visible, m);
      if (impl_->albedo.size() <= id) impl_->albedo.resize(id + 1);
      impl_->albedo[id] = item.albedo;
      visible_triangles_ += m.triangles.size();
    }
    if (item.casts_shadow) {
      impl_->caster_meshes.emplace_back(attach(impl_->device, impl_->casters, m), m.triangles.size());
      caster_triangles_ += m.triangles.size();
      for (const auto& v : m.vertices) {
        caster_min_ = glm::min(caster_min_, v);
        caster_max_ = glm::max(caster_max_, v);
      }
    }
  }
  rtcCommitScene(impl_->visible);
  rtcCommitScene(impl_->casters);
  if (rtcGetDeviceError(impl_->device) != RTC_ERROR_NONE) throw RuntimeFailure("Embree: building the scene failed");
}

Geometry::~Geometry() = default;

bool Geometry::intersect(const dvec3& o, const dvec3& d, double tmin, double tmax, SurfaceHit& hit) const {
  if (!visible_triangles_) return false;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh = make_ray(o, d, tmin, tmax);
  rtcIntersect1(impl_->visible, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
  hit.t = rh.ray.tfar;
  dvec3 n(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
  const double len = glm::length(n);
  n = len > 0 ? n / len : -d;
  hit.normal = glm::dot(n, d) > 0 ? -n : n;
  hit.albedo = impl_->albedo[rh.hit.geomID];
  return true;
}

double Geometry::first_caster(const dvec3& o, const dvec3& d, double tmin, double tmax) const {
  if (!caster_triangles_) return std::numeric_limits<double>::infinity();
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh = make_ray(o, d, tmin, tmax);
  rtcIntersect1(impl_->casters, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::numeric_limits<double>::infinity();
  return rh.ray.tfar;
}

void Geometry::first_casters(const dvec3* o, int n, const dvec3& d, double tmin, double tmax, double* t) const {
  if (!caster_triangles_) {
    for (int i = 0; i < n; ++i) t[i] = std::numeric_limits<double>::infinity();
    return;
  }
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  alignas(64) RTCRayHit16 rh;
  alignas(64) int valid[16];
  for (int i = 0; i < 16; ++i) {
    const RTCRayHit one = make_ray(o[i < n ? i : 0], d, tmin, tmax);
    valid[i] = i < n ? -1 : 0;
    rh.ray.org_x[i] = one.ray.org_x;
    rh.ray.org_y[i] = one.ray.org_y;
    rh.ray.org_z[i] = one.ray.org_z;
    rh.ray.dir_x[i] = one.ray.dir_x;
    rh.ray.dir_y[i] = one.ray.dir_y;
    rh.ray.dir_z[i] = one.ray.dir_z;
    rh.ray.tnear[i] = one.ray.tnear;
    rh.ray.tfar[i] = one.ray.tfar;
    rh.ray.mask[i] = one.ray.mask;
    rh.ray.flags[i] = 0;
    rh.ray.time[i] = 0;
    rh.ray.id[i] = unsigned(i);
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
  rtcIntersect16(valid, impl_->casters, &ctx, &rh);
  for (int i = 0; i < n; ++i)
    t[i] = rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID ? std::numeric_limits<double>::infinity() : double(rh.ray.tfar[i]);
}

void Geometry::for_each_caster_triangle(const std::function<void(const dvec3&, const dvec3&, const dvec3&)>& f) const {
  // Read back from Embree's own buffers (the float vertices the queries use).
  for (const auto& [id, count] : impl_->caster_meshes) {
    RTCGeometry g = rtcGetGeometry(impl_->casters, id);
    const auto* v = static_cast<const float*>(rtcGetGeometryBufferData(g, RTC_BUFFER_TYPE_VERTEX, 0));
    const auto* t = static_cast<const unsigned*>(rtcGetGeometryBufferData(g, RTC_BUFFER_TYPE_INDEX, 0));
    if (!v || !t) continue;
    auto vert = [&](unsigned i) { return dvec3(v[3 * i], v[3 * i + 1], v[3 * i + 2]); };
    for (size_t k = 0; k < count; ++k) f(vert(t[3 * k]), vert(t[3 * k + 1]), vert(t[3 * k + 2]));
  }
}

bool Geometry::occluded(const dvec3& o, const dvec3& d, double tmin, double tmax) const {
  if (!caster_triangles_) return false;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh = make_ray(o, d, tmin, tmax);
  rtcOccluded1(impl_->casters, &ctx, &rh.ray);
  return rh.ray.tfar < 0;  // Embree sets tfar = −inf on a hit
}

}  // namespace shaft
