#include "shaft/io/merge.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <memory>
#include <sstream>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfMultiPartInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfPartType.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfThreading.h>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"

namespace shaft {
namespace {

using Box = Imath::Box2i;

std::string box_text(int x0, int y0, int x1, int y1) {
  return "[" + std::to_string(x0) + ", " + std::to_string(x1) + ") × [" + std::to_string(y0) + ", " +
         std::to_string(y1) + ")";
}
std::string box_text(const Box& b) { return box_text(b.min.x, b.min.y, b.max.x + 1, b.max.y + 1); }

std::string string_attribute(const Imf::Header& h, const char* name) {
  const auto* a = h.findTypedAttribute<Imf::StringAttribute>(name);
  return a ? a->value() : std::string();
}

size_t type_bytes(Imf::PixelType t) { return t == Imf::HALF ? 2 : 4; }

std::string channels_text(const Imf::ChannelList& c) {
  std::string s;
  for (auto it = c.begin(); it != c.end(); ++it) {
    const char* t = it.channel().type == Imf::HALF ? "half" : it.channel().type == Imf::FLOAT ? "float" : "uint";
    s += (s.empty() ? "" : ",") + std::string(it.name()) + ":" + t;
  }
  return s;
}

struct Channel {
  std::string name;
  Imf::PixelType type;
  size_t bytes;
};

struct Tile {
  std::string path;
  std::unique_ptr<Imf::InputFile> file;
  Box dw;
};

// Opens one tile, refusing what this merge cannot keep exactly.
Tile open_tile(const std::string& path) {
  Tile t;
  t.path = path;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path + ": no such tile file");
  try {
    {
      Imf::MultiPartInputFile parts(path.c_str());
      if (parts.parts() != 1)
        throw InputError(path + ": has " + std::to_string(parts.parts()) + " parts; expected a single-part EXR tile");
      if (parts.header(0).hasType() && Imf::isDeepData(parts.header(0).type()))
        throw InputError(path + ": holds deep data; expected a flat EXR tile");
    }
    t.file = std::make_unique<Imf::InputFile>(path.c_str());
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read EXR (" + e.what() + ")");
  }
  t.dw = t.file->header().dataWindow();
  return t;
}

// The header agreement every tile must have with the first.
void check_agreement(const Tile& first, const Tile& t, const MergeOptions& o) {
  const Imf::Header &a = first.file->header(), &b = t.file->header();
  if (a.displayWindow() != b.displayWindow())
    throw InputError(t.path + ": display window " + box_text(b.displayWindow()) + " differs from " + first.path + "'s " +
                     box_text(a.displayWindow()) + " (tiles of different frames)");
  const std::string fa = string_attribute(a, "shaft:fingerprint"), fb = string_attribute(b, "shaft:fingerprint");
  if (o.require_fingerprint && fb.empty())
    throw InputError(t.path + ": no shaft:fingerprint attribute (not a shaft-render tile; --no-fingerprint merges anyway)");
  if (fa != fb)
    throw InputError(t.path + ": fingerprint " + (fb.empty() ? "(none)" : fb) + " differs from " + first.path + "'s " +
                     (fa.empty() ? "(none)" : fa) + " (tiles of different renders: scene, inputs, seed or version)");
  const std::string ca = channels_text(a.channels()), cb = channels_text(b.channels());
  if (ca != cb) throw InputError(t.path + ": channels " + cb + " differ from " + first.path + "'s " + ca);
  for (auto it = b.channels().begin(); it != b.channels().end(); ++it)
    if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
      throw InputError(t.path + ": channel " + std::string(it.name()) + " is sub-sampled, which is not supported");
  const Box& d = b.displayWindow();
  if (t.dw.min.x < d.min.x || t.dw.min.y < d.min.y || t.dw.max.x > d.max.x || t.dw.max.y > d.max.y)
    throw InputError(t.path + ": data window " + box_text(t.dw) + " reaches outside the display window " + box_text(d));
}

// Throws when the tiles' data windows leave part of the display window uncovered, naming
// the first uncovered rectangle (on the grid of all tile edges, top-left first).
void check_coverage(const std::vector<Tile>& tiles, const Box& display) {
  std::vector<int> xs{display.min.x, display.max.x + 1}, ys{display.min.y, display.max.y + 1};
  for (const Tile& t : tiles) {
    xs.push_back(t.dw.min.x), xs.push_back(t.dw.max.x + 1);
    ys.push_back(t.dw.min.y), ys.push_back(t.dw.max.y + 1);
  }
  for (auto* v : {&xs, &ys}) {
    std::sort(v->begin(), v->end());
    v->erase(std::unique(v->begin(), v->end()), v->end());
  }
  const size_t nx = xs.size() - 1, ny = ys.size() - 1;
  std::vector<uint8_t> covered(nx * ny, 0);
  auto index = [](const std::vector<int>& v, int c) { return size_t(std::lower_bound(v.begin(), v.end(), c) - v.begin()); };
  for (const Tile& t : tiles)
    for (size_t j = index(ys, t.dw.min.y); j < index(ys, t.dw.max.y + 1); ++j)
      for (size_t i = index(xs, t.dw.min.x); i < index(xs, t.dw.max.x + 1); ++i) covered[j * nx + i] = 1;
  uint64_t missing = 0;
  for (size_t j = 0; j < ny; ++j)
    for (size_t i = 0; i < nx; ++i)
      if (!covered[j * nx + i]) missing += uint64_t(xs[i + 1] - xs[i]) * uint64_t(ys[j + 1] - ys[j]);
  if (missing == 0) return;
  for (size_t j = 0; j < ny; ++j)
    for (size_t i = 0; i < nx; ++i) {
      if (covered[j * nx + i]) continue;
      size_t i1 = i + 1, j1 = j + 1;
      while (i1 < nx && !covered[j * nx + i1]) ++i1;
      auto row_free = [&](size_t r) {
        for (size_t k = i; k < i1; ++k)
          if (covered[r * nx + k]) return false;
        return true;
      };
      while (j1 < ny && row_free(j1)) ++j1;
      const uint64_t total = uint64_t(display.max.x - display.min.x + 1) * uint64_t(display.max.y - display.min.y + 1);
      throw InputError("pixels " + box_text(xs[i], ys[j], xs[i1], ys[j1]) + " are in no tile (" + std::to_string(missing) +
                       " of " + std::to_string(total) + " pixels missing from " + std::to_string(tiles.size()) +
                       " tile(s)); nothing written");
    }
}

Imf::Header output_header(const std::vector<Tile>& tiles) {
  Imf::Header h = tiles.front().file->header();
  h.dataWindow() = h.displayWindow();
  h.lineOrder() = Imf::INCREASING_Y;
  for (const char* name : {"shaft:region", "tiles", "chunkCount"})
    if (h.find(name) != h.end()) h.erase(name);
  if (h.hasType()) h.setType(Imf::SCANLINEIMAGE);
  double seconds = 0;
  bool all = true;
  for (const Tile& t : tiles) {
    const std::string s = string_attribute(t.file->header(), "shaft:render_seconds");
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || end == s.c_str()) all = false;
    else seconds += v;
  }
  if (all) h.insert("shaft:render_seconds", Imf::StringAttribute(std::to_string(seconds)));
  h.insert("shaft:merged_tiles", Imf::StringAttribute(std::to_string(tiles.size())));
  return h;
}

// One band of the output: every channel's plane and, per pixel, the tile that gave it.
struct Band {
  int x0 = 0, width = 0, y0 = 0, rows = 0;
  std::vector<std::vector<char>> planes;
  std::vector<int32_t> owner;
};

// Reads rows [y0, y1) of a tile into `scratch` and copies them into the band; a pixel that
// another tile gave already must be identical in every channel.
void read_tile_rows(const std::vector<Tile>& tiles, size_t ti, const std::vector<Channel>& channels, int y0, int y1,
                    Band& band, std::vector<std::vector<char>>& scratch, uint64_t& overlaps) {
  const Tile& t = tiles[ti];
  const int tw = t.dw.max.x - t.dw.min.x + 1, rows = y1 - y0;
  Imf::FrameBuffer fb;
  for (size_t c = 0; c < channels.size(); ++c) {
    const size_t b = channels[c].bytes;
    const size_t need = size_t(tw) * size_t(rows) * b;
    if (scratch[c].capacity() < need) scratch[c] = std::vector<char>(need);  // exact, not doubled
    scratch[c].resize(need);
    char* base = scratch[c].data() - (ptrdiff_t(t.dw.min.x) + ptrdiff_t(y0) * tw) * ptrdiff_t(b);
    fb.insert(channels[c].name, Imf::Slice(channels[c].type, base, b, b * size_t(tw)));
  }
  try {
    t.file->setFrameBuffer(fb);
    t.file->readPixels(y0, y1 - 1);
  } catch (const std::exception& e) {
    throw InputError(t.path + ": cannot read rows " + std::to_string(y0) + ".." + std::to_string(y1 - 1) + " (" +
                     e.what() + ")");
  }
  for (int y = y0; y < y1; ++y)
    for (int x = t.dw.min.x; x <= t.dw.max.x; ++x) {
      const size_t bi = size_t(y - band.y0) * size_t(band.width) + size_t(x - band.x0);
      const size_t si = size_t(y - y0) * size_t(tw) + size_t(x - t.dw.min.x);
      if (band.owner[bi] < 0) {
        band.owner[bi] = int32_t(ti);
        for (size_t c = 0; c < channels.size(); ++c)
          std::memcpy(band.planes[c].data() + bi * channels[c].bytes, scratch[c].data() + si * channels[c].bytes,
                      channels[c].bytes);
        continue;
      }
      ++overlaps;
      for (size_t c = 0; c < channels.size(); ++c)
        if (std::memcmp(band.planes[c].data() + bi * channels[c].bytes, scratch[c].data() + si * channels[c].bytes,
                        channels[c].bytes) != 0)
          throw InputError(t.path + " and " + tiles[size_t(band.owner[bi])].path + " overlap with different values at pixel (" +
                           std::to_string(x) + ", " + std::to_string(y) + "), channel " + channels[c].name +
                           "; nothing written");
    }
}

}  // namespace

MergeReport merge_tiles(const std::vector<std::string>& paths, const std::string& output, const MergeOptions& o,
                        Progress& progress) {
  if (paths.empty()) throw InputError("no tiles to merge");
  if (o.band_rows < 1) throw InputError("band rows must be positive");
  refuse_output_over_input(output, paths, "-o");
  if (o.threads > 0) Imf::setGlobalThreadCount(o.threads);  // blocks (de)compressed in parallel; same bits
  std::vector<Tile> tiles;
  tiles.reserve(paths.size());
  for (const std::string& p : paths) {
    tiles.push_back(open_tile(p));
    check_agreement(tiles.front(), tiles.back(), o);
  }
  const Box display = tiles.front().file->header().displayWindow();
  check_coverage(tiles, display);

  std::vector<Channel> channels;
  const Imf::ChannelList& cl = tiles.front().file->header().channels();
  for (auto it = cl.begin(); it != cl.end(); ++it)
    channels.push_back({it.name(), it.channel().type, type_bytes(it.channel().type)});

  MergeReport report;
  report.width = display.max.x - display.min.x + 1;
  report.height = display.max.y - display.min.y + 1;
  report.tiles = tiles.size();
  report.channels = channels.size();

  Band band;
  band.x0 = display.min.x;
  band.width = report.width;
  band.planes.resize(channels.size());
  std::vector<std::vector<char>> scratch(channels.size());
  AtomicOutput out(output);
  const int bands = (report.height + o.band_rows - 1) / o.band_rows;
  progress.begin("merging", uint64_t(bands));
  try {
    Imf::OutputFile file(out.temp_path().c_str(), output_header(tiles));
    for (int y0 = display.min.y; y0 <= display.max.y; y0 += o.band_rows) {
      progress.check_cancel();
      band.y0 = y0;
      band.rows = std::min(o.band_rows, display.max.y + 1 - y0);
      const size_t n = size_t(band.width) * size_t(band.rows);
      band.owner.assign(n, -1);
      Imf::FrameBuffer fb;
      for (size_t c = 0; c < channels.size(); ++c) {
        const size_t b = channels[c].bytes;
        band.planes[c].assign(n * b, 0);
        char* base = band.planes[c].data() - (ptrdiff_t(band.x0) + ptrdiff_t(y0) * band.width) * ptrdiff_t(b);
        fb.insert(channels[c].name, Imf::Slice(channels[c].type, base, b, b * size_t(band.width)));
      }
      for (size_t ti = 0; ti < tiles.size(); ++ti) {
        const int a = std::max(y0, tiles[ti].dw.min.y), z = std::min(y0 + band.rows, tiles[ti].dw.max.y + 1);
        if (a < z) read_tile_rows(tiles, ti, channels, a, z, band, scratch, report.overlap_pixels);
      }
      file.setFrameBuffer(fb);
      file.writePixels(band.rows);
      progress.advance(1);
    }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw RuntimeFailure(output + ": cannot write EXR (" + e.what() + ")");
  }
  progress.end();
  for (const auto& p : band.planes) report.buffer_bytes += double(p.capacity());
  for (const auto& p : scratch) report.buffer_bytes += double(p.capacity());
  report.buffer_bytes += double(band.owner.capacity() * sizeof(int32_t));
  out.commit();
  return report;
}

}  // namespace shaft
