#include "shaft/render/region.h"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <vector>

#include "shaft/core/error.h"

namespace shaft {
namespace {

// Strict decimal integer: digits only (an optional leading '-'), nothing after.
bool parse_int(const std::string& s, long long& v) {
  if (s.empty() || s.size() > 12) return false;
  size_t i = s[0] == '-' ? 1 : 0;
  if (i == s.size()) return false;
  for (size_t k = i; k < s.size(); ++k)
    if (s[k] < '0' || s[k] > '9') return false;
  v = std::strtoll(s.c_str(), nullptr, 10);
  return true;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> parts(1);
  for (char c : s) {
    if (c == sep) parts.emplace_back();
    else if (c != ' ') parts.back() += c;
  }
  return parts;
}

}  // namespace

std::string PixelRegion::text() const {
  return "[" + std::to_string(x0) + ", " + std::to_string(x1) + ") × [" + std::to_string(y0) + ", " +
         std::to_string(y1) + ")";
}

PixelRegion parse_region(const std::string& text, int width, int height, const std::string& option) {
  const std::string frame = std::to_string(width) + "×" + std::to_string(height);
  const std::vector<std::string> parts = split(text, ',');
  long long v[4];
  bool ok = parts.size() == 4;
  for (size_t i = 0; ok && i < 4; ++i) ok = parse_int(parts[i], v[i]);
  if (!ok) throw InputError(option + " " + text + ": expected X0,Y0,X1,Y1 (four integers, pixels [X0, X1) × [Y0, Y1))");
  if (!(0 <= v[0] && v[0] < v[2] && v[2] <= width && 0 <= v[1] && v[1] < v[3] && v[3] <= height))
    throw InputError(option + " " + text + ": expected 0 ≤ X0 < X1 ≤ " + std::to_string(width) + " and 0 ≤ Y0 < Y1 ≤ " +
                     std::to_string(height) + " (the frame is " + frame + ")");
  return {int(v[0]), int(v[1]), int(v[2]), int(v[3])};
}

TileGrid tile_grid(int tiles, int width, int height) {
  TileGrid best;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int c = 1; c <= tiles; ++c) {
    if (tiles % c != 0) continue;
    const int r = tiles / c;
    // |log(tile aspect)|: 0 for square tiles.
    const double cost = std::fabs(std::log((double(width) / c) / (double(height) / r)));
    if (cost <= best_cost + 1e-12) {
      best_cost = cost;
      best = {c, r};
    }
  }
  return best;
}

PixelRegion tile_region(int index, int tiles, int width, int height) {
  if (tiles < 1 || index < 0 || index >= tiles)
    throw InputError("--tile " + std::to_string(index) + "/" + std::to_string(tiles) +
                     ": expected I/N with N ≥ 1 and 0 ≤ I < N");
  const TileGrid g = tile_grid(tiles, width, height);
  if (g.columns > width || g.rows > height)
    throw InputError("--tile " + std::to_string(index) + "/" + std::to_string(tiles) + ": a " + std::to_string(width) +
                     "×" + std::to_string(height) + " frame cannot be cut into " + std::to_string(g.columns) + "×" +
                     std::to_string(g.rows) + " non-empty tiles");
  const int cx = index % g.columns, cy = index / g.columns;
  auto edge = [](int k, int n, int size) { return int(int64_t(k) * size / n); };
  return {edge(cx, g.columns, width), edge(cy, g.rows, height), edge(cx + 1, g.columns, width),
          edge(cy + 1, g.rows, height)};
}

PixelRegion parse_tile(const std::string& text, int width, int height, const std::string& option) {
  const std::vector<std::string> parts = split(text, '/');
  long long i = 0, n = 0;
  if (parts.size() != 2 || !parse_int(parts[0], i) || !parse_int(parts[1], n) || n < 1 || n > 1000000 || i < 0 ||
      i >= n)
    throw InputError(option + " " + text + ": expected I/N, the I-th of N tiles (0 ≤ I < N)");
  return tile_region(int(i), int(n), width, height);
}

}  // namespace shaft
