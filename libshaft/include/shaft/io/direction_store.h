// Stored directions' file conventions (docs/bake.md "Stored directions"): hashed directions
// are recorded as metadata on the density grid, octahedral codes are an Int32Grid that says so.
#pragma once

#include <optional>
#include <string>

#include <openvdb/openvdb.h>

#include "shaft/core/stored_directions.h"

namespace shaft {

/// The metadata entries of hashed directions (shaft:direction_store = "hashed", model,
/// count, seed, unit in voxels).
void write_hashed_directions(openvdb::MetaMap& grid, const HashedDirections& h);

/// From a grid's metadata: nullopt without shaft:direction_store = "hashed"; throws
/// InputError (naming `where` and the entry) when the entries are incomplete or out of range.
std::optional<HashedDirections> read_hashed_directions(const openvdb::MetaMap& grid, const std::string& where);

}  // namespace shaft
