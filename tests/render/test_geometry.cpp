// Geometry and shadowing: the OBJ reader, the built-in primitives in Embree, and a slit
// in a slab that casts a lit wedge whose edges sit where projective geometry puts them.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include <glm/geometric.hpp>

#include "render_fixtures.h"
#include "shaft/core/error.h"

namespace {

using shaft::Json;
using namespace shaft_test;

using shaft_test::input_error_of;

TEST(Obj, PolygonsFanTriangulatedAndNegativeIndices) {
  const std::string dir = test_dir();
  write_text(dir + "/a.obj",
             "# a quad and a triangle\r\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\n"
             "o thing\ng group\ns off\nusemtl m\nf 1/1/1 2/1/1 3//1 4\nv 0 0 1\nf -1 -5 -4\n");
  const shaft::Mesh m = shaft::read_obj(dir + "/a.obj");
  ASSERT_EQ(m.vertices.size(), 5u);
  ASSERT_EQ(m.triangles.size(), 3u);
  EXPECT_EQ(m.triangles[0], glm::uvec3(0, 1, 2));
  EXPECT_EQ(m.triangles[1], glm::uvec3(0, 2, 3));
  EXPECT_EQ(m.triangles[2], glm::uvec3(4, 0, 1));  // -1 = the latest vertex
}

TEST(Obj, ErrorsNameFileAndLine) {
  const std::string dir = test_dir();
  write_text(dir + "/bad1.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n");
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/bad1.obj"); }).find("bad1.obj:3: vertex index 7 out of range"),
            std::string::npos);
  write_text(dir + "/bad2.obj", "v 0 0\n");
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/bad2.obj"); }).find("bad2.obj:1: expected \"v x y z\""),
            std::string::npos);
  write_text(dir + "/bad3.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n");
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/bad3.obj"); }).find("bad3.obj:4: a face needs at least 3"),
            std::string::npos);
  write_text(dir + "/bad4.obj", "v 0 0 0\nbogus 1\n");
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/bad4.obj"); }).find("bad4.obj:2: unknown OBJ statement"),
            std::string::npos);
  write_text(dir + "/bad5.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n");
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/bad5.obj"); }).find("bad5.obj:4: bad vertex reference"),
            std::string::npos);
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir + "/missing.obj"); }).find("cannot open"), std::string::npos);
}

TEST(Obj, HostileFilesAreRefusedOrCleaned) {
  const std::string dir = test_dir();
  const auto error_of = [&](const std::string& name, const std::string& text, size_t max_triangles = shaft::kMaxObjTriangles) {
    write_text(dir + "/" + name, text);
    return input_error_of([&] { shaft::read_obj(dir + "/" + name, max_triangles); });
  };
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  EXPECT_NE(error_of("e.obj", "").find("e.obj: the OBJ file is empty"), std::string::npos);
  EXPECT_NE(error_of("c.obj", "# only a comment\n\n").find("c.obj: no faces in OBJ file"), std::string::npos);
  EXPECT_NE(error_of("n.obj", "v 0 nan 0\n").find("n.obj:1: expected \"v x y z\" with finite numbers, found \"v 0 nan 0\""),
            std::string::npos);
  EXPECT_NE(error_of("i.obj", "v 0 0 -inf\n").find("i.obj:1: expected"), std::string::npos);
  EXPECT_NE(error_of("o.obj", "v 0 0 1e999\n").find("o.obj:1: expected"), std::string::npos);
  EXPECT_NE(error_of("h.obj", "v 1e300 0 0\n").find("h.obj:1: vertex (1e+300, 0, 0) lies beyond the ±1e15"),
            std::string::npos);
  EXPECT_EQ(error_of("ok.obj", tri + "v 1e15 -1e15 0\nf 1 2 4\n"), "");  // the limit itself is fine
  EXPECT_NE(error_of("z.obj", tri + "f 1 2 0\n").find("z.obj:4: bad vertex reference \"0\""), std::string::npos);
  EXPECT_NE(error_of("r.obj", tri + "f 1 2 99999999999999999999\n").find("r.obj:4: vertex index"), std::string::npos);
  EXPECT_NE(error_of("m.obj", tri + "f -1 -2 -3\nf -1 -2 -4\n").find("m.obj:5: vertex index -4 out of range (3 vertices so far)"),
            std::string::npos);
  EXPECT_NE(error_of("d.obj", tri + "v 2 0 0\nf 1 2 4\nf 3 3 3\nf 1 1 2\n").find("d.obj: all 3 triangles are degenerate"),
            std::string::npos);
  // Degenerate faces among good ones are dropped and counted; a polygon keeps its good fans.
  write_text(dir + "/mixed.obj", tri + "v 2 0 0\nf 1 2 4\nf 1 2 3\nf 1 1 2 3\n");
  const shaft::Mesh m = shaft::read_obj(dir + "/mixed.obj");
  EXPECT_EQ(m.triangles.size(), 2u);  // (1 2 3) and the fan (1 2 3) of the quad "1 1 2 3"
  EXPECT_EQ(m.degenerate, 2u);        // (1 2 4) is collinear, (1 1 2) repeats a vertex
  // The triangle limit: refused at the first triangle beyond it, naming the line.
  std::string many = tri;
  for (int i = 0; i < 5; ++i) many += "f 1 2 3\n";
  EXPECT_EQ(error_of("many.obj", many, 5), "");
  EXPECT_NE(error_of("many.obj", many + "f 1 2 3\n", 5).find("many.obj:9: more than 5 triangles"), std::string::npos);
  EXPECT_NE(error_of("verts.obj", tri + "v 0 0 1\n", 1).find("verts.obj:4: more than 3 vertices"), std::string::npos);
  // A directory is not an OBJ file.
  EXPECT_NE(input_error_of([&] { shaft::read_obj(dir); }).find("not a regular file"), std::string::npos);
}

// Blender's default OBJ export writes world (x, y, z) as (x, z, −y) (forward −Z, up +Y);
// `up_axis: "y"` reads such a file back into shaft's Z-up world, before the item's transform.
TEST(Obj, UpAxisYReadsBlendersDefaultExport) {
  const std::string dir = test_dir();
  const std::vector<shaft::dvec3> world{{1, 2, 3}, {-4, 0.5, 0}, {0, -1, 7}};
  std::string yup, zup;
  for (const auto& w : world) {
    yup += "v " + std::to_string(w.x) + " " + std::to_string(w.z) + " " + std::to_string(-w.y) + "\n";
    zup += "v " + std::to_string(w.x) + " " + std::to_string(w.y) + " " + std::to_string(w.z) + "\n";
  }
  write_text(dir + "/yup.obj", yup + "f 1 2 3\n");
  write_text(dir + "/zup.obj", zup + "f 1 2 3\n");
  shaft::GeometryItem y, z;
  y.kind = z.kind = shaft::GeometryKind::kObj;
  y.path = dir + "/yup.obj";
  y.up_axis = shaft::UpAxis::kY;
  z.path = dir + "/zup.obj";
  for (auto* g : {&y, &z}) {
    g->translate = {0.5, -1, 2};
    g->rotate_deg = {0, 0, 90};
  }
  const shaft::Mesh my = shaft::build_mesh(y), mz = shaft::build_mesh(z);
  ASSERT_EQ(my.vertices.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    // Z-up: rotated 90° about Z, then translated: (x, y, z) → (−y, x, z) + t.
    const shaft::dvec3 expect = shaft::dvec3(-world[i].y, world[i].x, world[i].z) + shaft::dvec3(0.5, -1, 2);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(my.vertices[i][k], expect[k], 1e-5) << i;
      EXPECT_NEAR(mz.vertices[i][k], expect[k], 1e-5) << i;
    }
  }
  // Without up_axis the Y-up file lands on its side: the default is z, and it is a real default.
  shaft::GeometryItem wrong = y;
  wrong.up_axis = shaft::UpAxis::kZ;
  EXPECT_GT(std::fabs(shaft::build_mesh(wrong).vertices[0].z - my.vertices[0].z), 1.0);
  // The scene key: default z, y accepted, anything else named.
  Json doc = {{"version", 1},
              {"lights", Json::array({{{"type", "point"}}})},
              {"geometry", Json::array({{{"type", "obj"}, {"path", "yup.obj"}}, {{"type", "obj"}, {"path", "yup.obj"}, {"up_axis", "y"}}})},
              {"volume", {{"path", "none.vdb"}}}};
  const shaft::Scene s = shaft::parse_scene(doc, dir + "/scene.json", dir);
  EXPECT_EQ(s.geometry[0].up_axis, shaft::UpAxis::kZ);
  EXPECT_EQ(s.geometry[1].up_axis, shaft::UpAxis::kY);
  EXPECT_EQ(s.resolved["geometry"][1]["up_axis"], "y");
  doc["geometry"][1]["up_axis"] = "Y+";
  EXPECT_NE(input_error_of([&] { shaft::parse_scene(doc, dir + "/scene.json", dir); }).find("up_axis"),
            std::string::npos);
}

// camera.pixel_aspect widens every pixel: the image spans width · pixel_aspect / height times
// the vertical extent. Depth of a wall facing the camera, checked against the pinhole formula.
TEST(Camera, PixelAspectWidensTheFrame) {
  const std::string dir = test_dir();
  GridSpec g;
  g.with_direction = false;
  g.lo = openvdb::Coord(-5, -5, -5);
  g.hi = openvdb::Coord(5, 5, 5);
  write_grid(dir + "/v.vdb", g);
  for (const double pa : {1.0, 2.0, 0.5}) {
    const int w = 12, h = 8;
    const double fov = 50, dist = 4;
    Json doc = {{"version", 1},
                {"camera", {{"from", {0, -dist, 0}}, {"to", {0, 0, 0}}, {"up", {0, 0, 1}}, {"fov", fov},
                            {"resolution", {w, h}}, {"pixel_aspect", pa}}},
                {"lights", Json::array({{{"type", "point"}, {"position", {0, -1, 0}}}})},
                {"geometry", Json::array({{{"type", "quad"}, {"corner", {-50, 0, -50}}, {"u", {100, 0, 0}}, {"v", {0, 0, 100}}}})},
                {"volume", {{"path", "v.vdb"}}},
                {"model", {{"is_gain", 0.0}}}};
    const shaft::Frame f = render_doc(doc, dir);
    const double t = std::tan(fov * M_PI / 360.0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double u = (2.0 * (x + 0.5) / w - 1.0) * t * w * pa / h, v = (1.0 - 2.0 * (y + 0.5) / h) * t;
        EXPECT_NEAR(f.depth[size_t(y) * w + x], dist * std::sqrt(1 + u * u + v * v), 1e-4) << pa << " " << x << "," << y;
      }
  }
}

TEST(Geometry, WorldCoordinatesBeyondFloatRangeAreRefused) {
  shaft::GeometryItem box;
  box.kind = shaft::GeometryKind::kBox;
  box.scale = {1e16, 1, 1};
  EXPECT_NE(input_error_of([&] { shaft::Geometry g({box}); }).find("geometry[0]: box: corner lies at (-5e+15"),
            std::string::npos)
      << input_error_of([&] { shaft::Geometry g({box}); });
  shaft::GeometryItem quad;
  quad.kind = shaft::GeometryKind::kQuad;
  quad.corner = {0, 0, 2e15};
  EXPECT_NE(input_error_of([&] { shaft::Geometry g({quad, quad}); }).find("geometry[0]: quad: corner lies at"),
            std::string::npos);
  // Huge but representable scenes still build and intersect.
  box.scale = {1e12, 1e12, 1e12};
  const shaft::Geometry g({box});
  shaft::SurfaceHit hit;
  EXPECT_TRUE(g.intersect({0.5, 0.5, 1e13}, {0, 0, -1}, 0, 1e30, hit));
}

TEST(Geometry, BoxAndQuadHitsAndOcclusion) {
  shaft::GeometryItem box;
  box.kind = shaft::GeometryKind::kBox;
  box.box_min = {-1, -1, -1};
  box.box_max = {1, 1, 1};
  box.rotate_deg = {0, 0, 45};  // about its centre: the x-extent becomes √2
  shaft::GeometryItem quad;
  quad.kind = shaft::GeometryKind::kQuad;
  quad.corner = {-5, -5, -3};
  quad.edge_u = {10, 0, 0};
  quad.edge_v = {0, 10, 0};
  quad.casts_shadow = false;
  const shaft::Geometry g({box, quad});
  EXPECT_TRUE(g.has_casters());
  EXPECT_EQ(g.triangle_count(), 12u + 2u);  // the box is seen and casts: counted once
  shaft::SurfaceHit hit;
  ASSERT_TRUE(g.intersect({-5, 0, 0}, {1, 0, 0}, 0, 1e30, hit));
  EXPECT_NEAR(hit.t, 5 - std::sqrt(2.0), 1e-5);
  EXPECT_NEAR(hit.normal.x, -std::sqrt(0.5), 1e-5);  // facing the ray's origin
  ASSERT_TRUE(g.intersect({3, 3, 0}, {0, 0, -1}, 0, 1e30, hit));
  EXPECT_NEAR(hit.t, 3, 1e-5);
  EXPECT_NEAR(hit.normal.z, 1, 1e-6);
  // The quad casts no shadow; the box does.
  EXPECT_FALSE(g.occluded({3, 3, 0}, {0, 0, -1}, 1e-4, 10));
  EXPECT_TRUE(g.occluded({0, 0, 5}, {0, 0, -1}, 1e-4, 10));
  EXPECT_FALSE(g.occluded({0, 0, 5}, {0, 0, -1}, 1e-4, 3.9));  // stops short of the box
}

// The shadow maps trace packets of 16 rays: every hit distance (and miss) is the single
// ray's, bit for bit, over rays aimed at the boxes' edges and corners, grazing faces, in
// packets of every length 1..16, with the boxes rotated so no face is axis-aligned.
TEST(Geometry, RayPacketsHitWhatSingleRaysHit) {
  std::vector<shaft::GeometryItem> items;
  for (int k = 0; k < 4; ++k) {
    shaft::GeometryItem box;
    box.kind = shaft::GeometryKind::kBox;
    box.box_min = {-1.0 + 0.7 * k, -0.5, -0.3 * k};
    box.box_max = {-0.6 + 0.7 * k, 0.5 + 0.1 * k, 0.2};
    box.rotate_deg = {7.0 * k, 11.0 + k, 23.0 * k};
    items.push_back(box);
  }
  const shaft::Geometry g(items);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  size_t hits = 0, rays = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const glm::dvec3 d = glm::normalize(glm::dvec3(u(rng), u(rng), u(rng)) + glm::dvec3(0, 0, 0.2));
    const int n = 1 + trial % 16;
    glm::dvec3 o[16];
    for (int q = 0; q < n; ++q) {
      // Lines through a box's edge region (small offsets from vertices along a random
      // direction) and random lines through the cluster.
      const glm::dvec3 target = trial % 2 ? glm::dvec3(u(rng) * 1.5, u(rng) * 0.8, u(rng) * 0.8)
                                          : glm::dvec3(-1.0 + 0.7 * (q % 4), 0.5, 0.2) + 1e-6 * glm::dvec3(u(rng), u(rng), u(rng));
      o[q] = target - 5.0 * d;
    }
    double t[16];
    g.first_casters(o, n, d, 0.0, std::numeric_limits<double>::infinity(), t);
    for (int q = 0; q < n; ++q) {
      const double one = g.first_caster(o[q], d, 0.0, std::numeric_limits<double>::infinity());
      ASSERT_TRUE(t[q] == one || (std::isinf(t[q]) && std::isinf(one))) << trial << " " << q << ": " << t[q] << " vs " << one;
      hits += std::isfinite(one);
      ++rays;
    }
  }
  EXPECT_GT(hits, rays / 4);
  EXPECT_LT(hits, rays);  // misses too
}

// A slab at z ∈ [3, 3.05] with a slit x ∈ [−0.2, 0.3] (one half an OBJ, one a box), a point
// light at (0, 0, 6), a floor at z = 0 seen from (0, 0, 1.5) straight down. The bottom
// edges bound the rays, so the lit band on the floor is x ∈ [−0.2·2, 0.3·2] = [−0.4, 0.6].
Json slit_scene(const std::string& shadow) {
  return {{"version", 1},
          {"camera", {{"from", {0, 0, 1.5}}, {"to", {0, 0, 0}}, {"up", {0, 1, 0}}, {"fov", 60}, {"resolution", {128, 16}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {0, 0, 6}}, {"intensity", 50}}})},
          {"geometry", Json::array({{{"type", "obj"}, {"path", "left.obj"}},
                                    {{"type", "box"}, {"min", {0.3, -3, 3}}, {"max", {3, 3, 3.05}}},
                                    {{"type", "quad"}, {"corner", {-4, -4, 0}}, {"u", {8, 0, 0}}, {"v", {0, 8, 0}},
                                     {"albedo", {1, 1, 1}}, {"casts_shadow", false}}})},
          {"volume", {{"path", "thin.vdb"}}},
          {"model", {{"is_gain", 0.0}}},
          {"render", {{"step", 1.0}, {"shadow", shadow}, {"shadow_map_size", 1024}, {"shadow_pcf", 1}}}};
}

class Slit : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    // The left half of the slab as an OBJ box (8 vertices, 6 quads).
    write_text(dir_ + "/left.obj",
               "v -3 -3 3\nv -0.2 -3 3\nv -0.2 3 3\nv -3 3 3\nv -3 -3 3.05\nv -0.2 -3 3.05\nv -0.2 3 3.05\nv -3 3 3.05\n"
               "f 1 2 3 4\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n");
    // Dust between the camera and the floor: z ∈ [0.5, 1.0], x, y ∈ [−1.5, 1.5].
    GridSpec g;
    g.voxel_size = 0.05;
    g.lo = openvdb::Coord(-30, -30, 10);
    g.hi = openvdb::Coord(30, 30, 20);
    g.with_direction = false;
    write_grid(dir_ + "/thin.vdb", g);
  }
  // Floor x of pixel column px (pixel centre) on the middle row.
  static double floor_x(double px) {
    const double tan_half = std::tan(30.0 * M_PI / 180.0), aspect = 128.0 / 16.0;
    return 1.5 * (2.0 * px / 128.0 - 1.0) * tan_half * aspect;
  }
  // Sub-pixel positions where the surface radiance of the middle row crosses half the lit level.
  static std::pair<double, double> edges(const shaft::Frame& f) {
    const int y = f.height / 2;
    std::vector<double> row(f.width);
    double peak = 0;
    for (int x = 0; x < f.width; ++x) {
      const size_t i = size_t(y) * f.width + x;
      row[x] = f.rgba[i * 4] - f.io[i * 3] - f.is[i * 3];  // the surface part of the beauty
      peak = std::max(peak, row[x]);
    }
    const double half = 0.5 * peak;
    double left = NAN, right = NAN;
    for (int x = 1; x < f.width; ++x) {
      if (row[x - 1] < half && row[x] >= half && std::isnan(left))
        left = x - 1 + (half - row[x - 1]) / (row[x] - row[x - 1]) + 0.5;
      if (row[x - 1] >= half && row[x] < half) right = x - 1 + (row[x - 1] - half) / (row[x - 1] - row[x]) + 0.5;
    }
    return {left, right};
  }
  std::string dir_;
};

TEST_F(Slit, WedgeEdgesWhereProjectiveGeometryPutsThem) {
  const double pixel = floor_x(1) - floor_x(0);
  for (const char* mode : {"exact", "shadow_map"}) {
    Json doc = slit_scene(mode);
    doc["model"]["io_gain"] = 0.0;
    const shaft::Frame f = render_doc(doc, dir_);
    const auto [l, r] = edges(f);
    ASSERT_FALSE(std::isnan(l) || std::isnan(r)) << mode;
    // Within one pixel of the prediction (the half-level crossing of a step, interpolated).
    EXPECT_NEAR(floor_x(l), -0.4, pixel) << mode;
    EXPECT_NEAR(floor_x(r), 0.6, pixel) << mode;
  }
}

TEST_F(Slit, ShadowMapAgreesWithExactAwayFromEdges) {
  const shaft::Frame a = render_doc(slit_scene("exact"), dir_);
  const shaft::Frame b = render_doc(slit_scene("shadow_map"), dir_);
  EXPECT_GT(a.stats.shadow_queries, b.stats.shadow_queries);
  // Away from the edges visibility is 0 or 1 in both modes and only float rounding may
  // differ: tolerance 0.1% of the lit level. "Away" on the floor: 0.1 world units (≥ 3
  // pixels, 15 shadow-map texels) from the band's edges. In the dust (z ∈ [0.475, 1.025])
  // a pixel's ray is away when, at both ends of its chord, it lies on the same side of the
  // wedge's planes x = −0.2 (6 − z)/3 and x = 0.3 (6 − z)/3, at least a voxel (0.05) off.
  double peak = 0;
  for (float v : a.rgba) peak = std::max(peak, double(v));
  auto side = [](double X, double z, bool& near) {
    const double x = X * (1.5 - z) / 1.5, xl = -0.2 * (6 - z) / 3, xr = 0.3 * (6 - z) / 3;
    near = near || std::fabs(x - xl) < 0.05 || std::fabs(x - xr) < 0.05;
    return x > xl && x < xr;
  };
  int compared_floor = 0, compared_dust = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      const double fx = floor_x(x + 0.5);
      const size_t i = size_t(y) * a.width + x;
      if (std::fabs(fx + 0.4) > 0.1 && std::fabs(fx - 0.6) > 0.1) {
        for (int c = 0; c < 3; ++c)
          EXPECT_NEAR(a.rgba[i * 4 + c] - a.io[i * 3 + c], b.rgba[i * 4 + c] - b.io[i * 3 + c], 1e-3 * peak)
              << x << "," << y;
        ++compared_floor;
      }
      bool near = false;
      if (side(fx, 0.475, near) == side(fx, 1.025, near) && !near) {
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.io[i * 3 + c], b.io[i * 3 + c], 1e-3 * peak) << x << "," << y;
        ++compared_dust;
      }
    }
  EXPECT_GT(compared_floor, a.width * a.height / 2);
  EXPECT_GT(compared_dust, a.width * a.height / 2);
}

}  // namespace
