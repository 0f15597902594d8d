// Both content digests of an input file from one read — the fast 64-bit digest that
// fingerprints use (file_digest.h) and the SHA-256 that outputs record (file_hash.h) — and
// kept across processes: re-rendering a scene whose 66 MB grid has not changed does not
// read and hash the grid again (docs/render.md "Input digests").
//
// The cache entry of a file is trusted only while the file is the one it describes: the
// same device, inode, size, modification and status-change times (nanoseconds). Any write,
// truncation, rename over it or utime call changes the status-change time, which user
// space cannot set back. A file changed less than `settle` seconds before it was hashed is
// not cached (a write within the file system's timestamp granularity might not move its
// times), nor is one that changed while it was read. Entries are written by rename, read
// strictly and ignored when malformed.
#pragma once

#include <string>

#include "shaft/core/cache_file.h"  // cache_root()
#include "shaft/core/file_digest.h"

namespace shaft {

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
