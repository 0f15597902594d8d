#include "shaft/core/file_digest.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"

namespace shaft {
namespace {

// Four independent lanes keep the multipliers busy; words are read little-endian.
struct Digest {
  uint64_t lane[4];
  uint64_t total = 0;
  explicit Digest(uint64_t seed) {
    for (int i = 0; i < 4; ++i) lane[i] = mix64(seed + uint64_t(i) * 0x9E3779B97F4A7C15ull);
  }
  static uint64_t word(const unsigned char* p) {
    uint64_t w = 0;
    for (int i = 7; i >= 0; --i) w = (w << 8) | p[i];
    return w;
  }
  // `size` is a multiple of 32 except for the last call.
  void update(const unsigned char* p, size_t size) {
    size_t i = 0;
    for (; i + 32 <= size; i += 32)
      for (int k = 0; k < 4; ++k) lane[k] = mix64(lane[k] ^ word(p + i + 8 * k));
    unsigned char tail[32] = {};
    if (i < size) {
      std::memcpy(tail, p + i, size - i);
      for (int k = 0; k < 4; ++k) lane[k] = mix64(lane[k] ^ word(tail + 8 * k));
    }
    total += size;
  }
  uint64_t finish() const {
    return hash_words(hash_words(lane[0], lane[1], lane[2]), lane[3], total);
  }
};

}  // namespace

uint64_t digest_bytes(const void* data, size_t size, uint64_t seed) {
  Digest d(seed);
  d.update(static_cast<const unsigned char*>(data), size);
  return d.finish();
}

std::string hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", (unsigned long long)v);
  return buf;
}

std::string FileDigest::text() const { return std::to_string(size) + ":" + hex64(hash); }

FileDigest digest_file(const std::string& path) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!f) throw InputError(path + ": cannot open for reading (" + std::strerror(errno) + ")");
  Digest d(0);
  std::vector<unsigned char> block(1 << 20);  // a multiple of 32
  size_t n = 0;
  while ((n = std::fread(block.data(), 1, block.size(), f.get())) > 0) d.update(block.data(), n);
  if (std::ferror(f.get())) throw InputError(path + ": read error");
  return {d.total, d.finish()};
}

}  // namespace shaft
