// Reading and writing .vdb files, and validating what is read (docs/model.md grid conventions).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <openvdb/openvdb.h>

namespace shaft {

/// openvdb::initialize(), once per process, thread-safe.
void init_openvdb();

enum class VdbCompression { kNone, kZip, kBlosc };

/// Writes `grids` with file-level `metadata` to `path` atomically (temporary + rename).
/// Throws InputError for an unwritable path, RuntimeFailure for I/O errors.
void write_vdb(const std::string& path, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& metadata,
               VdbCompression compression);

/// Opens `path` for reading after checking that it exists and that its header, metadata and
/// grid descriptors are sound (every length and offset within the file): OpenVDB itself
/// trusts them. Every failure is an InputError naming the file.
openvdb::io::File open_vdb(const std::string& path);

/// Reads grids of a .vdb file that open_vdb() has checked, with OpenVDB's own parser over
/// a stream buffer of 1 MiB windows filled by pread(): std::ifstream makes a system call of
/// every tellg and seekg and drops its buffer on each seek, two or three calls per leaf node
/// (55 k for the default dust). Thread-safe: each read_grid() has its own window.
/// Frees the nodes of a FloatGrid's or Vec3SGrid's tree (other types: nothing) one by one,
/// allocating nothing. Tree::clear() (every tree's destructor) allocates node lists and
/// runs TBB tasks: once memory is exhausted (bad_alloc under `ulimit -v`) that throws again
/// from a destructor, and the process terminates. Call it on a half-built grid before it
/// is destroyed on an out-of-memory path.
void release_tree_serially(openvdb::GridBase& grid);

class BufferedVdb {
 public:
  /// Opens `path`; throws InputError when it cannot be opened or its descriptors not read.
  explicit BufferedVdb(const std::string& path);
  ~BufferedVdb();
  BufferedVdb(const BufferedVdb&) = delete;
  BufferedVdb& operator=(const BufferedVdb&) = delete;
  /// The grid named `name` as openvdb::io::File::readGrid(name) reads it, or null when the
  /// file has no such grid or the grid is one the memory path leaves to File (an instance of
  /// another grid, a name held by several grids, a file without grid offsets). An InputError
  /// names the file and the grid when the data is cut short or cannot be read.
  openvdb::GridBase::Ptr read_grid(const std::string& name) const;
  /// Which leaf nodes of a FloatGrid, Vec3SGrid or Int32Grid read_grid reads: `make` is
  /// called once the grid's metadata, transform and topology are read and returns the test
  /// on a leaf's origin (index space). A leaf it rejects keeps its value mask (topology) and
  /// gets no buffer: its values read as zero through OpenVDB's accessors, and
  /// leaf.buffer().empty() is true (buffer().data() would allocate one). Other grid types
  /// are read whole.
  using LeafKeep = std::function<bool(const openvdb::Coord& origin)>;
  using LeafClip = std::function<LeafKeep(const openvdb::GridBase& grid)>;
  struct LeafCount {
    uint64_t read = 0, total = 0;  ///< leaf nodes whose buffers were read, of all
  };
  openvdb::GridBase::Ptr read_grid(const std::string& name, const LeafClip& clip, LeafCount& count) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Opens `path` and reads the grid named `name`, which must be a FloatGrid. Any other
/// type, a missing grid, an unreadable, truncated or newer-version file, or non-finite
/// active values are InputErrors that name the file and the grid.
openvdb::FloatGrid::Ptr read_float_grid(const std::string& path, const std::string& name);

/// Name, type, class and active voxel count of every grid in `path` (metadata only).
struct GridInfo {
  std::string name, type, grid_class;
  uint64_t active_voxels = 0;
  openvdb::CoordBBox index_bounds;
  double voxel_size = 0;
  uint64_t mem_bytes = 0;  ///< in-memory size when written ("file_mem_bytes"; 0: unknown)
};
std::vector<GridInfo> read_grid_infos(const std::string& path);

/// One line per grid of a .vdb file: name, type, class, active voxels, index and world
/// bounds (`shaft-render --list-grids`). Throws InputError when the file cannot be read.
std::string grid_report(const std::string& path);

}  // namespace shaft
