// Pixel regions of a frame: the part of the image one render computes (`--region`,
// `--tile I/N`), for splitting a frame over the tasks of a farm. Pixels are addressed as
// in the frame: x to the right, y = 0 the top row; a region is half-open [x0, x1) × [y0, y1).
#pragma once

#include <cstdint>
#include <string>

namespace shaft {

struct PixelRegion {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  uint64_t pixels() const { return uint64_t(width()) * uint64_t(height()); }
  bool operator==(const PixelRegion& o) const { return x0 == o.x0 && y0 == o.y0 && x1 == o.x1 && y1 == o.y1; }
  /// "[x0, x1) × [y0, y1)", the form every message uses.
  std::string text() const;
};

/// An interleaved subset of a frame's pixels, for a progressive render: the pixels
/// (phase + i·step, phase + j·step) of the frame, as a columns × rows picture of its own,
/// without those of a coarser lattice rendered before (skip_step > 0: the pixels whose x
/// and y are both ≡ skip_phase mod skip_step). The default is every pixel.
struct PixelLattice {
  int step = 1, phase = 0, skip_step = 0, skip_phase = 0;
  bool whole() const { return step == 1 && skip_step == 0; }
  int columns(int width) const { return width > phase ? (width - phase + step - 1) / step : 0; }
  int rows(int height) const { return height > phase ? (height - phase + step - 1) / step : 0; }
  bool skips(int x, int y) const { return skip_step > 0 && x % skip_step == skip_phase && y % skip_step == skip_phase; }
};

/// The whole frame.
inline PixelRegion full_region(int width, int height) { return {0, 0, width, height}; }

/// Parses "X0,Y0,X1,Y1" and checks 0 ≤ X0 < X1 ≤ width, 0 ≤ Y0 < Y1 ≤ height.
/// Throws InputError naming `option` and what was expected.
PixelRegion parse_region(const std::string& text, int width, int height, const std::string& option = "--region");

/// The columns × rows grid `--tile I/N` cuts a width × height frame into: the factorisation
/// of N whose tiles are closest to square (ties: more columns).
struct TileGrid {
  int columns = 1, rows = 1;
};
TileGrid tile_grid(int tiles, int width, int height);

/// Tile `index` (0-based, row-major from the top-left) of `tiles`: edges at ⌊k·W/columns⌋ and
/// ⌊k·H/rows⌋, so the tiles partition the frame. Throws InputError when index is out of
/// range or a tile would be empty (more columns than pixels).
PixelRegion tile_region(int index, int tiles, int width, int height);

/// Parses "I/N" (0 ≤ I < N) into tile_region(I, N, ...); throws InputError naming `option`.
PixelRegion parse_tile(const std::string& text, int width, int height, const std::string& option = "--tile");

}  // namespace shaft
