#include "shaft/io/vdb_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <istream>

#include <openvdb/io/File.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/io.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"

namespace shaft {

void init_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

namespace {

// io::File::write() writes through its own std::ofstream and never looks at it again, so
// a full disk went unnoticed. Archive's seekable write (the same bytes File writes) goes
// to the AtomicOutput's stream instead, which records every failed write.
class SeekableArchive : public openvdb::io::Archive {
 public:
  void write_to(std::ostream& os, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& meta) const {
    openvdb::io::Archive::write(os, grids, /*seekable=*/true, meta);
  }
};

}  // namespace

void write_vdb(const std::string& path, const openvdb::GridPtrVec& grids, const openvdb::MetaMap& metadata,
               VdbCompression compression) {
  init_openvdb();
  uint32_t flags = openvdb::io::COMPRESS_ACTIVE_MASK;
  if (compression == VdbCompression::kZip) flags |= openvdb::io::COMPRESS_ZIP;
  if (compression == VdbCompression::kBlosc) {
    if (!openvdb::io::Archive::hasBloscCompression())
      throw InputError(path + ": Blosc compression is not available in this OpenVDB build; use \"zip\"");
    flags |= openvdb::io::COMPRESS_BLOSC;
  }
  AtomicOutput out(path);
  try {
    SeekableArchive archive;
    archive.setCompression(flags);
    archive.write_to(out.stream(), grids, metadata);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    out.throw_if_failed();
    throw RuntimeFailure(path + ": cannot write: " + e.what());
  }
  out.commit();
}

namespace {

// OpenVDB trusts the lengths and offsets in a file's header: a corrupted length makes it
// allocate gigabytes or read past the end (found by fuzzing). Walk the header, the file
// metadata and the grid descriptors first, checking every length and offset against the
// file size, so that such files get a clear message instead.
class HeaderReader {
 public:
  HeaderReader(const std::string& path, std::ifstream& in, uint64_t size)
      : path_(path), in_(in), size_(size), limit_(size) {}
  uint64_t pos() { return uint64_t(in_.tellg()); }
  /// Reads beyond `limit` count as running past the end (a grid's header must end before
  /// its data block begins).
  void set_limit(uint64_t limit) { limit_ = std::min(limit, size_); }
  void need(uint64_t n, const char* what) {
    if (n > limit_ || pos() > limit_ - n)
      throw InputError(path_ + ": truncated or corrupted .vdb file (" + what + " runs past the end of the file)");
  }
  template <typename T>
  T read(const char* what) {
    need(sizeof(T), what);
    T v{};
    in_.read(reinterpret_cast<char*>(&v), sizeof(T));
    return v;
  }
  std::string string(const char* what) {
    const uint32_t n = read<uint32_t>(what);
    need(n, what);
    std::string s(n, '\0');
    in_.read(s.data(), n);
    return s;
  }
  void skip(uint64_t n, const char* what) {
    need(n, what);
    in_.seekg(int64_t(n), std::ios::cur);
  }
  void seek(uint64_t at, const char* what) {
    if (at > size_) throw InputError(path_ + ": truncated or corrupted .vdb file (" + what + " points past the end)");
    in_.seekg(int64_t(at));
  }

 private:
  const std::string& path_;
  std::ifstream& in_;
  uint64_t size_;
  uint64_t limit_;
};

void check_metadata(HeaderReader& r, const std::string& path, uint64_t size) {
  const int32_t count = r.read<int32_t>("the metadata count");
  if (count < 0 || uint64_t(count) > size / 12)
    throw InputError(path + ": corrupted .vdb file (metadata count " + std::to_string(count) + ")");
  for (int32_t i = 0; i < count; ++i) {
    r.string("a metadata name");
    r.string("a metadata type");
    r.skip(r.read<uint32_t>("a metadata size"), "a metadata value");
  }
}

void check_vdb_structure(const std::string& path) {
  std::error_code ec;
  const uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) throw InputError(path + ": cannot read file size: " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open file for reading");
  HeaderReader r(path, in, size);
  if (size < 8 || r.read<int64_t>("the magic number") != openvdb::OPENVDB_MAGIC)
    throw InputError(path + ": not an OpenVDB file (bad magic number)");
  const uint32_t version = r.read<uint32_t>("the file version");
  if (version > openvdb::OPENVDB_FILE_VERSION)
    throw InputError(path + ": written in .vdb format " + std::to_string(version) + " by a newer OpenVDB; this build (" +
                     "OpenVDB " + openvdb::getLibraryVersionString() + ") reads formats up to " +
                     std::to_string(openvdb::OPENVDB_FILE_VERSION));
  if (version < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION) return;  // older layout: OpenVDB's own checks
  r.read<uint32_t>("the library major version");
  r.read<uint32_t>("the library minor version");
  const char has_offsets = r.read<char>("the grid-offsets flag");
  r.skip(36, "the file UUID");
  check_metadata(r, path, size);
  if (!has_offsets) return;  // a streamed file: no descriptors with offsets to check
  const int32_t grid_count = r.read<int32_t>("the grid count");
  if (grid_count < 0 || uint64_t(grid_count) > size / 36)
    throw InputError(path + ": corrupted .vdb file (grid count " + std::to_string(grid_count) + ")");
  std::vector<std::pair<uint64_t, uint64_t>> grids;
  for (int32_t i = 0; i < grid_count; ++i) {
    const std::string name = r.string("a grid name");
    r.string("a grid type");
    r.string("a grid's instance parent");
    const int64_t grid_pos = r.read<int64_t>("a grid offset");
    const int64_t block_pos = r.read<int64_t>("a grid offset");
    const int64_t end_pos = r.read<int64_t>("a grid offset");
    if (!(grid_pos > 0 && grid_pos <= block_pos && block_pos <= end_pos && uint64_t(end_pos) <= size))
      throw InputError(path + ": truncated or corrupted .vdb file (grid \"" + name + "\" lies outside the file)");
    grids.push_back({uint64_t(grid_pos), uint64_t(block_pos)});
    r.seek(uint64_t(end_pos), "a grid's end offset");
  }
  // Each grid starts with its compression flags, its own metadata and its transform, whose
  // map type name is a length-prefixed string too (third fuzz finding: a corrupted length
  // there made OpenVDB read for more than 10 s), all before its data.
  for (const auto& [grid_pos, block_pos] : grids) {
    r.seek(grid_pos, "a grid offset");
    r.set_limit(block_pos);
    r.read<uint32_t>("a grid's compression flags");
    check_metadata(r, path, size);
    const std::string map_type = r.string("a grid's transform type");
    if (map_type.size() > 64 || map_type.find('\0') != std::string::npos)
      throw InputError(path + ": corrupted .vdb file (a grid's transform type is not a name)");
  }
}

}  // namespace

openvdb::io::File open_vdb(const std::string& path) {
  init_openvdb();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputError(path + ": no such file");
  if (std::filesystem::is_directory(path, ec)) throw InputError(path + ": is a directory, expected a .vdb file");
  check_vdb_structure(path);
  openvdb::io::File file(path);
  try {
    file.setCopyMaxBytes(0);  // read directly, no temporary copy
    file.open(/*delayLoad=*/false);
  } catch (const std::exception& e) {
    throw InputError(path + ": not a readable OpenVDB file (" + std::string(e.what()) + ")");
  }
  return file;
}

namespace {

// A read-only stream buffer over a window of a file, refilled by pread(): a seek inside the
// window moves a pointer and tellg() is arithmetic, where std::filebuf makes a system call of
// each and drops its buffer on every seek (OpenVDB seeks and tells once or twice a leaf).
class WindowBuffer final : public std::streambuf {
 public:
  static constexpr size_t kWindow = size_t(1) << 20;
  WindowBuffer(int fd, uint64_t size) : fd_(fd), size_(size), window_(kWindow) { setg(nullptr, nullptr, nullptr); }
  /// The errno of a failed pread (0: none).
  int error() const { return error_; }

 protected:
  int_type underflow() override {
    if (gptr() < egptr()) return traits_type::to_int_type(*gptr());
    start_ += uint64_t(egptr() - eback());
    return fill() ? traits_type::to_int_type(*gptr()) : traits_type::eof();
  }
  std::streamsize xsgetn(char* s, std::streamsize n) override {
    std::streamsize done = 0;
    while (done < n) {
      if (gptr() == egptr() && traits_type::eq_int_type(underflow(), traits_type::eof())) break;
      const std::streamsize k = std::min<std::streamsize>(n - done, egptr() - gptr());
      std::memcpy(s + done, gptr(), size_t(k));
      gbump(int(k));  // k ≤ the window (1 MiB): within int
      done += k;
    }
    return done;
  }
  pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode which) override {
    if (!(which & std::ios_base::in)) return pos_type(off_type(-1));
    const uint64_t here = start_ + uint64_t(gptr() - eback());
    const int64_t base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? int64_t(here) : int64_t(size_);
    const int64_t to = base + int64_t(off);
    if (to < 0 || uint64_t(to) > size_) return pos_type(off_type(-1));
    const uint64_t target = uint64_t(to);
    if (eback() && target >= start_ && target <= start_ + uint64_t(egptr() - eback())) {
      setg(eback(), eback() + (target - start_), egptr());  // inside the window: no read
    } else {
      start_ = target;
      setg(window_.data(), window_.data(), window_.data());  // empty: the next read fills it
    }
    return pos_type(off_type(target));
  }
  pos_type seekpos(pos_type pos, std::ios_base::openmode which) override {
    return seekoff(off_type(pos), std::ios_base::beg, which);
  }

 private:
  // Reads the window at start_; false at the end of the file or on a read error.
  bool fill() {
    if (start_ >= size_) return false;
    const size_t want = size_t(std::min<uint64_t>(window_.size(), size_ - start_));
    size_t got = 0;
    while (got < want) {
      const ssize_t r = ::pread(fd_, window_.data() + got, want - got, off_t(start_ + got));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        if (r < 0) error_ = errno;
        break;
      }
      got += size_t(r);
    }
    setg(window_.data(), window_.data(), window_.data() + got);
    return got > 0;
  }
  int fd_;
  uint64_t size_, start_ = 0;
  std::vector<char> window_;
  int error_ = 0;
};

// Archive's header parsing and per-grid reading are protected: this exposes them.
class VdbArchive final : public openvdb::io::Archive {
 public:
  using openvdb::io::Archive::readGrid;
  using openvdb::io::Archive::readGridCount;
  using openvdb::io::Archive::inputHasGridOffsets;
  using openvdb::io::Archive::readHeader;
  // Tags a stream with this file's versions and compression, as File::open does. OpenVDB
  // keeps the address of `meta` (the shared pointer itself): it must outlive the stream.
  void tag(std::istream& is, openvdb::io::StreamMetadata::Ptr& meta) const {
    meta = std::make_shared<openvdb::io::StreamMetadata>();
    meta->setSeekable(true);
    openvdb::io::setStreamMetadataPtr(is, meta, /*transfer=*/false);
    openvdb::io::setVersion(is, libraryVersion(), fileVersion());
    openvdb::io::setDataCompression(is, compression());
  }
};

}  // namespace

struct BufferedVdb::Impl {
  std::string path;
  int fd = -1;
  uint64_t size = 0;
  VdbArchive archive;
  std::vector<openvdb::io::GridDescriptor> grids;
  bool offsets = true;
};

BufferedVdb::BufferedVdb(const std::string& path) : impl_(std::make_unique<Impl>()) {
  init_openvdb();
  impl_->path = path;
  impl_->fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (impl_->fd < 0) throw InputError(path + ": cannot open for reading (" + std::strerror(errno) + ")");
  struct stat st {};
  if (::fstat(impl_->fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size <= 0)
    throw InputError(path + ": expected a non-empty regular .vdb file");
  impl_->size = uint64_t(st.st_size);
  try {
    WindowBuffer buf(impl_->fd, impl_->size);
    openvdb::io::StreamMetadata::Ptr meta_ptr;
    std::istream is(&buf);
    impl_->archive.readHeader(is);
    impl_->archive.tag(is, meta_ptr);
    impl_->offsets = impl_->archive.inputHasGridOffsets();
    if (!impl_->offsets) return;
    openvdb::MetaMap meta;
    meta.readMeta(is);
    const int32_t count = VdbArchive::readGridCount(is);
    for (int32_t i = 0; i < count && is; ++i) {
      openvdb::io::GridDescriptor gd;
      gd.read(is);
      gd.seekToEnd(is);
      impl_->grids.push_back(gd);
    }
    if (!is || buf.error()) throw InputError(path + ": truncated or corrupted .vdb file (grid descriptors)");
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": not a readable OpenVDB file (" + std::string(e.what()) + ")");
  }
}

BufferedVdb::~BufferedVdb() {
  if (impl_->fd >= 0) ::close(impl_->fd);
}

void release_tree_serially(openvdb::GridBase& grid) {
  // RootNode::clear() deletes its children, which delete theirs: no allocation.
  if (auto* f = dynamic_cast<openvdb::FloatGrid*>(&grid)) f->tree().root().clear();
  else if (auto* v = dynamic_cast<openvdb::Vec3SGrid*>(&grid)) v->tree().root().clear();
}

namespace {

// A grid whose buffers are read leaf by leaf, in the order Tree::readBuffers reads them (the
// root's table, each internal node's children by offset: the leaf iterator's order). A first
// pass walks the leaves through `is`, reading each one against an empty clip box (OpenVDB
// seeks past its values and allocates nothing; its value mask is put back) and noting where
// the leaves the clip keeps start; the second reads those leaves' values in parallel, each
// run of them through a window of its own on the file (pread). Each leaf's values are
// decoded on their own, so the grid is the same for any thread count. A leaf the clip
// rejects keeps no buffer.
template <class GridT>
class ClippedGrid final : public GridT {
 public:
  using Leaf = typename GridT::TreeType::LeafNodeType;
  ClippedGrid(const BufferedVdb::LeafClip& clip, BufferedVdb::LeafCount& count, int fd, uint64_t size)
      : clip_(clip), count_(count), fd_(fd), size_(size) {}
  void readBuffers(std::istream& is) override {
    if (this->hasMultiPassIO()) return GridT::readBuffers(is);
    const BufferedVdb::LeafKeep keep = clip_ ? clip_(*this) : nullptr;
    const bool half = this->saveFloatAsHalf();
    std::vector<Leaf*> leaves;
    std::vector<std::streamoff> at;
    for (auto it = this->tree().beginLeaf(); it; ++it) {
      ++count_.total;
      const std::streamoff pos = is.tellg();
      const auto mask = it->getValueMask();
      it->readBuffers(is, openvdb::CoordBBox(), half);
      it->setValueMask(mask);
      if (!keep || keep(it->origin())) leaves.push_back(&*it), at.push_back(pos);
    }
    if (!is) throw std::runtime_error("the leaf nodes' data ends early");
    count_.read = leaves.size();
    const openvdb::io::StreamMetadata::Ptr meta = openvdb::io::getStreamMetadataPtr(is);
    const void* background = openvdb::io::getGridBackgroundValuePtr(is);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.size(), 512), [&](const tbb::blocked_range<size_t>& r) {
      WindowBuffer buf(fd_, size_);
      std::istream in(&buf);
      // The grid's stream state (versions, compression, half floats, background), a copy
      // per task: reading a leaf counts it in the metadata.
      openvdb::io::StreamMetadata::Ptr own = std::make_shared<openvdb::io::StreamMetadata>(*meta);
      openvdb::io::setStreamMetadataPtr(in, own, /*transfer=*/true);
      openvdb::io::setGridBackgroundValuePtr(in, background);
      for (size_t i = r.begin(); i < r.end(); ++i) {
        in.seekg(at[i]);
        leaves[i]->readBuffers(in, half);
      }
      if (buf.error()) throw std::runtime_error(std::string("read error (") + std::strerror(buf.error()) + ")");
      if (!in) throw std::runtime_error("a leaf node's data ends early");
    });
  }
  // The grid as a plain GridT sharing this one's tree, transform and metadata.
  typename GridT::Ptr plain() { return typename GridT::Ptr(new GridT(*this, openvdb::ShallowCopy())); }

 private:
  const BufferedVdb::LeafClip& clip_;
  BufferedVdb::LeafCount& count_;
  int fd_;
  uint64_t size_;
};

template <class GridT>
bool make_clipped(const std::string& type, const BufferedVdb::LeafClip& clip, BufferedVdb::LeafCount& count, int fd,
                  uint64_t size, openvdb::GridBase::Ptr& grid, std::function<openvdb::GridBase::Ptr()>& plain) {
  if (type != GridT::gridType()) return false;
  auto g = std::make_shared<ClippedGrid<GridT>>(clip, count, fd, size);
  grid = g;
  plain = [g] { return openvdb::GridBase::Ptr(g->plain()); };
  return true;
}

}  // namespace

openvdb::GridBase::Ptr BufferedVdb::read_grid(const std::string& name) const {
  LeafCount count;
  return read_grid(name, LeafClip(), count);
}

openvdb::GridBase::Ptr BufferedVdb::read_grid(const std::string& name, const LeafClip& clip, LeafCount& count) const {
  if (!impl_->offsets) return nullptr;
  const openvdb::io::GridDescriptor* found = nullptr;
  for (const auto& gd : impl_->grids) {
    if (gd.gridName() != name) continue;
    if (found) return nullptr;  // several grids of this name: File's rules pick one
    found = &gd;
  }
  if (!found || found->isInstance()) return nullptr;
  WindowBuffer buf(impl_->fd, impl_->size);  // pread: one descriptor serves every thread
  openvdb::io::StreamMetadata::Ptr meta_ptr;
  std::istream is(&buf);
  impl_->archive.tag(is, meta_ptr);
  openvdb::GridBase::Ptr grid;
  try {
    std::function<openvdb::GridBase::Ptr()> plain;
    const std::string& type = found->gridType();
    const int fd = impl_->fd;
    const uint64_t size = impl_->size;
    if (!(make_clipped<openvdb::FloatGrid>(type, clip, count, fd, size, grid, plain) ||
          make_clipped<openvdb::Vec3SGrid>(type, clip, count, fd, size, grid, plain) ||
          make_clipped<openvdb::Int32Grid>(type, clip, count, fd, size, grid, plain)))
      grid = openvdb::GridBase::createGrid(type);
    grid->setSaveFloatAsHalf(found->saveFloatAsHalf());
    found->seekToGrid(is);
    VdbArchive::readGrid(grid, *found, is);
    if (plain) grid = plain();
  } catch (const std::bad_alloc&) {
    if (grid) release_tree_serially(*grid);
    grid.reset();
    throw RuntimeFailure(impl_->path + ": grid \"" + name + "\": out of memory reading it");
  } catch (const Error&) {
    throw;  // the clip's own (a memory check before the buffers)
  } catch (const std::exception& e) {
    throw InputError(impl_->path + ": grid \"" + name + "\": cannot read (" + e.what() + "); truncated or corrupted file?");
  }
  if (buf.error()) throw InputError(impl_->path + ": grid \"" + name + "\": read error (" + std::strerror(buf.error()) + ")");
  if (!is) throw InputError(impl_->path + ": grid \"" + name + "\": the data ends early; truncated or corrupted file?");
  return grid;
}

openvdb::FloatGrid::Ptr read_float_grid(const std::string& path, const std::string& name) {
  openvdb::io::File file = open_vdb(path);
  openvdb::GridBase::Ptr base;
  try {
    if (!file.hasGrid(name)) {
      std::string names;
      for (auto it = file.beginName(); it != file.endName(); ++it) names += (names.empty() ? "" : ", ") + *it;
      throw InputError(path + ": no grid named \"" + name + "\" (grids in the file: " +
                       (names.empty() ? "none" : names) + ")");
    }
    base = file.readGrid(name);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": grid \"" + name + "\": cannot read (" + e.what() + "); truncated or corrupted file?");
  }
  file.close();
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
  if (!grid)
    throw InputError(path + ": grid \"" + name + "\": expected a float scalar grid, found type " + base->valueType());
  for (auto it = grid->cbeginValueOn(); it; ++it) {
    if (!std::isfinite(*it)) {
      const auto c = it.getCoord();
      throw InputError(path + ": grid \"" + name + "\": non-finite value at voxel (" + std::to_string(c.x()) + ", " +
                       std::to_string(c.y()) + ", " + std::to_string(c.z()) + ")");
    }
  }
  return grid;
}

std::vector<GridInfo> read_grid_infos(const std::string& path) {
  openvdb::io::File file = open_vdb(path);
  std::vector<GridInfo> out;
  openvdb::GridPtrVecPtr grids;
  try {
    grids = file.readAllGridMetadata();
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read grid descriptors (" + std::string(e.what()) + ")");
  }
  for (const auto& g : *grids) {
    GridInfo info;
    info.name = g->getName();
    info.type = g->valueType();
    info.grid_class = openvdb::GridBase::gridClassToString(g->getGridClass());
    if (auto m = g->getMetadata<openvdb::Int64Metadata>("file_voxel_count")) info.active_voxels = uint64_t(m->value());
    auto lo = g->getMetadata<openvdb::Vec3IMetadata>("file_bbox_min");
    auto hi = g->getMetadata<openvdb::Vec3IMetadata>("file_bbox_max");
    if (lo && hi) info.index_bounds = openvdb::CoordBBox(openvdb::Coord(lo->value()), openvdb::Coord(hi->value()));
    info.voxel_size = g->transform().voxelSize()[0];
    if (auto m = g->getMetadata<openvdb::Int64Metadata>("file_mem_bytes")) info.mem_bytes = uint64_t(std::max<int64_t>(0, m->value()));
    out.push_back(info);
  }
  return out;
}

std::string grid_report(const std::string& path) {
  openvdb::io::File file = open_vdb(path);  // the structural checks, as for a render
  openvdb::GridPtrVecPtr grids;
  try {
    grids = file.getGrids();
    file.close();
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read the .vdb file (" + e.what() + ")");
  }
  std::ostringstream os;
  os << path << ": " << grids->size() << " grid(s)\n";
  for (const auto& g : *grids) {
    const openvdb::CoordBBox box = g->evalActiveVoxelBoundingBox();
    os << "  " << g->getName() << "  type=" << g->valueType() << "  class=" << openvdb::GridBase::gridClassToString(g->getGridClass())
       << "  active=" << g->activeVoxelCount() << "  voxel=" << g->voxelSize()[0];
    if (!box.empty()) {
      const auto lo = g->indexToWorld(box.min().asVec3d() - openvdb::Vec3d(0.5));
      const auto hi = g->indexToWorld(box.max().asVec3d() + openvdb::Vec3d(0.5));
      os << "  index=[" << box.min() << " .. " << box.max() << "]  world=[" << lo << " .. " << hi << "]";
    } else {
      os << "  (empty)";
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace shaft
