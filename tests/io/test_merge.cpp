// shaft-merge's library part: tiles written as real EXR files (the layout shaft-render
// --tile writes) merge into exactly the full frame, and every broken tile set is refused
// with an error naming the tile or the missing pixels, leaving the output untouched.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfTiledOutputFile.h>
#include <half.h>

#include "shaft/core/error.h"
#include "shaft/core/hash.h"
#include "shaft/core/progress.h"
#include "shaft/io/image_io.h"
#include "shaft/io/merge.h"
#include "tool_runner.h"

namespace {

namespace fs = std::filesystem;
using shaft_test::scratch_dir;

// A full frame whose every value is a distinct hash (so a misplaced pixel shows).
shaft::Frame hashed_frame(int w, int h) {
  shaft::Frame f;
  f.width = w;
  f.height = h;
  const size_t n = size_t(w) * h;
  auto fill = [](std::vector<float>& v, size_t count, uint64_t key) {
    v.resize(count);
    for (size_t i = 0; i < count; ++i) v[i] = shaft::unit_float(shaft::hash_words(i, key)) * 4.f - 1.f;
  };
  fill(f.rgba, n * 4, 1), fill(f.io, n * 3, 2), fill(f.is, n * 3, 3), fill(f.depth, n, 4), fill(f.steps, n, 5);
  return f;
}

// The part [x0, x1) × [y0, y1) of a full frame, as a region render holds it.
shaft::Frame crop(const shaft::Frame& f, int x0, int y0, int x1, int y1) {
  shaft::Frame c;
  c.width = x1 - x0, c.height = y1 - y0, c.x0 = x0, c.y0 = y0, c.full_width = f.width, c.full_height = f.height;
  auto copy = [&](const std::vector<float>& src, std::vector<float>& dst, int k) {
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x)
        for (int i = 0; i < k; ++i) dst.push_back(src[(size_t(y) * f.width + x) * k + i]);
  };
  copy(f.rgba, c.rgba, 4), copy(f.io, c.io, 3), copy(f.is, c.is, 3), copy(f.depth, c.depth, 1), copy(f.steps, c.steps, 1);
  return c;
}

std::map<std::string, std::string> attrs(const std::string& fingerprint, double seconds = 1.5) {
  return {{"shaft:fingerprint", fingerprint}, {"shaft:render_seconds", std::to_string(seconds)}, {"shaft:note", "kept"}};
}

void expect_equal(const shaft::ExrImage& a, const shaft::ExrImage& b) {
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  ASSERT_EQ(a.channels.size(), b.channels.size());
  for (const auto& [name, v] : a.channels) {
    ASSERT_TRUE(b.channels.count(name)) << name;
    EXPECT_EQ(0, std::memcmp(v.data(), b.channels.at(name).data(), v.size() * sizeof(float))) << name;
  }
}

std::string merge_error(const std::vector<std::string>& tiles, const std::string& out, int band_rows = 32) {
  shaft::MergeOptions o;
  o.band_rows = band_rows;
  try {
    shaft::merge_tiles(tiles, out, o, shaft::null_progress());
  } catch (const shaft::InputError& e) {
    return e.what();
  }
  return "";
}

class Merge : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    full_ = hashed_frame(W, H);
    shaft::write_exr(dir_ + "/full.exr", full_, attrs("fp1"));
  }
  // Writes the 2×2 tiles of the frame (edges at x = 23, y = 11) and returns their paths.
  std::vector<std::string> four_tiles(const std::string& fp = "fp1") {
    std::vector<std::string> p;
    const int xs[] = {0, 23, W}, ys[] = {0, 11, H};
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) p.push_back(tile(xs[i], ys[j], xs[i + 1], ys[j + 1], fp));
    return p;
  }
  std::string tile(int x0, int y0, int x1, int y1, const std::string& fp = "fp1", const std::string& name = "") {
    const std::string path = dir_ + "/" + (name.empty() ? "t" + std::to_string(x0) + "_" + std::to_string(y0) + "_" +
                                                              std::to_string(x1) + "_" + std::to_string(y1) : name) + ".exr";
    shaft::write_exr(path, crop(full_, x0, y0, x1, y1), attrs(fp));
    return path;
  }
  static constexpr int W = 45, H = 37;
  std::string dir_;
  shaft::Frame full_;
};

TEST_F(Merge, FourTilesGiveTheFullFrameBitForBitWithTheMetadata) {
  const auto tiles = four_tiles();
  const shaft::ExrImage t = shaft::read_exr(tiles[3]);
  EXPECT_EQ(t.x0, 23);
  EXPECT_EQ(t.y0, 11);
  EXPECT_EQ(t.display_width, W);
  EXPECT_EQ(t.display_height, H);
  for (int band : {1, 7, 16, 32, 1000}) {
    shaft::MergeOptions o;
    o.band_rows = band;
    const shaft::MergeReport r = shaft::merge_tiles(tiles, dir_ + "/merged.exr", o, shaft::null_progress());
    EXPECT_EQ(r.tiles, 4u);
    EXPECT_EQ(r.channels, 12u);
    EXPECT_EQ(r.overlap_pixels, 0u);
    const shaft::ExrImage m = shaft::read_exr(dir_ + "/merged.exr");
    expect_equal(m, shaft::read_exr(dir_ + "/full.exr"));
    EXPECT_EQ(m.x0, 0);
    EXPECT_EQ(m.attributes.at("shaft:fingerprint"), "fp1");
    EXPECT_EQ(m.attributes.at("shaft:note"), "kept");
    EXPECT_EQ(m.attributes.at("shaft:merged_tiles"), "4");
    EXPECT_DOUBLE_EQ(std::stod(m.attributes.at("shaft:render_seconds")), 6.0);
  }
}

TEST_F(Merge, BuffersAreABandNotTheFrame) {
  const auto tiles = four_tiles();
  shaft::MergeOptions o;
  o.band_rows = 4;
  const shaft::MergeReport r = shaft::merge_tiles(tiles, dir_ + "/merged.exr", o, shaft::null_progress());
  // Band: 12 channels × 4 bytes × W × 4 rows + the owner map; scratch: one tile's band.
  EXPECT_LE(r.buffer_bytes, 48.0 * W * 4 + 4.0 * W * 4 + 48.0 * 23 * 4);
  EXPECT_GT(r.buffer_bytes, 48.0 * W * 4);
}

TEST_F(Merge, IdenticalOverlapsAreAllowedAndCounted) {
  auto tiles = four_tiles();
  tiles.push_back(tile(10, 5, 30, 20));  // straddles all four, same pixels
  tiles.push_back(tiles[0]);             // the same file twice
  const shaft::MergeReport r = shaft::merge_tiles(tiles, dir_ + "/merged.exr", {}, shaft::null_progress());
  EXPECT_EQ(r.overlap_pixels, 20u * 15u + 23u * 11u);
  expect_equal(shaft::read_exr(dir_ + "/merged.exr"), shaft::read_exr(dir_ + "/full.exr"));
}

TEST_F(Merge, ADifferingOverlapIsRefusedNamingBothTilesAndThePixel) {
  auto tiles = four_tiles();
  full_.rgba[(size_t(12) * W + 20) * 4 + 1] += 1.f;  // pixel (20, 12), G
  tiles.push_back(tile(18, 10, 25, 14, "fp1", "odd"));
  const std::string e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_NE(e.find("odd.exr"), std::string::npos) << e;
  EXPECT_NE(e.find("t0_11_23_37.exr"), std::string::npos) << e;
  EXPECT_NE(e.find("(20, 12)"), std::string::npos) << e;
  EXPECT_NE(e.find("channel G"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(dir_ + "/merged.exr"));
}

TEST_F(Merge, AMissingTileIsRefusedNamingItsRectangle) {
  auto tiles = four_tiles();
  tiles.erase(tiles.begin() + 2);  // [0, 23) × [11, 37)
  const std::string e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_NE(e.find("[0, 23) × [11, 37)"), std::string::npos) << e;
  EXPECT_NE(e.find(std::to_string(23 * 26) + " of " + std::to_string(W * H)), std::string::npos) << e;
  // A one-pixel gap: the last column of the last tile.
  tiles = four_tiles();
  tiles[3] = tile(23, 11, W - 1, H);
  tiles.push_back(tile(W - 1, 11, W, H - 1));
  EXPECT_NE(merge_error(tiles, dir_ + "/merged.exr").find("[44, 45) × [36, 37)"), std::string::npos);
  // One tile alone.
  EXPECT_NE(merge_error({tiles[0]}, dir_ + "/merged.exr").find("[23, 45) × [0, 37)"), std::string::npos);
}

TEST_F(Merge, TilesOfAnotherRenderAreRefused) {
  auto tiles = four_tiles();
  tiles[1] = tile(23, 0, W, 11, "fp2");
  std::string e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_NE(e.find(tiles[1] + ": fingerprint fp2 differs from " + tiles[0] + "'s fp1"), std::string::npos) << e;
  // No fingerprint at all.
  shaft::write_exr(tiles[1], crop(full_, 23, 0, W, 11), {});
  e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_NE(e.find(tiles[1] + ": no shaft:fingerprint"), std::string::npos) << e;
}

TEST_F(Merge, ADifferentDisplayWindowIsRefused) {
  auto tiles = four_tiles();
  shaft::Frame other = crop(full_, 23, 11, W, H);
  other.full_width = W + 1;
  shaft::write_exr(tiles[3], other, attrs("fp1"));
  const std::string e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_NE(e.find(tiles[3] + ": display window [0, 46) × [0, 37) differs"), std::string::npos) << e;
}

// A tile written with OpenEXR directly: only the channels given, of type `type`.
void write_raw_tile(const std::string& path, int W, int H, const Imath::Box2i& dw, const std::vector<std::string>& names,
                    Imf::PixelType type, bool tiled = false) {
  Imf::Header h(Imath::Box2i({0, 0}, {W - 1, H - 1}), dw);
  h.insert("shaft:fingerprint", Imf::StringAttribute("fp1"));
  const int w = dw.max.x - dw.min.x + 1, hh = dw.max.y - dw.min.y + 1;
  std::vector<uint32_t> buf(size_t(w) * hh, 0x3c00);  // half 1.0 / a tiny float / uint 15360
  Imf::FrameBuffer fb;
  const size_t b = type == Imf::HALF ? 2 : 4;
  std::vector<std::vector<char>> planes;
  for (const auto& n : names) {
    h.channels().insert(n, Imf::Channel(type));
    planes.emplace_back(size_t(w) * hh * b, char(0));
    for (size_t i = 0; i < size_t(w) * hh; ++i) std::memcpy(planes.back().data() + i * b, &buf[i], b);
    fb.insert(n, Imf::Slice(type, planes.back().data() - (ptrdiff_t(dw.min.x) + ptrdiff_t(dw.min.y) * w) * ptrdiff_t(b), b,
                            b * size_t(w)));
  }
  if (tiled) {
    h.setTileDescription(Imf::TileDescription(8, 8, Imf::ONE_LEVEL));
    Imf::TiledOutputFile f(path.c_str(), h);
    f.setFrameBuffer(fb);
    f.writeTiles(0, f.numXTiles() - 1, 0, f.numYTiles() - 1);
  } else {
    Imf::OutputFile f(path.c_str(), h);
    f.setFrameBuffer(fb);
    f.writePixels(hh);
  }
}

TEST_F(Merge, ChannelsMustAgreeInNamesAndTypes) {
  const std::string a = dir_ + "/a.exr", b = dir_ + "/b.exr";
  write_raw_tile(a, 20, 10, Imath::Box2i({0, 0}, {9, 9}), {"R", "G"}, Imf::FLOAT);
  write_raw_tile(b, 20, 10, Imath::Box2i({10, 0}, {19, 9}), {"R", "G", "B"}, Imf::FLOAT);
  EXPECT_NE(merge_error({a, b}, dir_ + "/m.exr").find(b + ": channels B:float,G:float,R:float differ from " + a +
                                                      "'s G:float,R:float"),
            std::string::npos);
  write_raw_tile(b, 20, 10, Imath::Box2i({10, 0}, {19, 9}), {"R", "G"}, Imf::HALF);
  EXPECT_NE(merge_error({a, b}, dir_ + "/m.exr").find("G:half,R:half differ"), std::string::npos);
}

TEST_F(Merge, HalfAndUintChannelsAndTiledInputsAreKeptExactly) {
  for (Imf::PixelType type : {Imf::HALF, Imf::UINT}) {
    const std::string a = dir_ + "/a.exr", b = dir_ + "/b.exr";
    write_raw_tile(a, 20, 10, Imath::Box2i({0, 0}, {9, 9}), {"Y", "Z"}, type);
    write_raw_tile(b, 20, 10, Imath::Box2i({10, 0}, {19, 9}), {"Y", "Z"}, type, /*tiled=*/true);
    const shaft::MergeReport r = shaft::merge_tiles({a, b}, dir_ + "/m.exr", {}, shaft::null_progress());
    EXPECT_EQ(r.width, 20);
    const shaft::ExrImage m = shaft::read_exr(dir_ + "/m.exr");
    const float want = type == Imf::HALF ? 1.0f : 15360.0f;
    for (float v : m.channels.at("Y")) ASSERT_EQ(v, want);
    EXPECT_EQ(m.width * m.height, 200);
  }
}

TEST_F(Merge, DataWindowOutsideTheDisplayWindowIsRefused) {
  const std::string a = dir_ + "/a.exr";
  write_raw_tile(a, 20, 10, Imath::Box2i({0, 0}, {20, 9}), {"R"}, Imf::FLOAT);
  EXPECT_NE(merge_error({a}, dir_ + "/m.exr").find(a + ": data window [0, 21) × [0, 10) reaches outside"),
            std::string::npos);
}

TEST_F(Merge, UnreadableTilesAreRefusedNamingTheFile) {
  auto tiles = four_tiles();
  // Truncated: the header is intact, the pixels are not.
  const std::string data = shaft_test::slurp(tiles[2]);
  shaft_test::write_text(tiles[2], data.substr(0, data.size() / 2));
  std::string e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_EQ(e.rfind(tiles[2] + ": ", 0), 0u) << e;
  shaft_test::write_text(tiles[2], "not an EXR");
  e = merge_error(tiles, dir_ + "/merged.exr");
  EXPECT_EQ(e.rfind(tiles[2] + ": cannot read EXR", 0), 0u) << e;
  e = merge_error({tiles[0], dir_ + "/nope.exr"}, dir_ + "/merged.exr");
  EXPECT_EQ(e.rfind(dir_ + "/nope.exr: ", 0), 0u) << e;
  EXPECT_FALSE(fs::exists(dir_ + "/merged.exr"));
  EXPECT_NE(merge_error({}, dir_ + "/merged.exr").find("no tiles"), std::string::npos);
}

TEST_F(Merge, AFailedMergeLeavesThePreviousOutputAndNoTemporary) {
  auto tiles = four_tiles();
  shaft::merge_tiles(tiles, dir_ + "/merged.exr", {}, shaft::null_progress());
  const std::string before = shaft_test::slurp(dir_ + "/merged.exr");
  full_.depth[size_t(30) * W + 40] = 99.f;
  tiles.push_back(tile(40, 30, 41, 31, "fp1", "bad_overlap"));  // refused late: in the last bands
  EXPECT_NE(merge_error(tiles, dir_ + "/merged.exr", 4).find("different values"), std::string::npos);
  EXPECT_EQ(shaft_test::slurp(dir_ + "/merged.exr"), before);
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
}

TEST_F(Merge, TheOutputMayNotBeATile) {
  const auto tiles = four_tiles();
  EXPECT_NE(merge_error(tiles, tiles[1]).find("names an input"), std::string::npos);
}

}  // namespace
