// Scene geometry in Embree: OBJ meshes and the built-in quad and box, split into the
// surfaces the camera sees (`visible`) and the occluders of the lights (`casts_shadow`).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "shaft/render/scene.h"

namespace shaft {

/// A triangle mesh in world units.
struct Mesh {
  std::vector<dvec3> vertices;
  std::vector<glm::uvec3> triangles;
  size_t degenerate = 0;  ///< zero-area faces the reader dropped (repeated or collinear vertices)
};

/// Limits of the OBJ reader, refused with an InputError before the memory is spent: a
/// triangle costs about 150 bytes once Embree has built its BVH, so 2^24 triangles is
/// about 2.5 GB; 1 GiB of OBJ text is about that many faces.
constexpr size_t kMaxObjTriangles = size_t(1) << 24;
constexpr double kMaxObjBytes = 1024.0 * 1024 * 1024;
/// Largest |coordinate| of a world-space vertex: Embree works in float, and squared
/// distances of 1e30 still fit (FLT_MAX ≈ 3.4e38).
constexpr double kMaxCoordinate = 1e15;

/// Reads the v and f statements of an OBJ file (polygons fan-triangulated, negative
/// indices relative to the end, "v/vt/vn" forms accepted; vt, vn, g, o, s, usemtl, mtllib
/// ignored; zero-area triangles dropped and counted). Throws InputError "FILE:LINE: ..."
/// for malformed lines, non-finite or huge coordinates and bad indices; "FILE: ..." for a
/// missing, empty, oversized or all-degenerate file and beyond `max_triangles`.
Mesh read_obj(const std::string& path, size_t max_triangles = kMaxObjTriangles);
/// The item's triangles in world space (OBJ read from disk, quad: 2, box: 12). Throws
/// InputError when a transformed vertex lies beyond ±kMaxCoordinate.
Mesh build_mesh(const GeometryItem& item);

struct SurfaceHit {
  double t = 0;
  dvec3 normal{0, 0, 1};  ///< unit geometric normal, facing the ray's origin
  dvec3 albedo{0};
};

class Geometry {
 public:
  explicit Geometry(const std::vector<GeometryItem>& items);
  ~Geometry();
  Geometry(const Geometry&) = delete;
  Geometry& operator=(const Geometry&) = delete;

  bool has_casters() const { return caster_triangles_ > 0; }
  bool has_visible() const { return visible_triangles_ > 0; }
  /// Triangles in the scene, each counted once whether it is seen, casts a shadow or both.
  size_t triangle_count() const { return triangles_; }
  /// Zero-area OBJ faces dropped while reading (for the tool's report).
  size_t degenerate_count() const { return degenerate_; }
  /// Bounds of the shadow casters (empty → min > max).
  dvec3 caster_min() const { return caster_min_; }
  dvec3 caster_max() const { return caster_max_; }

  /// First visible surface along o + t·d (|d| = 1) in (tmin, tmax). Thread-safe.
  bool intersect(const dvec3& o, const dvec3& d, double tmin, double tmax, SurfaceHit& hit) const;
  /// Distance to the first shadow caster in (tmin, tmax), or +inf. Thread-safe.
  double first_caster(const dvec3& o, const dvec3& d, double tmin, double tmax) const;
  /// first_caster for n ≤ 16 rays of one direction at once (a packet; the same hits).
  void first_casters(const dvec3* o, int n, const dvec3& d, double tmin, double tmax, double* t) const;
  /// Calls f(a, b, c) for every shadow-caster triangle, world units (as Embree holds them).
  void for_each_caster_triangle(const std::function<void(const dvec3&, const dvec3&, const dvec3&)>& f) const;
  /// True when a shadow caster lies on o + t·d, t in (tmin, tmax). Thread-safe.
  bool occluded(const dvec3& o, const dvec3& d, double tmin, double tmax) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  size_t triangles_ = 0, caster_triangles_ = 0, visible_triangles_ = 0, degenerate_ = 0;
  dvec3 caster_min_{1e300}, caster_max_{-1e300};
};

}  // namespace shaft
