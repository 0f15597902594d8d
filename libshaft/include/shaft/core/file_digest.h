// Content digests of input files and strings: what an output's header records so that
// outputs of different inputs can be told apart (e.g. tiles of two renders not merged).
// A fast 64-bit non-cryptographic hash (mix64 over 8-byte words, four lanes): it detects
// mistakes, not tampering.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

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

}  // namespace shaft
