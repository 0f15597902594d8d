// Stored directions' file conventions (docs/bake.md "Stored directions"): the metadata of
// hashed directions on the density grid.
#include "shaft/io/direction_store.h"

#include "shaft/core/error.h"

namespace shaft {
namespace {

constexpr const char* kStore = "shaft:direction_store";
constexpr const char* kModel = "shaft:direction_model";
constexpr const char* kCount = "shaft:direction_count";
constexpr const char* kSeed = "shaft:direction_seed";
constexpr const char* kUnit = "shaft:direction_unit_voxels";

}  // namespace

void write_hashed_directions(openvdb::MetaMap& grid, const HashedDirections& h) {
  grid.insertMeta(kStore, openvdb::StringMetadata("hashed"));
  grid.insertMeta(kModel, openvdb::StringMetadata(h.model == HashedDirections::Model::kUniform ? "uniform" : "fibonacci"));
  grid.insertMeta(kCount, openvdb::Int64Metadata(int64_t(h.count)));
  grid.insertMeta(kSeed, openvdb::Int64Metadata(int64_t(h.seed)));
  grid.insertMeta(kUnit, openvdb::DoubleMetadata(h.unit_voxels));
}

std::optional<HashedDirections> read_hashed_directions(const openvdb::MetaMap& grid, const std::string& where) {
  const auto store = grid.getMetadata<openvdb::StringMetadata>(kStore);
  if (!store || store->value() != "hashed") return std::nullopt;
  const auto model = grid.getMetadata<openvdb::StringMetadata>(kModel);
  const auto count = grid.getMetadata<openvdb::Int64Metadata>(kCount);
  const auto seed = grid.getMetadata<openvdb::Int64Metadata>(kSeed);
  const auto unit = grid.getMetadata<openvdb::DoubleMetadata>(kUnit);
  const std::string w = where + ": hashed directions: metadata ";
  if (!model || (model->value() != "uniform" && model->value() != "fibonacci"))
    throw InputError(w + kModel + ": expected \"uniform\" or \"fibonacci\"");
  if (!count || count->value() < 1 || count->value() > (int64_t(1) << 24))
    throw InputError(w + kCount + ": expected an integer in [1, 2^24]");
  if (!seed || seed->value() < 0) throw InputError(w + kSeed + ": expected an integer >= 0");
  if (!unit || !(unit->value() >= 1e-6 && unit->value() <= 1e6))
    throw InputError(w + kUnit + ": expected a number in [1e-6, 1e6]");
  HashedDirections h;
  h.model = model->value() == "uniform" ? HashedDirections::Model::kUniform : HashedDirections::Model::kFibonacci;
  h.count = uint32_t(count->value());
  h.seed = uint64_t(seed->value());
  h.unit_voxels = unit->value();
  return h;
}

}  // namespace shaft
