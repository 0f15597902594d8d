// Writes the N tiles of a W×H frame as shaft-render --tile writes them (12 float layers,
// display window = frame, data window = tile, one fingerprint), filled with hashed values
// that do not compress: the worst case for timing shaft-merge (bench/farm_split.py).
// Usage: bench_merge_tiles W H N DIR
#include <cstdio>
#include <cstdlib>
#include <string>

#include "shaft/core/hash.h"
#include "shaft/io/frame.h"
#include "shaft/io/image_io.h"
#include "shaft/render/region.h"

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: bench_merge_tiles W H N DIR\n");
    return 2;
  }
  const int W = std::atoi(argv[1]), H = std::atoi(argv[2]), N = std::atoi(argv[3]);
  const std::string dir = argv[4];
  for (int i = 0; i < N; ++i) {
    const shaft::PixelRegion r = shaft::tile_region(i, N, W, H);
    shaft::Frame f;
    f.width = r.width(), f.height = r.height(), f.x0 = r.x0, f.y0 = r.y0, f.full_width = W, f.full_height = H;
    const size_t n = r.pixels();
    f.rgba.resize(n * 4), f.io.resize(n * 3), f.is.resize(n * 3), f.depth.resize(n), f.steps.resize(n);
    for (int y = r.y0; y < r.y1; ++y)
      for (int x = r.x0; x < r.x1; ++x) {
        const uint64_t p = uint64_t(y) * W + x;
        const size_t q = size_t(y - r.y0) * f.width + (x - r.x0);
        for (int k = 0; k < 4; ++k) f.rgba[q * 4 + k] = shaft::unit_float(shaft::hash_words(p, k));
        for (int k = 0; k < 3; ++k) f.io[q * 3 + k] = shaft::unit_float(shaft::hash_words(p, 4 + k));
        for (int k = 0; k < 3; ++k) f.is[q * 3 + k] = shaft::unit_float(shaft::hash_words(p, 7 + k));
        f.depth[q] = shaft::unit_float(shaft::hash_words(p, 10));
        f.steps[q] = shaft::unit_float(shaft::hash_words(p, 11));
      }
    shaft::write_exr(dir + "/tile" + std::to_string(i) + ".exr", f, {{"shaft:fingerprint", "bench"}});
  }
  return 0;
}
