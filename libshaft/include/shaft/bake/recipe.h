// The bake recipe: a versioned JSON file that says which particle-density and direction
// fields to bake, over which domain, at which resolution (docs/model.md, "Grids written by
// shaft-bake", "Particle density", "Direction field"). Every key is declared once, in
// recipe.cpp (a Schema per struct, core/schema.h): the reader, the resolved JSON stored in
// the .vdb, `--help-recipe` and `--schema` come from it.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "shaft/bake/gabor.h"
#include "shaft/bake/motion.h"
#include "shaft/core/params.h"
#include "shaft/core/schema.h"

namespace shaft {

using Vec3 = std::array<double, 3>;

/// Where the grids are active. Shapes: an axis-aligned box, a sphere, or the cone a spot
/// light reaches (dilated by a number of voxels, for the neighbour radius k_c).
struct DomainSpec {
  enum class Shape { kBox, kSphere, kCone };
  Shape shape = Shape::kBox;
  Vec3 min{-1, -1, -1}, max{1, 1, 1};  ///< box corners, world units
  Vec3 center{0, 0, 0};                ///< sphere centre, world units
  double radius = 1.0;                 ///< sphere radius, world units
  Vec3 apex{0, 0, 2};                  ///< cone apex (the light), world units
  Vec3 axis{0, 0, -1};                 ///< cone axis, normalised on parsing
  double half_angle_deg = 20.0;        ///< cone half angle, degrees
  double length = 4.0;                 ///< cone length along the axis, world units
  double dilate_voxels = 7.0;          ///< extra margin around the cone, voxels (default k_c·unit/voxel_size)
  double voxel_size = 0.02;            ///< world units per voxel
  /// The particle cell: the paper's unit space as a world length (docs/model.md "Units and
  /// spaces"). The white driver and the hashed directions belong to the cell; a bake samples
  /// their trilinear interpolation between cell centres (docs/bake.md "The particle field"),
  /// so a finer voxel_size samples the same field more finely. Default: kDefaultUnit, a
  /// fixed length (so changing voxel_size alone keeps the look).
  double unit = 0.02;
  /// Soft boundary, world units: d̄ (and the paper model's constant I_o, through the grids'
  /// shaft:boundary metadata) ramps to 0 over this distance inside the domain's surface
  /// (docs/model.md "Edges only where the dust ends"). 0: a hard edge.
  double falloff = 0.0;
  /// unit / voxel_size (exactly 1 when unit is the voxel size: the per-voxel fields of old).
  double unit_voxels() const { return unit / voxel_size; }
};

/// The default particle cell, world units (docs/model.md "Units and spaces").
constexpr double kDefaultUnit = 0.02;

/// One driver of the log-normal model: a field u(p) ∈ [0, 1].
struct DriverSpec {
  enum class Type { kWhite, kGabor, kGradient, kRadial, kGrid };
  enum class Falloff { kLinear, kSmooth, kGaussian };
  Type type = Type::kWhite;
  // gradient: u goes from value_from at `from` to value_to at `to`.
  Vec3 from{0, 0, -1}, to{0, 0, 1};
  // radial: u goes from value_from at `center` to value_to at distance `radius`.
  Vec3 center{0, 0, 0};
  double radius = 1.0;
  double value_from = 1.0, value_to = 0.0;
  Falloff falloff = Falloff::kLinear;
  // gabor
  GaborParams gabor;
  double contrast = 1.0;
  // grid: a scalar grid remapped from [grid_min, grid_max] to [0, 1].
  std::string file;  ///< resolved path (relative paths are relative to the recipe)
  std::string grid_name = "density";
  double grid_min = 0.0, grid_max = 1.0;
};

struct DensitySpec {
  enum class Model { kLogNormal, kGabor };
  enum class Combine { kMultiply, kMin, kMax, kMean };
  Model model = Model::kLogNormal;
  double mu = 0.5;     ///< μ of Eq. 2 (natural log of the driver value)
  double sigma = 0.5;  ///< σ of Eq. 2 (> 0; a tiny σ is the step-function limit)
  double x_min = 0.0, x_max = 10.0;  ///< driver range: x = x_min + (x_max − x_min)·u
  std::vector<DriverSpec> drivers;   ///< default: one `white` driver
  Combine combine = Combine::kMultiply;
  // Gabor model: d̄ = clamp(0.5 + contrast·N/(6σ_N) + offset, 0, 1).
  GaborParams gabor;
  double contrast = 1.0;
  double offset = 0.0;
};

struct DirectionSpec {
  enum class Model { kUniform, kFibonacci, kGabor, kNone };
  Model model = Model::kUniform;
  uint32_t count = 64;  ///< Fibonacci directions
  GaborParams gabor;
  /// How the file holds the directions (docs/bake.md "Stored directions"): kAuto is kHashed
  /// for a still uniform or Fibonacci bake, else kGrid.
  enum class Store { kAuto, kGrid, kHashed, kOctahedral };
  Store store = Store::kAuto;
};

struct OutputSpec {
  std::string density_name = "density";
  std::string direction_name = "direction";
  bool half_float = false;
  enum class Compression { kNone, kZip, kBlosc };
  Compression compression = Compression::kNone;
};

struct Recipe {
  int version = 1;
  uint64_t seed = 0;
  DomainSpec domain;
  DensitySpec density;
  DirectionSpec direction;
  OutputSpec output;
  MotionSpec motion;  ///< `motion` section; disabled when absent (a still bake)
  std::string source = "(built-in default)";  ///< where it came from, for messages
  Json resolved;  ///< every parameter with defaults filled in (goes into the .vdb metadata)
  /// Input files the bake reads (grid drivers), for the output-over-input check.
  std::vector<std::string> inputs() const;
};

/// The store a bake uses (direction.store with kAuto resolved): kHashed for a still uniform
/// or Fibonacci bake over kAutoHashedVoxels, else kGrid. Meaningless for direction.model none (nothing is stored).
DirectionSpec::Store effective_direction_store(const Recipe& r);

/// Above this many voxels in the domain's bounding box `auto` hashes a still uniform or
/// fibonacci bake's directions (no grid: 12 bytes a voxel saved); at or below it keeps the
/// grid, faster to look up. 2^23 voxels: a Vec3f grid of up to 96 MiB.
inline constexpr double kAutoHashedVoxels = double(1 << 23);
/// World-space bounding box of the domain's shape (box, sphere, cone with its margin).
void domain_world_bounds(const DomainSpec& d, Vec3& lo, Vec3& hi);
/// Voxels in that box.
double domain_bound_voxels(const DomainSpec& d);


/// The newest recipe format version this build reads.
constexpr int kRecipeVersion = 1;

/// Parses a recipe document. `file` names it in messages and anchors relative paths.
/// Throws InputError naming the key, the value found and what is allowed.
/// `overrides`: the `--set` assignments already applied to `doc`; messages about the keys
/// they set name the option instead of the file.
Recipe parse_recipe(const Json& doc, const std::string& file, const std::vector<std::string>& overrides = {});

/// Reads RECIPE.json (or the built-in default when `path` is empty), applies `--set`
/// overrides and an optional seed override, and parses it.
Recipe load_recipe(const std::string& path, const std::vector<std::string>& overrides,
                   const uint64_t* seed_override = nullptr);

/// The key reference (`--help-recipe`), generated from the declarations in recipe.cpp.
std::string recipe_reference();

/// The declaration of every recipe key (core/schema.h): `--help-recipe`, `--schema`.
const SchemaNode& recipe_schema();

}  // namespace shaft
