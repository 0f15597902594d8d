// Content digests of input files and strings: what an output's header records so that
// outputs of different inputs can be told apart (e.g. tiles of two renders not merged), and
// a result can be traced to the exact inputs that made it.
//
// digest_bytes / digest_file: a fast 64-bit non-cryptographic hash (mix64 over 8-byte words,
// four lanes): it detects mistakes, not tampering. file_sha256: the SHA-256 of a file.
//
// file_digests: both content digests of an input file from one read — the fast digest
// that fingerprints use and the SHA-256 that outputs record — kept across processes:
// re-rendering a scene whose 66 MB grid has not changed does not read and hash the grid
// again (docs/render.md "Input digests").
//
// The cache entry of a file is trusted only while the file is the one it describes: the
// same device, inode, size, modification and status-change times (nanoseconds). Any write,
// truncation, rename over it or utime call changes the status-change time, which user
// space cannot set back. A file changed less than `settle` seconds before it was hashed is
// not cached (a write within the file system's timestamp granularity might not move its
// times), nor is one that changed while it was read. Entries are written by rename, read
// strictly and ignored when malformed.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "shaft/core/cache_file.h"  // cache_root()

namespace shaft {

/// 64-bit digest of `size` bytes.
uint64_t digest_bytes(const void* data, size_t size, uint64_t seed = 0);

/// 16 lowercase hex digits.
std::string hex64(uint64_t v);

struct FileDigest {
  uint64_t size = 0;   ///< bytes
  uint64_t hash = 0;   ///< digest_bytes of the whole content
  /// "SIZE:HASH" (HASH in hex), the form headers store.
  std::string text() const;
};

/// Reads the whole file (in 1 MiB blocks). Throws InputError when it cannot be read.
FileDigest digest_file(const std::string& path);

/// "sha256:<64 hex digits>" of the file's bytes. Throws InputError when it cannot be read.
std::string file_sha256(const std::string& path);

struct FileDigests {
  FileDigest fast;        ///< digest_bytes of the content, and its size
  std::string sha256;     ///< "sha256:<64 hex digits>"
  bool from_cache = false;  ///< read from the cache entry, not computed
};

/// Digests of `path` through cache_root()/digests (computed when there is no cache), shared
/// by every caller in the process (computed once even when asked concurrently). Throws
/// InputError when the file cannot be read.
FileDigests file_digests(const std::string& path);

/// The same through the cache directory `dir` ("" = none), without the in-process sharing;
/// `settle`: seconds a file must have been unchanged to be cached (tests pass 0).
FileDigests file_digests(const std::string& path, const std::string& dir, double settle);

}  // namespace shaft
