// Stateless integer hashing: the only source of randomness in shaft (docs/model.md).
// Every random number is a pure function of (cell or impulse, channel, seed), so results do
// not depend on thread count, tile order or compiler.
#pragma once

#include <cstdint>

namespace shaft {

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mixer.
constexpr uint64_t mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Hash of an ordered list of words; each word is folded in through the mixer.
constexpr uint64_t hash_words(uint64_t a, uint64_t b) { return mix64(mix64(a) ^ (b + 0x632BE59BD9B4E019ull)); }
constexpr uint64_t hash_words(uint64_t a, uint64_t b, uint64_t c) { return hash_words(hash_words(a, b), c); }
constexpr uint64_t hash_words(uint64_t a, uint64_t b, uint64_t c, uint64_t d) {
  return hash_words(hash_words(a, b, c), d);
}
constexpr uint64_t hash_words(uint64_t a, uint64_t b, uint64_t c, uint64_t d, uint64_t e) {
  return hash_words(hash_words(a, b, c, d), e);
}

/// Packs a signed voxel coordinate into one word (21 bits per axis, enough for ±1M voxels).
constexpr uint64_t pack_coord(int32_t x, int32_t y, int32_t z) {
  return (uint64_t(uint32_t(x) & 0x1FFFFFu) << 42) | (uint64_t(uint32_t(y) & 0x1FFFFFu) << 21) |
         uint64_t(uint32_t(z) & 0x1FFFFFu);
}

/// Hash of a voxel coordinate under a key (itself a hash of channel and seed): two mixer
/// rounds, cheap enough to call once per voxel in the bake's inner loop.
constexpr uint64_t hash_coord(int32_t x, int32_t y, int32_t z, uint64_t key) {
  return mix64((uint64_t(uint32_t(x)) | (uint64_t(uint32_t(y)) << 32)) ^ mix64(uint64_t(uint32_t(z)) ^ key));
}

/// Uniform double in [0, 1) from the top 53 bits of a hash.
constexpr double unit_double(uint64_t h) { return double(h >> 11) * 0x1.0p-53; }

/// Uniform float in [0, 1) from the top 24 bits of a hash.
constexpr float unit_float(uint64_t h) { return float(h >> 40) * 0x1.0p-24f; }

/// Named channels, so that two uses of one cell never draw the same number.
enum class Channel : uint64_t {
  kDensityWhite = 1,
  kDirection = 2,
  kDirectionFibonacci = 3,
  kGaborCount = 4,
  kGaborImpulse = 5,
  kPixelJitter = 6,
  kNeighbour = 7,
  kPixelSample = 8,
  kLensTime = 9,
};

/// The hash of (cell, channel, seed): the standard way to draw a number in shaft.
constexpr uint64_t cell_hash(uint64_t cell, Channel channel, uint64_t seed) {
  return hash_words(cell, uint64_t(channel), seed);
}

}  // namespace shaft
