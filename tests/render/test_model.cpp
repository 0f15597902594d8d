// The paper's model finished (issue 12, docs/model.md "Units and spaces" and step 4): the
// particle cell `unit` (a look that survives re-baking), no light through walls, the
// specular line of Eq. 8, coloured β and the density-weighted I_o.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <glm/geometric.hpp>
#include <glm/vector_relational.hpp>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include "render_fixtures.h"
#include "shaft/bake/bake.h"
#include "shaft/bake/recipe.h"
#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"
#include "shaft/render/paper_model.h"
#include "shaft/render/lights.h"
#include "shaft/render/visibility.h"
#include "shaft/sun05/sun05.h"

namespace {

using shaft::Json;
using namespace shaft_test;

// ---- the particle cell ----------------------------------------------------------------

// A box of white-driver dust whose faces lie on particle-cell boundaries: cells of U are
// centred on multiples of U, so [−7.5 U, 7.5 U]³ holds 15³ whole cells, and at any voxel
// size U/k with k odd the voxels tile the cells exactly.
constexpr double kUnit = 0.06;

Json cell_recipe(double voxel, double unit) {
  Json r = {{"version", 1},
            {"seed", 3},
            {"domain", {{"shape", "box"}, {"min", {-7.5 * kUnit, -7.5 * kUnit, -7.5 * kUnit}},
                        {"max", {7.5 * kUnit, 7.5 * kUnit, 7.5 * kUnit}}, {"voxel_size", voxel}}},
            {"density", {{"mu", 1.2}, {"sigma", 0.6}}}};
  if (unit > 0) r["domain"]["unit"] = unit;
  r["direction"] = {{"store", "grid"}};  // FinerVoxelsSampleTheSameField reads the stored vectors
  return r;
}

std::string bake_to(const std::string& dir, const std::string& name, const Json& recipe_doc) {
  const shaft::Recipe recipe = shaft::parse_recipe(recipe_doc, dir + "/" + name + ".recipe.json");
  const shaft::BakedGrids grids = shaft::bake(recipe, shaft::null_progress());
  const std::string path = dir + "/" + name + ".vdb";
  shaft::write_baked(recipe, grids, path);
  return path;
}

// A point light above the dust, the camera outside it; I_o and I_s both on.
Json cell_scene(const std::string& vdb, double step_voxels, const std::string& filter, int neighbours) {
  return {{"version", 1},
          {"camera", {{"from", {0.1, -2.0, 0.3}}, {"to", {0.0, 0.0, 0.0}}, {"fov", 30}, {"resolution", {48, 40}}}},
          {"lights", Json::array({{{"type", "point"}, {"position", {0.2, 0.3, 1.5}}, {"intensity", 4.0}}})},
          {"volume", {{"path", vdb}}},
          {"model", {{"neighbours", neighbours}}},
          {"render", {{"step", step_voxels}, {"density_filter", filter}, {"spp", 1}}}};
}

// Σ|a − b| / Σ|b| over one layer.
double rel_l1(const std::vector<float>& a, const std::vector<float>& b) {
  double num = 0, den = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    num += std::fabs(double(a[i]) - b[i]);
    den += std::fabs(double(b[i]));
  }
  return den > 0 ? num / den : 0;
}

double layer_sum(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += x;
  return s;
}

TEST(ParticleCell, FinerVoxelsSampleTheSameField) {
  // The particle field (docs/bake.md): the cells' values interpolated trilinearly between
  // their centres, which is what OpenVDB's BoxSampler reads from the bake at voxel = unit.
  // At unit = 3 voxels (and 2), each fine voxel holds that lookup of the coarse grid at its
  // centre; the voxels on cell centres hold the cells' own values exactly.
  const std::string dir = test_dir();
  openvdb::initialize();
  const std::string coarse = bake_to(dir, "coarse", cell_recipe(kUnit, kUnit));
  auto dc = shaft::read_float_grid(coarse, "density");
  openvdb::io::File fc(coarse);
  fc.open();
  auto vc = openvdb::gridPtrCast<openvdb::Vec3SGrid>(fc.readGrid("direction"));
  ASSERT_TRUE(vc);
  auto ac = dc->getConstAccessor();
  auto wc = vc->getConstAccessor();
  openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> ds(ac, dc->transform());
  openvdb::tools::GridSampler<openvdb::Vec3SGrid::ConstAccessor, openvdb::tools::BoxSampler> vs(wc, vc->transform());
  for (int k : {2, 3}) {
    SCOPED_TRACE(k);
    const std::string fine = bake_to(dir, "fine" + std::to_string(k), cell_recipe(kUnit / k, kUnit));
    auto df = shaft::read_float_grid(fine, "density");
    openvdb::io::File ff(fine);
    ff.open();
    auto vf = openvdb::gridPtrCast<openvdb::Vec3SGrid>(ff.readGrid("direction"));
    ASSERT_TRUE(vf);
    auto wf = vf->getConstAccessor();
    size_t interior = 0, centres = 0;
    double max_dir_err = 0;
    for (auto it = df->cbeginValueOn(); it; ++it) {
      const openvdb::Coord f = it.getCoord();
      // Interior: the coarse cells around the voxel are the box's (|cell| ≤ 7); beyond, the
      // field goes on into cells the coarse bake leaves inactive.
      if (std::abs(f.x()) > 7 * k || std::abs(f.y()) > 7 * k || std::abs(f.z()) > 7 * k) continue;
      const openvdb::Vec3d p = df->transform().indexToWorld(f);
      ASSERT_NEAR(*it, ds.wsSample(p), 2e-7) << f;
      if (f.x() % k == 0 && f.y() % k == 0 && f.z() % k == 0) {
        ASSERT_EQ(*it, ac.getValue(openvdb::Coord(f.x() / k, f.y() / k, f.z() / k)));
        ASSERT_EQ(wf.getValue(f), wc.getValue(openvdb::Coord(f.x() / k, f.y() / k, f.z() / k)));
        ++centres;
      }
      openvdb::Vec3d g = vs.wsSample(p);
      ASSERT_GT(g.length(), 1e-3);
      g.normalize();
      const openvdb::Vec3s d = wf.getValue(f);
      ASSERT_NEAR(double(d.length()), 1.0, 1e-6);
      max_dir_err = std::max(max_dir_err, (openvdb::Vec3d(d) - g).length());
      ++interior;
    }
    EXPECT_LT(max_dir_err, 1e-5);
    EXPECT_EQ(centres, size_t(15 * 15 * 15));
    EXPECT_GT(interior, size_t(14 * 14 * 14 * k * k * k));
    // The unit and the field are recorded on the grids.
    EXPECT_DOUBLE_EQ(df->metaValue<double>("shaft:unit"), kUnit);
    EXPECT_EQ(df->metaValue<std::string>("shaft:particle_field"), "trilinear");
  }
  EXPECT_DOUBLE_EQ(dc->metaValue<double>("shaft:unit"), kUnit);
}

TEST(ParticleCell, UnitEqualToTheVoxelIsTodaysGridAndImage) {
  // A recipe without `unit` at voxel 0.02 (the default unit) and one with unit = voxel size
  // bake the same voxels, and a grid
  // that records no unit (a foreign file, or one baked before the key existed) renders as
  // one that records unit = voxel size.
  const std::string dir = test_dir();
  const std::string a = bake_to(dir, "a", cell_recipe(0.02, 0));
  const std::string b = bake_to(dir, "b", cell_recipe(0.02, 0.02));
  auto ga = shaft::read_float_grid(a, "density"), gb = shaft::read_float_grid(b, "density");
  ASSERT_EQ(ga->activeVoxelCount(), gb->activeVoxelCount());
  auto acc = gb->getConstAccessor();
  for (auto it = ga->cbeginValueOn(); it; ++it) ASSERT_EQ(acc.getValue(it.getCoord()), *it);
  // The white driver at unit = voxel is the voxel hash of old (bake.cpp's fast path).
  GridSpec g;
  g.voxel_size = 0.05;
  g.hi = openvdb::Coord(23);
  g.field = [](const openvdb::Coord& c) { return 0.2f + 0.6f * float((c.x() * 7 + c.y() * 3 + c.z()) % 5) / 4.f; };
  write_grid(dir + "/old.vdb", g);
  Json s = {{"version", 1},
            {"camera", {{"from", {0.6, -2.5, 0.6}}, {"to", {0.6, 0.6, 0.6}}, {"fov", 35}, {"resolution", {32, 24}}}},
            {"lights", Json::array({{{"type", "point"}, {"position", {0.6, 0.6, 2.5}}, {"intensity", 3.0}}})},
            {"volume", {{"path", "old.vdb"}}},
            {"model", {{"neighbours", 2}}}};
  shaft::Scene scene;
  const shaft::Frame f0 = render_doc(s, dir, &scene);
  s["model"]["unit"] = 0.05;
  const shaft::Frame f1 = render_doc(s, dir);
  ASSERT_EQ(f0.rgba.size(), f1.rgba.size());
  EXPECT_GT(layer_sum(f0.is), 0);
  for (size_t i = 0; i < f0.rgba.size(); ++i) ASSERT_EQ(f0.rgba[i], f1.rgba[i]) << i;
}

TEST(ParticleCell, ConvergesAsTheVoxelShrinks) {
  const std::string dir = test_dir();
  // Voxels U, U/3, U/5: 15³, 45³, 75³ voxels of the same 15³ cells.
  const int ks[] = {1, 3, 5};
  std::string vdb[3];
  for (int i = 0; i < 3; ++i)
    vdb[i] = bake_to(dir, "k" + std::to_string(ks[i]), cell_recipe(kUnit / ks[i], kUnit));

  // Before the particle cell (unit = voxel), the same re-bake changed the look: I_s grew as
  // 1/voxel² (docs/model.md). Measured here for contrast: ΣI_s at U/3 vs U with unit = voxel.
  const std::string old1 = bake_to(dir, "old1", cell_recipe(kUnit, kUnit));
  const std::string old3 = bake_to(dir, "old3", cell_recipe(kUnit / 3, kUnit / 3));
  const shaft::Frame o1 = render_doc(cell_scene(old1, 0.2, "nearest", 2), dir);
  const shaft::Frame o3 = render_doc(cell_scene(old3, 0.6, "nearest", 2), dir);
  const double old_ratio = layer_sum(o3.is) / layer_sum(o1.is);
  EXPECT_GT(old_ratio, 2.0);

  // The preview's knobs (trilinear, step 1 voxel) against a converged render of the
  // finest bake (step 0.25 voxel): trilinear filtering blurs each cell edge over a voxel and
  // the step is a voxel, so the error is first order in the voxel and falls as it shrinks.
  const shaft::Frame ref = render_doc(cell_scene(vdb[2], 0.25, "trilinear", 2), dir);
  double err[3];
  for (int i = 0; i < 3; ++i) {
    const shaft::Frame f = render_doc(cell_scene(vdb[i], 1.0, "trilinear", 2), dir);
    err[i] = rel_l1(f.rgba, ref.rgba);
  }
  std::printf("particle cell: preview error vs converged: U %.4f, U/3 %.4f, U/5 %.4f; unit = voxel re-bake "
              "U -> U/3 multiplied I_s by %.2f\n",
              err[0], err[1], err[2], old_ratio);
  EXPECT_LT(err[1], err[0] / 1.5);
  EXPECT_LT(err[2], err[1]);
  EXPECT_LT(err[2], 0.05);
}

// ---- one particle field, whatever the voxel (issue 30) ------------------------------------

// 28 × 36 × 24 cells of U = 0.05 under a sun from straight above that a ceiling with a slot
// (z = 1.25, above the box; the slot 0.5 × 1 wide) and a floor (z = 0.15), both shadow
// casters the camera does not see, turn into a column of light: the neighbour reach (7 U)
// around it stays inside the box, and no camera ray meets the box's top face inside the
// column, so the faces, where bakes at different voxels end differently, play no part. The
// camera looks along the slot's length (a metre of lit dust per ray). Shadows are exact: a
// shadow map's extent follows the bake's leaf clusters, which moved ΣI_o by 1.7 % (preview)
// and 2.5 % (draft) between these bakes through the texels at the slot's edges: a voxel
// dependence of the shadow-map knob, not of the particle field.
constexpr double kFieldUnit = 0.05;

Json field_recipe(int k) {
  return {{"version", 1},
          {"seed", 5},
          {"domain", {{"shape", "box"}, {"min", {-0.7, -0.9, 0.0}}, {"max", {0.7, 0.9, 1.2}},
                      {"voxel_size", kFieldUnit / k}, {"unit", kFieldUnit}}},
          {"density", {{"mu", 1.2}, {"sigma", 0.6}}}};
}

Json field_scene(const std::string& vdb, const std::string& preset, int seed) {
  auto quad = [](double x0, double y0, double z, double du, double dv) {
    return Json{{"type", "quad"}, {"corner", {x0, y0, z}}, {"u", {du, 0, 0}}, {"v", {0, dv, 0}}, {"visible", false}};
  };
  return {{"version", 1},
          {"camera", {{"from", {0.2, -4.0, 0.57}}, {"to", {0.0, 0.0, 0.57}}, {"fov", 14}, {"resolution", {96, 72}}}},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {0, 0, -1}}, {"intensity", 2.0}}})},
          {"geometry", Json::array({quad(-1, -1.5, 0.15, 2, 3),                                     // floor
                                    quad(-1, -1.5, 1.25, 0.75, 3), quad(0.25, -1.5, 1.25, 0.75, 3),  // ceiling
                                    quad(-0.25, -1.5, 1.25, 0.5, 1.0), quad(-0.25, 0.5, 1.25, 0.5, 1.0)})},
          {"volume", {{"path", vdb}}},
          {"model", {{"io_gain", 0.25}}},
          {"render", {{"preset", preset}, {"seed", seed}, {"shadow", "exact"}}}};
}

// √(Σ(a − b)² / Σb²) over the R, G, B of the beauty.
double rel_rmse(const std::vector<float>& a, const std::vector<float>& b) {
  double num = 0, den = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (i % 4 == 3) continue;
    num += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    den += double(b[i]) * b[i];
  }
  return std::sqrt(num / den);
}

TEST(ParticleField, SameLookAtVoxelsUHalfAndQuarterUnderEveryPreset) {
  const std::string dir = test_dir();
  const int ks[] = {1, 2, 4};
  std::string vdb[3];
  for (int i = 0; i < 3; ++i) vdb[i] = bake_to(dir, "f" + std::to_string(ks[i]), field_recipe(ks[i]));
  for (const char* preset : {"draft", "preview", "final"}) {
    SCOPED_TRACE(preset);
    shaft::Frame f[3];
    for (int i = 0; i < 3; ++i) f[i] = render_doc(field_scene(vdb[i], preset, 0), dir);
    const double io0 = layer_sum(f[0].io), is0 = layer_sum(f[0].is);
    ASSERT_GT(io0, 0);
    ASSERT_GT(is0, 0.05 * io0);  // both terms matter
    // The seed-to-seed noise of each of the two renders (the step is a voxel: the U/2 render
    // has half the samples per ray of the U/4 one, and more noise). Two renders of one
    // picture differ by the RMS of their noises; two pictures differ by more.
    const double n_half = rel_rmse(render_doc(field_scene(vdb[1], preset, 1), dir).rgba, f[1].rgba);
    const double n_quarter = rel_rmse(render_doc(field_scene(vdb[2], preset, 1), dir).rgba, f[2].rgba);
    const double noise = std::sqrt(0.5 * (n_half * n_half + n_quarter * n_quarter));
    const double half_quarter = rel_rmse(f[1].rgba, f[2].rgba);
    std::printf("%s: sum I_o U/2, U/4 vs U: x%.4f x%.4f; sum I_s: x%.4f x%.4f; rel. RMSE U/2 vs U/4 %.4f, "
                "seed 0 vs 1 at U/2 %.4f, at U/4 %.4f\n",
                preset, layer_sum(f[1].io) / io0, layer_sum(f[2].io) / io0, layer_sum(f[1].is) / is0,
                layer_sum(f[2].is) / is0, half_quarter, n_half, n_quarter);
    for (int i = 0; i < 3; ++i)
      for (int j = i + 1; j < 3; ++j) {
        EXPECT_NEAR(layer_sum(f[j].io) / layer_sum(f[i].io), 1.0, 0.02) << ks[i] << " " << ks[j];
        EXPECT_NEAR(layer_sum(f[j].is) / layer_sum(f[i].is), 1.0, 0.02) << ks[i] << " " << ks[j];
      }
    EXPECT_LE(half_quarter, 2.0 * noise);
  }
}

// Luminance of the beauty's p-th percentile (Rec. 709 weights).
double luminance_percentile(const shaft::Frame& f, double p) {
  std::vector<double> y;
  for (size_t i = 0; i + 3 < f.rgba.size(); i += 4)
    y.push_back(0.2126 * f.rgba[i] + 0.7152 * f.rgba[i + 1] + 0.0722 * f.rgba[i + 2]);
  std::sort(y.begin(), y.end());
  return y[size_t(p * double(y.size() - 1))];
}

TEST(DefaultUnit, ChangingTheVoxelSizeAloneKeepsTheLook) {
  // A recipe that leaves domain.unit unset bakes cells of 0.02 at any voxel size, records
  // them, and draws the same picture at voxel 0.02 and 0.01 (with the unit following the
  // voxel, as before, I_s grew ~4x for this halving: ConvergesAsTheVoxelShrinks measures it).
  const std::string dir = test_dir();
  std::string vdb[2];
  const double voxels[] = {0.02, 0.01};
  for (int i = 0; i < 2; ++i) {
    Json r = field_recipe(1);
    r["domain"].erase("unit");
    r["domain"]["voxel_size"] = voxels[i];
    const shaft::Recipe rec = shaft::parse_recipe(r, dir + "/d.recipe.json");
    EXPECT_DOUBLE_EQ(rec.domain.unit, shaft::kDefaultUnit);
    vdb[i] = bake_to(dir, "d" + std::to_string(i), r);
    EXPECT_DOUBLE_EQ(shaft::read_float_grid(vdb[i], "density")->metaValue<double>("shaft:unit"), 0.02);
  }
  const shaft::Frame a = render_doc(field_scene(vdb[0], "preview", 0), dir);
  const shaft::Frame b = render_doc(field_scene(vdb[1], "preview", 0), dir);
  const double io = layer_sum(b.io) / layer_sum(a.io), is = layer_sum(b.is) / layer_sum(a.is);
  const double p99 = luminance_percentile(b, 0.99) / luminance_percentile(a, 0.99);
  std::printf("default unit: voxel 0.02 -> 0.01: sum I_o x%.4f, sum I_s x%.4f, p99 luminance x%.4f\n", io, is, p99);
  // Bound: 2 % for the sums (the U -> U/2 test above), 5 % for the 99th percentile of a
  // 96x72 image (70 pixels above it, 1-spp noise of a few % each).
  EXPECT_NEAR(io, 1.0, 0.02);
  EXPECT_NEAR(is, 1.0, 0.02);
  EXPECT_NEAR(p99, 1.0, 0.05);
}

// ---- edges only where the dust ends (issue 30) --------------------------------------------

// A box of dust under a spot much wider than it, seen from 10 m: with a hard edge the box's
// side faces are the sharpest thing in the picture; with domain.falloff (d̄ and the constant
// I_o ramp to 0 over the last 0.2 m inside the faces) they are no sharper than the dust.
Json soft_recipe(double falloff) {
  return {{"version", 1},
          {"seed", 2},
          {"domain", {{"shape", "box"}, {"min", {-0.5, -0.5, 0.0}}, {"max", {0.5, 0.5, 1.0}}, {"voxel_size", 0.02},
                      {"unit", 0.02}, {"falloff", falloff}}}};
}

Json soft_scene(const std::string& vdb) {
  return {{"version", 1},
          {"camera", {{"from", {0.0, -10.0, 0.5}}, {"to", {0.0, 0.0, 0.5}}, {"fov", 8}, {"resolution", {96, 72}}}},
          {"lights", Json::array({{{"type", "spot"}, {"position", {0.0, 0.0, 3.0}}, {"direction", {0, 0, -1}},
                                   {"cone_angle", 45}, {"soft_edge", 5}, {"intensity", 4.0}}})},
          {"volume", {{"path", vdb}}},
          {"render", {{"preset", "preview"}}}};
}

struct EdgeSharpness {
  double edge = 0, inside = 0;  // per row, the largest step between neighbouring pixels; median over rows
};

// `support`: the hard-edged render, whose I_o marks the box's silhouette in each row.
EdgeSharpness edge_sharpness(const shaft::Frame& f, const shaft::Frame& support, int band) {
  const int w = f.width, h = f.height;
  std::vector<double> edge, inside;
  for (int y = h / 2 - 10; y < h / 2 + 10; ++y) {  // rows of z ∈ ~[0.2, 0.8]
    auto lum = [&](int x) {
      const float* p = &f.rgba[4 * (size_t(y) * w + x)];
      return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
    };
    int l = w, r = -1;
    for (int x = 0; x < w; ++x)
      if (support.io[3 * (size_t(y) * w + x) + 1] > 0) l = std::min(l, x), r = std::max(r, x);
    if (r - l < 3 * band) continue;
    double e = 0, in = 0;
    for (int x = std::max(0, l - 2); x < l + band; ++x) e = std::max(e, std::fabs(lum(x + 1) - lum(x)));
    for (int x = r - band; x < std::min(w - 1, r + 2); ++x) e = std::max(e, std::fabs(lum(x + 1) - lum(x)));
    const int c = (l + r) / 2;
    for (int x = c - band; x < c + band; ++x) in = std::max(in, std::fabs(lum(x + 1) - lum(x)));
    edge.push_back(e);
    inside.push_back(in);
  }
  EdgeSharpness s;
  if (edge.empty()) return s;
  std::sort(edge.begin(), edge.end());
  std::sort(inside.begin(), inside.end());
  s.edge = edge[edge.size() / 2];
  s.inside = inside[inside.size() / 2];
  return s;
}

TEST(SoftBoundary, NoBoxFaceInABeamWiderThanTheDust) {
  const std::string dir = test_dir();
  const std::string hard = bake_to(dir, "hard", soft_recipe(0.0));
  const std::string soft = bake_to(dir, "soft", soft_recipe(0.2));
  // The ramp is in the grid: d̄ is 0 on the faces' voxels, and the boundary is recorded.
  auto g = shaft::read_float_grid(soft, "density");
  EXPECT_TRUE(g->metaValue<std::string>("shaft:boundary").find("\"falloff\":0.2") != std::string::npos);
  EXPECT_FALSE(shaft::read_float_grid(hard, "density")->getMetadata<openvdb::StringMetadata>("shaft:boundary") != nullptr);
  EXPECT_EQ(g->tree().getValue(openvdb::Coord(25, 0, 25)), 0.f);  // x = 0.5, the face
  const shaft::Frame fh = render_doc(soft_scene(hard), dir);
  const shaft::Frame fs = render_doc(soft_scene(soft), dir);
  // 0.2 m at 10 m is ~11 pixels here: bands of 12.
  const EdgeSharpness h = edge_sharpness(fh, fh, 12), s = edge_sharpness(fs, fh, 12);
  std::printf("largest step between pixels, median over rows: hard edge %.4f (inside %.4f), falloff 0.2: %.4f "
              "(inside %.4f)\n",
              h.edge, h.inside, s.edge, s.inside);
  ASSERT_GT(h.inside, 0);
  EXPECT_GT(h.edge, 1.2 * h.inside);  // the defect: the face is sharper than the dust (1.49x measured)
  EXPECT_LE(s.edge, s.inside);        // with the soft boundary it is not
  // The dust inside the ramp keeps its look: the centre column's brightness is the same.
  double ch = 0, cs = 0;
  for (int y = fh.height / 2 - 10; y < fh.height / 2 + 10; ++y) {
    ch += fh.io[3 * (size_t(y) * fh.width + fh.width / 2) + 1];
    cs += fs.io[3 * (size_t(y) * fs.width + fs.width / 2) + 1];
  }
  EXPECT_NEAR(cs / ch, 0.8, 0.1);  // the centre ray crosses 0.2 m of ramp at the front and back (of 1 m)
}

TEST(SoftBoundary, AMalformedBoundaryIsAnInputErrorNamingIt) {
  const std::string dir = test_dir();
  const std::string soft = bake_to(dir, "soft", soft_recipe(0.2));
  openvdb::io::File in(soft);
  in.open();
  openvdb::GridPtrVec grids;
  for (const char* name : {"density", "direction"})
    if (in.hasGrid(name)) grids.push_back(in.readGrid(name));  // hashed directions: density alone
  in.close();
  grids[0]->insertMeta("shaft:boundary", openvdb::StringMetadata(R"({"shape": "blob", "falloff": 0.2})"));
  const std::string bad = dir + "/bad.vdb";
  openvdb::io::File(bad).write(grids);
  try {
    render_doc(soft_scene(bad), dir);
    FAIL() << "no error";
  } catch (const shaft::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("shaft:boundary"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.vdb"), std::string::npos) << e.what();
  }
}

// ---- no light through walls --------------------------------------------------------------

// A 32³ dust box (voxel 0.1: [−0.05, 3.15]³) split by a wall x ∈ [1.55, 1.65] that reaches
// past it on every side; a directional light travels −x, so the part x < 1.55 is dark.
// The camera sees only that dark part (rays within x ∈ [0.3, 1.3], the nearest 0.25 from
// the wall: inside the neighbour reach k_c·unit = 0.7).
Json wall_scene(double wall_x, bool occlusion, const std::string& shadow) {
  return {{"version", 1},
          {"camera", {{"from", {0.8, -5.0, 1.6}}, {"to", {0.8, 1.6, 1.6}}, {"fov", 8}, {"resolution", {24, 24}}}},
          {"lights", Json::array({{{"type", "directional"}, {"direction", {-1, 0, 0}}, {"intensity", 2.0}}})},
          {"geometry", Json::array({{{"type", "box"}, {"min", {wall_x - 0.05, -2, -2}}, {"max", {wall_x + 0.05, 6, 6}},
                                     {"visible", false}}})},
          {"volume", {{"path", "box.vdb"}}},
          {"model", {{"neighbour_occlusion", occlusion}, {"neighbours", 2}}},
          {"render", {{"shadow", shadow}, {"step", 0.5}}}};
}

class Walls : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test_dir();
    GridSpec g;
    g.density = 0.4f;
    write_grid(dir_ + "/box.vdb", g);
  }
  std::string dir_;
};

TEST_F(Walls, NoLightLeaksThroughAWallInsideTheDust) {
  for (const char* shadow : {"exact", "shadow_map"}) {
    SCOPED_TRACE(shadow);
    const shaft::Frame leak = render_doc(wall_scene(1.6, false, shadow), dir_);
    const shaft::Frame tight = render_doc(wall_scene(1.6, true, shadow), dir_);
    // Without the test, neighbours across the wall light the dark side (the defect).
    EXPECT_GT(layer_sum(leak.is), 0);
    EXPECT_EQ(leak.stats.segment_queries, 0u);
    // With it: not one photon on the dark side (I_o is shadowed there in both).
    EXPECT_EQ(layer_sum(tight.io), 0.0);
    EXPECT_EQ(layer_sum(tight.is), 0.0);
    EXPECT_GT(tight.stats.segment_queries, 0u);
  }
}

TEST_F(Walls, UnchangedImageAndNoQueriesWhereNoGeometryIsNear) {
  // The same wall 1.1 behind the dust as the light sees it (x < −0.05, farther than the
  // reach 0.7): it shadows nothing and is near nothing, so there is nothing to test.
  const shaft::Frame off = render_doc(wall_scene(-1.2, false, "exact"), dir_);
  const shaft::Frame on = render_doc(wall_scene(-1.2, true, "exact"), dir_);
  EXPECT_EQ(on.stats.segment_queries, 0u);
  EXPECT_GT(layer_sum(on.is), 0);
  ASSERT_EQ(off.rgba.size(), on.rgba.size());
  for (size_t i = 0; i < on.rgba.size(); ++i) ASSERT_EQ(off.rgba[i], on.rgba[i]) << i;
}

TEST_F(Walls, OccluderGridIsConservative) {
  // Every point within the neighbour distance of the wall must be flagged (brute force over
  // a lattice of points through the dust); points far from it are not.
  const shaft::Scene scene = shaft::parse_scene(wall_scene(1.6, true, "exact"), dir_ + "/s.json", dir_);
  const shaft::Medium medium(scene.volume, true);
  const shaft::Geometry geometry(scene.geometry);
  const shaft::LightModel light(scene.lights[0], 0.05);
  shaft::VisibilityOptions vo;
  vo.mode = shaft::ShadowMode::kExact;
  const auto vis = shaft::make_visibility(geometry, light, vo, shaft::null_progress());
  const shaft::PaperIntegrator integ(scene.model, scene.render, medium, {{&light, vis.get()}}, &geometry);
  const double reach = 7.0 * 0.1;
  int near = 0, far = 0;
  for (double x = -0.05; x <= 3.15; x += 0.037)
    for (double y = -0.05; y <= 3.15; y += 0.41)
      for (double z = -0.05; z <= 3.15; z += 0.53) {
        const double dist = std::max(0.0, std::fabs(x - 1.6) - 0.05);  // the wall spans y, z
        if (dist <= reach) {
          ASSERT_TRUE(integ.walls_near({x, y, z})) << x << " " << y << " " << z;
          ++near;
        } else if (dist > reach + 2 * 0.2 * std::sqrt(3.0)) {
          EXPECT_FALSE(integ.walls_near({x, y, z})) << x;  // beyond reach + a cell diagonal
          ++far;
        }
      }
  EXPECT_GT(near, 100);
  EXPECT_GT(far, 100);
}

// ---- specular particles ------------------------------------------------------------------

// One sample of a uniform box (voxel 0.1) lit by a point light; the integrator's I_s with
// k_d, k_s, n against Eq. 8 assembled by hand with G_n by quadrature (sun05 exact mode).
struct OneSample {
  std::string dir;
  shaft::Scene scene;
  std::unique_ptr<shaft::Medium> medium;
  std::unique_ptr<shaft::Geometry> geometry;
  std::unique_ptr<shaft::LightModel> light;
  std::unique_ptr<shaft::Visibility> vis;
  std::unique_ptr<shaft::PaperIntegrator> integ;

  OneSample(const std::string& d, float dbar, Json model) : dir(d) {
    GridSpec g;
    g.hi = openvdb::Coord(15);
    g.density = dbar;
    write_grid(dir + "/c.vdb", g);
    model["neighbours"] = 1;
    Json doc = {{"version", 1},
                {"camera", {{"from", {0.8, -3, 0.8}}, {"to", {0.8, 0.8, 0.8}}}},
                {"lights", Json::array({{{"type", "point"}, {"position", {0.8, 0.8, 3.0}}, {"intensity", 5.0}}})},
                {"volume", {{"path", "c.vdb"}}},
                {"model", model}};
    scene = shaft::parse_scene(doc, dir + "/s.json", dir);
    medium = std::make_unique<shaft::Medium>(scene.volume, true);
    geometry = std::make_unique<shaft::Geometry>(scene.geometry);
    light = std::make_unique<shaft::LightModel>(scene.lights[0], 0.05);
    vis = shaft::make_visibility(*geometry, *light, shaft::VisibilityOptions{}, shaft::null_progress());
    integ = std::make_unique<shaft::PaperIntegrator>(scene.model, scene.render, *medium,
                                                std::vector<shaft::LitLight>{{light.get(), vis.get()}});
  }
  glm::dvec3 is(const glm::dvec3& R, float dbar, const glm::dvec3& ray_dir) {
    auto st = integ->make_state();
    glm::dvec3 io, is;
    integ->sample(st, R, dbar, io, is, ray_dir);
    return is;
  }
};

// The particle of voxel (8, 8, 8) and its facing n = −dir.
glm::dvec3 particle_dir() {
  const openvdb::Vec3s hv = hashed_direction(8, 8, 8);
  return glm::normalize(glm::dvec3(hv[0], hv[1], hv[2]));
}

// I0·k_s·[e^{−T} cos⁺θ_r^n / D² + β² G_n(T, θ_r)/(2π T)] · w, with the paper's T_sp.
double specular_by_hand(float d, double n, const glm::dvec3& ray_dir) {
  const glm::dvec3 R(0.8), L(0.8, 0.8, 3.0), dir = particle_dir(), facing = -dir;
  const double dbar = d, w = 1 - std::pow(1 - dbar, 0.4), D_units = 7.0 * (1 - dbar);
  const glm::dvec3 C = R + D_units * 0.1 * dir;
  const double D_sp = glm::length(L - C);
  const glm::dvec3 v = -ray_dir, r = 2 * glm::dot(facing, v) * facing - v;
  const double cos_r = glm::dot(r, (L - C) / D_sp);
  const double beta = ((1 - dbar) + 0.05) * 0.03 / 0.1;
  const double T = std::clamp(D_units > 0 ? dbar / D_units : 50.0, 0.01, 50.0);
  const double theta_r = std::acos(std::clamp(cos_r, -1.0, 1.0));
  const double direct = std::exp(-T) * std::pow(std::max(cos_r, 0.0), n) / (D_sp * D_sp);
  const double scattered = beta * beta * shaft::sun05::Gn_exact(n, T, theta_r) / (2 * M_PI * T);
  return 5.0 * (direct + scattered) * w;
}

TEST(Specular, MatchesEq8ByQuadratureAcrossExponentsAndAngles) {
  const std::string dir = test_dir();
  const glm::dvec3 R(0.8), L(0.8, 0.8, 3.0), facing = -particle_dir();
  for (float d : {0.3f, 0.8f}) {
    const glm::dvec3 C = R + 7.0 * (1 - double(d)) * 0.1 * particle_dir();
    const glm::dvec3 to = glm::normalize(L - C);
    // View directions: the mirror of the light about n (a glint: cos θ_r = 1), one at 40°,
    // and a grazing one whose mirror is perpendicular to the light (cos θ_r = 0).
    const glm::dvec3 glint = -(2 * glm::dot(facing, to) * facing - to);
    const glm::dvec3 side = glm::normalize(glm::cross(facing, to));
    const glm::dvec3 at40 = -(2 * glm::dot(facing, glm::normalize(to + 0.84 * side)) * facing -
                              glm::normalize(to + 0.84 * side));
    const glm::dvec3 v_graze = glm::normalize(glm::cross(to, side));  // ⊥ to, in the plane
    const glm::dvec3 graze = -(2 * glm::dot(facing, v_graze) * facing - v_graze);
    for (double n : {1.0, 10.0, 1000.0})
      for (const auto& [name, view] : {std::pair{"glint", glint}, {"40deg", at40}, {"grazing", graze}}) {
        SCOPED_TRACE(std::string(name) + " n=" + std::to_string(n) + " d=" + std::to_string(d));
        OneSample s(dir, d, {{"k_d", 0.0}, {"k_s", 1.0}, {"phong_n", n}});
        const double got = s.is(R, d, view).x;
        const double want = specular_by_hand(d, n, view);
        ASSERT_TRUE(std::isfinite(got));
        // Table G_n (bilinear, 512 × 257 nodes) against quadrature, plus the direct term's
        // exact arithmetic: 1e-3 of the value, or 1e-9 absolute where both vanish.
        EXPECT_NEAR(got, want, 1e-3 * want + 1e-9);
      }
  }
}

TEST(Specular, ExponentOneSeenAlongTheFacingIsTheDiffuseForm) {
  // Seen along n (ray_dir = dir, so the mirror of the view is n itself), θ_r = θ_s, and
  // G_1 = G_0: the specular line with n = 1 equals the diffuse line (paper Eq. 9).
  const std::string dir = test_dir();
  for (float d : {0.2f, 0.6f, 0.95f}) {
    OneSample spec(dir, d, {{"k_d", 0.0}, {"k_s", 1.0}, {"phong_n", 1.0}});
    const glm::dvec3 a = spec.is(glm::dvec3(0.8), d, particle_dir());
    OneSample diff(dir, d, {{"k_d", 1.0}, {"k_s", 0.0}});
    const glm::dvec3 b = diff.is(glm::dvec3(0.8), d, particle_dir());
    EXPECT_GT(b.x, 0);
    EXPECT_NEAR(a.x, b.x, 5e-4 * b.x) << d;  // two tables of one function: 1.7e-4 each
  }
}

TEST(Specular, KsZeroIsThePaperBitForBitAndGlintsFollowTheCamera) {
  const std::string dir = test_dir();
  GridSpec g;
  g.density = 0.5f;
  write_grid(dir + "/box.vdb", g);
  Json s = {{"version", 1},
            {"camera", {{"from", {1.6, -4.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 40}, {"resolution", {32, 24}}}},
            {"lights", Json::array({{{"type", "spot"}, {"position", {1.6, 1.6, 5.0}}, {"cone_angle", 20}}})},
            {"volume", {{"path", "box.vdb"}}}};
  const shaft::Frame paper = render_doc(s, dir);
  s["model"] = {{"k_s", 0.0}, {"phong_n", 200.0}};
  const shaft::Frame zero = render_doc(s, dir);
  for (size_t i = 0; i < paper.rgba.size(); ++i) ASSERT_EQ(paper.rgba[i], zero.rgba[i]) << i;
  // With k_s > 0 the image is view dependent: the specular I_s changes when the camera
  // moves, the diffuse one (k_s = 0) only by the new viewpoint's geometry.
  s["model"] = {{"k_s", 2.0}, {"phong_n", 50.0}};
  const shaft::Frame glint = render_doc(s, dir);
  EXPECT_GT(layer_sum(glint.is), layer_sum(paper.is));
  for (float v : glint.is) ASSERT_TRUE(std::isfinite(v));
}

// Glints move with the camera. Uniform d̄ and one direction field value everywhere, a
// directional light: every sample of a ray has the same d̄, facing n, θ_s and D_sp, so its
// I_s depends on the ray's direction only, and the ratio of the specular render (k_d = 0) to
// the diffuse one (k_s = 0) is a function of θ_r alone (the sample counts cancel). It peaks
// where the mirror condition holds: the view direction v = −ray mirrored about n is the
// direction l to the light, i.e. ray = −(2(n·l)n − l). The pixel whose centre ray (computed
// here independently from the pinhole camera) comes closest to that direction is the
// brightest, for two camera poses that put the glint in different pixels; the diffuse I_s of
// one world point is the same seen from either eye, the specular one peaks where the view
// meets the mirror condition there.
TEST(Specular, TheGlintFollowsTheMirrorConditionAsTheCameraMoves) {
  const std::string dir = test_dir();
  const glm::dvec3 n = glm::normalize(glm::dvec3(0.1, -1.0, 1.0));  // facing = −dir
  const glm::dvec3 l = glm::normalize(glm::dvec3(0.25, 0.0, 1.0));  // toward the light
  const glm::dvec3 glint = -(2 * glm::dot(n, l) * n - l);          // the ray that sees the glint
  GridSpec g;
  g.density = 0.5f;
  g.direction_field = [&](const openvdb::Coord&) { return openvdb::Vec3s(float(-n.x), float(-n.y), float(-n.z)); };
  write_grid(dir + "/box.vdb", g);
  const int W = 48, H = 36;
  const double fov = 40;
  auto doc = [&](const glm::dvec3& from, const glm::dvec3& to, double k_d, double k_s) {
    return Json{{"version", 1},
                {"camera", {{"from", {from.x, from.y, from.z}}, {"to", {to.x, to.y, to.z}}, {"fov", fov},
                            {"resolution", {W, H}}}},
                {"lights", Json::array({{{"type", "directional"}, {"direction", {-l.x, -l.y, -l.z}}, {"intensity", 2.0}}})},
                {"volume", {{"path", "box.vdb"}}},
                {"model", {{"k_d", k_d}, {"k_s", k_s}, {"phong_n", 1000.0}}},
                {"render", {{"density_filter", "nearest"}, {"step", 1.0}, {"spp", 1}}}};
  };
  struct Pose {
    glm::dvec3 from, to;
  };
  const Pose poses[2] = {{{1.6, -4.0, 1.6}, {1.6, 1.6, 1.6}}, {{0.9, -4.2, 1.3}, {2.6, 1.6, 2.3}}};
  int predicted[2], found[2];
  for (int k = 0; k < 2; ++k) {
    SCOPED_TRACE(k);
    const Pose& c = poses[k];
    // The pinhole camera: vertical fov, square pixels, centre rays (spp = 1).
    const glm::dvec3 fwd = glm::normalize(c.to - c.from), right = glm::normalize(glm::cross(fwd, glm::dvec3(0, 0, 1)));
    const glm::dvec3 up = glm::cross(right, fwd);
    const double tan_half = std::tan(fov / 2 * M_PI / 180), aspect = double(W) / H;
    double best = -2;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const double u = (2.0 * (x + 0.5) / W - 1) * tan_half * aspect, v = (1 - 2.0 * (y + 0.5) / H) * tan_half;
        const double cos = glm::dot(glm::normalize(fwd + u * right + v * up), glint);
        if (cos > best) best = cos, predicted[k] = y * W + x;
      }
    ASSERT_GT(best, std::cos(1.0 * M_PI / 180));  // the glint direction is in the frame
    const shaft::Frame spec = render_doc(doc(c.from, c.to, 0.0, 1.0), dir);
    const shaft::Frame diff = render_doc(doc(c.from, c.to, 1.0, 0.0), dir);
    double peak = -1;
    for (int p = 0; p < W * H; ++p) {
      if (!(diff.is[size_t(p) * 3] > 0)) continue;
      const double ratio = double(spec.is[size_t(p) * 3]) / diff.is[size_t(p) * 3];
      if (ratio > peak) peak = ratio, found[k] = p;
    }
    EXPECT_EQ(found[k], predicted[k]) << "glint at pixel (" << found[k] % W << ", " << found[k] / W
                                      << "), the mirror condition predicts (" << predicted[k] % W << ", "
                                      << predicted[k] / W << ")";
  }
  EXPECT_NE(predicted[0], predicted[1]);  // the poses move the glint across the image

  // One world point on the first pose's glint ray, seen from both eyes.
  const glm::dvec3 P = poses[0].from + (4.0 + 1.6) / glint.y * glint;
  ASSERT_TRUE(glm::all(glm::greaterThan(P, glm::dvec3(0.0))) && glm::all(glm::lessThan(P, glm::dvec3(3.1))));
  const glm::dvec3 d0 = glm::normalize(P - poses[0].from), d1 = glm::normalize(P - poses[1].from);
  auto is_at = [&](double k_d, double k_s, const glm::dvec3& ray) {
    const shaft::Scene scene = shaft::parse_scene(doc(poses[0].from, poses[0].to, k_d, k_s), dir + "/s.json", dir);
    const shaft::Medium medium(scene.volume, true);
    const shaft::LightModel light(scene.lights[0], 0.05);
    const shaft::Geometry none(std::vector<shaft::GeometryItem>{});
    auto vis = shaft::make_visibility(none, light, {}, shaft::null_progress());
    const shaft::PaperIntegrator integ(scene.model, scene.render, medium, {{&light, vis.get()}});
    auto st = integ.make_state();
    glm::dvec3 io, is;
    integ.sample(st, P, 0.5f, io, is, ray);
    return is.x;
  };
  EXPECT_GT(is_at(1.0, 0.0, d0), 0);
  EXPECT_EQ(is_at(1.0, 0.0, d0), is_at(1.0, 0.0, d1));
  // Seen along the glint ray the mirror condition holds at P: the specular I_s is larger
  // than from eye 1 (θ_r ≈ 7°: the direct lobe cos⁴θ_r^1000 is gone, the scattered G_n part
  // is broad) and than from any view turned 1°, 3° or 7° away from it, falling with the angle.
  const double at_glint = is_at(0.0, 1.0, d0);
  EXPECT_GT(at_glint, 3 * is_at(0.0, 1.0, d1));
  const glm::dvec3 e1 = glm::normalize(glm::cross(d0, glm::dvec3(0, 0, 1))), e2 = glm::cross(e1, d0);
  double last = at_glint;
  for (double deg : {1.0, 3.0, 7.0}) {
    double sum = 0;
    for (int k = 0; k < 4; ++k) {
      const double a = deg * M_PI / 180, phi = k * M_PI / 2;
      const glm::dvec3 v = std::cos(a) * d0 + std::sin(a) * (std::cos(phi) * e1 + std::sin(phi) * e2);
      const double got = is_at(0.0, 1.0, v);
      EXPECT_LT(got, at_glint) << deg << " deg, azimuth " << k;
      sum += got;
    }
    EXPECT_LT(sum / 4, last) << deg << " deg";
    last = sum / 4;
  }
}

// ---- coloured β and the density-weighted I_o --------------------------------------------

TEST(Colour, RgbC2IsThreeGreyRendersAndAScalarIsGrey) {
  const std::string dir = test_dir();
  GridSpec g;
  g.density = 0.5f;
  write_grid(dir + "/box.vdb", g);
  auto doc = [](const Json& c2, const std::string& tsp) {
    return Json{{"version", 1},
                {"camera", {{"from", {1.6, -4.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 40}, {"resolution", {24, 16}}}},
                {"lights", Json::array({{{"type", "point"}, {"position", {1.6, 1.6, 4.0}}, {"intensity", 3.0}}})},
                {"volume", {{"path", "box.vdb"}}},
                {"model", {{"c2", c2}, {"t_sp", tsp}}}};
  };
  for (const char* tsp : {"paper", "sun05"}) {
    SCOPED_TRACE(tsp);
    const double c[3] = {0.01, 0.03, 0.09};
    const shaft::Frame rgb = render_doc(doc(Json::array({c[0], c[1], c[2]}), tsp), dir);
    for (int ch = 0; ch < 3; ++ch) {
      const shaft::Frame grey = render_doc(doc(c[ch], tsp), dir);
      for (size_t p = 0; p < size_t(grey.width) * grey.height; ++p) {
        ASSERT_NEAR(rgb.is[p * 3 + ch], grey.is[p * 3 + ch], 1e-6 * std::fabs(grey.is[p * 3 + ch]) + 1e-12);
        ASSERT_EQ(rgb.io[p * 3 + ch], grey.io[p * 3 + ch]);
      }
    }
    // Blue (larger β) scatters more into I_s: β² G0/T grows with β.
    EXPECT_GT(layer_sum(rgb.is), 0);
  }
  // A scalar c2 and [c, c, c] are the same dust.
  const shaft::Frame a = render_doc(doc(0.03, "paper"), dir), b = render_doc(doc(Json::array({0.03, 0.03, 0.03}), "paper"), dir);
  for (size_t i = 0; i < a.rgba.size(); ++i) ASSERT_EQ(a.rgba[i], b.rgba[i]);
}

TEST(IoWeight, DensityWeightInUniformDustIsTheClosedFormTimesDbarOverReference) {
  // Uniform d̄ = 0.3, a point light, I_s off: I_o = (d̄ / io_reference) · ∫ I/|x − L|² dt,
  // the closed form (I/h)[atan((t − t_c)/h)] over each chord; io_weight constant is the
  // same without the factor. The Riemann sum at step 0.25 voxel is within 1% (test_render).
  const std::string dir = test_dir();
  GridSpec g;
  g.density = 0.3f;
  g.with_direction = false;
  write_grid(dir + "/box.vdb", g);
  const glm::dvec3 o(1.6, -4.0, 1.6), L(1.6, 1.6, 4.0), lo(-0.05), hi(3.15);
  for (const char* weight : {"constant", "density"}) {
    SCOPED_TRACE(weight);
    const Json doc = {{"version", 1},
                      {"camera", {{"from", {1.6, -4.0, 1.6}}, {"to", {1.6, 1.6, 1.6}}, {"fov", 40}, {"resolution", {40, 30}}}},
                      {"lights", Json::array({{{"type", "point"}, {"position", {1.6, 1.6, 4.0}}, {"intensity", 10.0}}})},
                      {"volume", {{"path", "box.vdb"}}},
                      {"model", {{"is_gain", 0.0}, {"io_weight", weight}, {"io_reference", 0.6}}},
                      // Nearest lookups: trilinear ones ramp d̄ down over the outer half voxel
                      // (into the zero background), which the weight would follow.
                      {"render", {{"step", 0.25}, {"density_filter", "nearest"}}}};
    const shaft::Frame f = render_doc(doc, dir);
    const double factor = std::string(weight) == "density" ? 0.3 / 0.6 : 1.0;
    const double tan_half = std::tan(20.0 * M_PI / 180.0), aspect = 40.0 / 30.0;
    double err = 0, ref = 0;
    for (int y = 0; y < f.height; ++y)
      for (int x = 0; x < f.width; ++x) {
        const double u = (2.0 * (x + 0.5) / f.width - 1) * tan_half * aspect;
        const double v = (1 - 2.0 * (y + 0.5) / f.height) * tan_half;
        const glm::dvec3 d = glm::normalize(glm::dvec3(0, 1, 0) + u * glm::dvec3(1, 0, 0) + v * glm::dvec3(0, 0, 1));
        double t0 = 0, t1 = 1e300;
        for (int i = 0; i < 3; ++i) {
          double a = (lo[i] - o[i]) / d[i], b = (hi[i] - o[i]) / d[i];
          if (a > b) std::swap(a, b);
          t0 = std::max(t0, a);
          t1 = std::min(t1, b);
        }
        double exact = 0;
        if (t1 > t0) {
          const double tc = glm::dot(L - o, d);
          const double h = std::sqrt(glm::dot(L - o, L - o) - tc * tc);
          exact = factor * 10.0 / h * (std::atan((t1 - tc) / h) - std::atan((t0 - tc) / h));
        }
        err += std::fabs(f.io[(size_t(y) * f.width + x) * 3] - exact);
        ref += exact;
      }
    ASSERT_GT(ref, 0);
    EXPECT_LT(err / ref, 0.01);
  }
}

}  // namespace
