// Image output: the EXR round trip (every layer, header attributes) and the sRGB preview.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include <png.h>
// jpeglib.h needs FILE and size_t declared first (cstdio above).
#include <jpeglib.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "render_fixtures.h"
#include "shaft/core/error.h"
#include "shaft/io/image_io.h"

#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>

namespace {

using namespace shaft_test;

shaft::Frame ramp(int w, int h) {
  shaft::Frame f;
  f.width = w;
  f.height = h;
  const size_t n = size_t(w) * h;
  f.rgba.resize(n * 4);
  f.io.resize(n * 3);
  f.is.resize(n * 3);
  f.depth.resize(n);
  f.steps.resize(n);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 4; ++c) f.rgba[i * 4 + c] = float(i) * 0.01f + c;
    for (int c = 0; c < 3; ++c) {
      f.io[i * 3 + c] = float(i) + 0.25f * c;
      f.is[i * 3 + c] = -float(i) - 0.5f * c;
    }
    f.depth[i] = 1e-3f * float(i);
    f.steps[i] = float(i % 7);
  }
  return f;
}

// The ramp as a w × h tile at (x0, y0) of a full_w × full_h frame (a region render's EXR).
shaft::Frame tile_ramp(int w, int h, int x0, int y0, int full_w, int full_h) {
  shaft::Frame f = ramp(w, h);
  f.x0 = x0;
  f.y0 = y0;
  f.full_width = full_w;
  f.full_height = full_h;
  return f;
}

TEST(ImageIo, ExrRoundTripsEveryLayerAndAttribute) {
  const std::string dir = test_dir();
  const shaft::Frame f = ramp(7, 5);
  shaft::write_exr(dir + "/a.exr", f, {{"shaft:scene", "{\"version\":1}"}, {"shaft:seed", "9"}});
  const shaft::ExrImage img = shaft::read_exr(dir + "/a.exr");
  ASSERT_EQ(img.width, 7);
  ASSERT_EQ(img.height, 5);
  EXPECT_EQ(img.channels.size(), 12u);
  for (size_t i = 0; i < 35; ++i) {
    EXPECT_EQ(img.channels.at("R")[i], f.rgba[i * 4]);
    EXPECT_EQ(img.channels.at("A")[i], f.rgba[i * 4 + 3]);
    EXPECT_EQ(img.channels.at("Io.B")[i], f.io[i * 3 + 2]);
    EXPECT_EQ(img.channels.at("Is.G")[i], f.is[i * 3 + 1]);
    EXPECT_EQ(img.channels.at("depth.Z")[i], f.depth[i]);
    EXPECT_EQ(img.channels.at("steps.Y")[i], f.steps[i]);
  }
  EXPECT_EQ(img.attributes.at("shaft:scene"), "{\"version\":1}");
  EXPECT_EQ(img.attributes.at("shaft:seed"), "9");
}

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The band writer's file is write_exr()'s of the whole frame, byte for byte (a tile of a
// larger frame, bands of uneven heights, attributes and matrices given only at the end),
// and it leaves no temporary behind.
TEST(ImageIo, ExrWrittenInBandsIsWriteExrsFile) {
  const std::string dir = test_dir();
  shaft::Frame f = tile_ramp(37, 29, 3, 5, 50, 40);
  const std::map<std::string, std::string> attrs{{"shaft:scene", "{\"version\":1}"}, {"shaft:render_seconds", "1.5"}};
  const std::map<std::string, std::array<double, 16>> m{{"worldToCamera", {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16}}};
  shaft::write_exr(dir + "/a.exr", f, attrs, m, 1.25);
  {
    shaft::Frame shape = f;
    shape.rgba.clear();
    shaft::ExrBandWriter w(dir + "/b.exr", shape, 1.25);
    int y = 0;
    for (int rows : {7, 1, 13, 8}) {
      shaft::Frame band;
      band.width = f.width;
      band.height = rows;
      band.x0 = f.x0;
      band.y0 = f.y0 + y;
      const size_t at = size_t(y) * f.width, n = size_t(rows) * f.width;
      band.rgba.assign(f.rgba.begin() + std::ptrdiff_t(at * 4), f.rgba.begin() + std::ptrdiff_t((at + n) * 4));
      band.io.assign(f.io.begin() + std::ptrdiff_t(at * 3), f.io.begin() + std::ptrdiff_t((at + n) * 3));
      band.is.assign(f.is.begin() + std::ptrdiff_t(at * 3), f.is.begin() + std::ptrdiff_t((at + n) * 3));
      band.depth.assign(f.depth.begin() + std::ptrdiff_t(at), f.depth.begin() + std::ptrdiff_t(at + n));
      band.steps.assign(f.steps.begin() + std::ptrdiff_t(at), f.steps.begin() + std::ptrdiff_t(at + n));
      w.write(band);
      y += rows;
    }
    EXPECT_FALSE(fs::exists(dir + "/b.exr"));  // nothing at the path before finish()
    w.finish(attrs, m);
  }
  const std::string a = file_bytes(dir + "/a.exr"), b = file_bytes(dir + "/b.exr");
  ASSERT_GT(a.size(), 1000u);
  EXPECT_TRUE(a == b) << a.size() << " against " << b.size() << " bytes";
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
}

// The header alone (--resume's check): no channel held, yet a file cut short still throws.
TEST(ImageIo, ExrHeaderReadDecodesEveryBlockButHoldsNoChannel) {
  const std::string dir = test_dir();
  shaft::Frame f = tile_ramp(40, 30, 2, 3, 50, 40);
  shaft::write_exr(dir + "/a.exr", f, {{"shaft:fingerprint", "abc"}});
  const shaft::ExrImage h = shaft::read_exr(dir + "/a.exr", false);
  EXPECT_TRUE(h.channels.empty());
  EXPECT_EQ(h.attributes.at("shaft:fingerprint"), "abc");
  EXPECT_EQ(h.x0, 2);
  EXPECT_EQ(h.y0, 3);
  EXPECT_EQ(h.width, 40);
  EXPECT_EQ(h.height, 30);
  EXPECT_EQ(h.display_width, 50);
  const std::string bytes = file_bytes(dir + "/a.exr");
  std::ofstream(dir + "/cut.exr", std::ios::binary) << bytes.substr(0, bytes.size() * 2 / 3);
  EXPECT_THROW(shaft::read_exr(dir + "/cut.exr", false), shaft::InputError);
}

// The preview made from the EXR read back row by row is the frame's preview, byte for byte
// (PNG and JPEG, a tile's data window), with the same fraction at full white.
TEST(ImageIo, PreviewOfTheExrIsTheFramesPreview) {
  const std::string dir = test_dir();
  shaft::Frame f = tile_ramp(31, 17, 4, 6, 40, 30);
  for (size_t i = 0; i < f.rgba.size(); ++i) f.rgba[i] = float(i % 97) * 0.013f;  // some over white at +1
  shaft::write_exr(dir + "/a.exr", f, {});
  for (const char* name : {"p.png", "p.jpg"}) {
    shaft::write_preview(dir + "/frame_" + name, f, 1.0);
    const double sat = shaft::write_preview_of_exr(dir + "/exr_" + name, dir + "/a.exr", 1.0);
    EXPECT_TRUE(file_bytes(dir + "/frame_" + name) == file_bytes(dir + "/exr_" + name)) << name;
    EXPECT_EQ(sat, shaft::preview_saturated_fraction(f, 1.0));
    EXPECT_GT(sat, 0.0);
  }
  EXPECT_THROW(shaft::write_preview_of_exr(dir + "/q.png", dir + "/missing.exr", 0.0), shaft::RuntimeFailure);
  EXPECT_FALSE(fs::exists(dir + "/q.png"));
}

TEST(ImageIo, ExrBandsOutOfOrderAreRefusedAndNothingIsWritten) {
  const std::string dir = test_dir();
  const shaft::Frame f = ramp(6, 4);
  {
    shaft::ExrBandWriter w(dir + "/b.exr", f);
    shaft::Frame band = f;
    band.height = 2;
    band.y0 = 1;  // row 0 skipped
    EXPECT_THROW(w.write(band), shaft::RuntimeFailure);
    EXPECT_THROW(w.finish({}), shaft::RuntimeFailure);  // rows missing
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 0);
}

// The luminance statistics of parts added in any order are the whole frame's, and both are
// the nearest-rank percentiles of a full sort (brute force), ties and zeros included.
TEST(ImageIo, LuminanceOfBandsIsTheWholeFramesInAnyOrder) {
  shaft::Frame f = ramp(23, 19);
  std::mt19937 rng(7);
  for (float& v : f.rgba) v = rng() % 5 == 0 ? 0.f : float(rng() % 1000) * 1e-3f;  // ties and zeros
  const shaft::LuminanceStats whole = shaft::luminance_stats(f);
  shaft::LuminanceAccumulator acc(size_t(f.width) * f.height);
  for (int y0 : {15, 0, 9, 4}) {  // rows [15, 19), [0, 4), [9, 15), [4, 9)
    const int y1 = y0 == 15 ? 19 : y0 == 0 ? 4 : y0 == 9 ? 15 : 9;
    shaft::Frame part;
    part.width = f.width;
    part.height = y1 - y0;
    part.rgba.assign(f.rgba.begin() + std::ptrdiff_t(size_t(y0) * f.width * 4),
                     f.rgba.begin() + std::ptrdiff_t(size_t(y1) * f.width * 4));
    acc.add(part);
  }
  const shaft::LuminanceStats parts = acc.stats();
  std::vector<double> l;
  for (size_t i = 0; i < f.rgba.size() / 4; ++i)
    l.push_back(0.2126 * f.rgba[i * 4] + 0.7152 * f.rgba[i * 4 + 1] + 0.0722 * f.rgba[i * 4 + 2]);
  std::sort(l.begin(), l.end());
  const auto rank = [&](double p) { return l[size_t(std::ceil(p * double(l.size()))) - 1]; };
  for (const shaft::LuminanceStats& s : {whole, parts}) {
    EXPECT_EQ(s.p50, rank(0.5));
    EXPECT_EQ(s.p90, rank(0.9));
    EXPECT_EQ(s.p99, rank(0.99));
    EXPECT_EQ(s.p999, rank(0.999));
    EXPECT_EQ(s.max, l.back());
    EXPECT_EQ(s.zero_fraction, double(std::count(l.begin(), l.end(), 0.0)) / double(l.size()));
  }
}

// Luminances closer than a float's spacing: the statistics of parts are still the exact
// doubles of a full sort (the luminance is held as doubles, not rounded).
TEST(ImageIo, LuminanceIsExactBelowTheFloatsSpacing) {
  shaft::Frame f = ramp(64, 9);
  std::mt19937 rng(3);
  for (size_t i = 0; i < f.rgba.size() / 4; ++i) {
    // R = G = 0.5, B a few float ulps apart: 0.0722·ulp(B) is below the ulp of the luminance.
    f.rgba[i * 4] = f.rgba[i * 4 + 1] = 0.5f;
    f.rgba[i * 4 + 2] = std::nextafter(0.5f, 1.f) + float(rng() % 5) * 6e-8f;
  }
  std::vector<double> sorted;
  for (size_t i = 0; i < f.rgba.size() / 4; ++i)
    sorted.push_back(0.2126 * f.rgba[i * 4] + 0.7152 * f.rgba[i * 4 + 1] + 0.0722 * f.rgba[i * 4 + 2]);
  std::sort(sorted.begin(), sorted.end());
  ASSERT_NE(sorted.front(), sorted.back());
  ASSERT_EQ(float(sorted.front()), float(sorted.back()));  // one float: only the doubles tell them apart
  shaft::LuminanceAccumulator acc;
  for (int y0 = 0; y0 < f.height; y0 += 4) {
    shaft::Frame part;
    part.width = f.width;
    part.height = std::min(4, f.height - y0);
    part.rgba.assign(f.rgba.begin() + std::ptrdiff_t(size_t(y0) * f.width * 4),
                     f.rgba.begin() + std::ptrdiff_t(size_t(y0 + part.height) * f.width * 4));
    acc.add(part);
  }
  const shaft::LuminanceStats s = acc.stats();
  const auto rank = [&](double p) { return sorted[size_t(std::ceil(p * double(sorted.size()))) - 1]; };
  EXPECT_EQ(s.p50, rank(0.5));
  EXPECT_EQ(s.p90, rank(0.9));
  EXPECT_EQ(s.p99, rank(0.99));
  EXPECT_EQ(s.p999, rank(0.999));
  EXPECT_EQ(s.max, sorted.back());
}

TEST(ImageIo, PreviewIsExposedSrgb) {
  const std::string dir = test_dir();
  shaft::Frame f = ramp(4, 1);
  // Linear 0, 0.0031308 (the sRGB knee), 0.5 (2^−1, exposed by +1 stop to 1.0) and 4.
  const float v[4] = {0.f, 0.0031308f / 2, 0.25f, 4.f};
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 3; ++c) f.rgba[size_t(i) * 4 + c] = v[i];
  shaft::write_png_preview(dir + "/p.png", f, 1.0);
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  ASSERT_TRUE(png_image_begin_read_from_file(&img, (dir + "/p.png").c_str()));
  img.format = PNG_FORMAT_RGB;
  std::vector<uint8_t> px(PNG_IMAGE_SIZE(img));
  ASSERT_TRUE(png_image_finish_read(&img, nullptr, px.data(), 0, nullptr));
  EXPECT_EQ(px[0], 0);
  EXPECT_EQ(px[3], 10);  // 12.92 · 0.0031308 · 255 = 10.3
  EXPECT_EQ(px[6], 188);  // 0.5 → 1.055 · 0.5^(1/2.4) − 0.055 = 0.7354 → 187.5
  EXPECT_EQ(px[9], 255);  // clamped
}

// The tone curve: the identity below the knee, then a shoulder that is continuous with
// slope 1 at the knee (checked by finite differences), monotone, and stays below 1.
TEST(ImageIo, ToneCurveHasASoftShoulder) {
  EXPECT_EQ(shaft::tone_curve(0.0), 0.0);
  EXPECT_EQ(shaft::tone_curve(0.5), 0.5);
  EXPECT_EQ(shaft::tone_curve(shaft::kToneKnee), shaft::kToneKnee);
  const double h = 1e-6, k = shaft::kToneKnee;
  EXPECT_NEAR((shaft::tone_curve(k + h) - shaft::tone_curve(k)) / h, 1.0, 1e-5);
  double prev = 0;
  for (double v = 0.01; v < 8; v *= 1.1) {  // beyond ~11 the shoulder rounds to 1 in double
    const double y = shaft::tone_curve(v);
    EXPECT_GT(y, prev) << v;
    EXPECT_LT(y, 1.0) << v;
    prev = y;
  }
  // 1.0 exposed is no longer white: 0.7 + 0.3·(1 − e^{−1}).
  EXPECT_NEAR(shaft::tone_curve(1.0), 0.7 + 0.3 * (1 - std::exp(-1.0)), 1e-12);
}

// Percentiles against a brute-force nearest rank, and the auto-exposure rule.
TEST(ImageIo, LuminancePercentilesAndAutoExposure) {
  shaft::Frame f = ramp(37, 23);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.f, 3.f);
  for (size_t i = 0; i < f.rgba.size(); ++i) f.rgba[i] = i % 11 == 0 ? 0.f : u(rng);
  const size_t n = 37 * 23;
  std::vector<double> l(n);
  for (size_t i = 0; i < n; ++i) l[i] = 0.2126 * f.rgba[i * 4] + 0.7152 * f.rgba[i * 4 + 1] + 0.0722 * f.rgba[i * 4 + 2];
  std::sort(l.begin(), l.end());
  const auto rank = [&](double p) {
    // The smallest value with at least p·n values at or below it.
    for (size_t i = 0; i < n; ++i)
      if (double(i + 1) >= p * double(n)) return l[i];
    return l.back();
  };
  const shaft::LuminanceStats s = shaft::luminance_stats(f);
  EXPECT_EQ(s.p50, rank(0.5));
  EXPECT_EQ(s.p90, rank(0.9));
  EXPECT_EQ(s.p99, rank(0.99));
  EXPECT_EQ(s.p999, rank(0.999));
  EXPECT_EQ(s.max, l.back());
  EXPECT_NEAR(shaft::auto_exposure(f), std::log2(0.7 / rank(0.99)), 1e-12);
  EXPECT_EQ(shaft::auto_exposure(s), shaft::auto_exposure(f));
  // An all-black frame keeps exposure 0; a frame lit in under 1 % of its pixels uses the max.
  std::fill(f.rgba.begin(), f.rgba.end(), 0.f);
  EXPECT_EQ(shaft::auto_exposure(f), 0.0);
  EXPECT_EQ(shaft::luminance_stats(f).zero_fraction, 1.0);
  for (int c = 0; c < 3; ++c) f.rgba[c] = 4.f;
  EXPECT_NEAR(shaft::auto_exposure(f), std::log2(0.7 / 4.0), 1e-12);
  EXPECT_NEAR(shaft::preview_saturated_fraction(f, 10.0), 1.0 / double(n), 1e-12);
}

// The preview's format follows the extension: a JPEG that libjpeg decodes to the frame's
// size and values; unknown extensions are refused and write nothing.
TEST(ImageIo, PreviewFormatFollowsTheExtension) {
  const std::string dir = test_dir();
  shaft::Frame f = ramp(16, 8);
  for (size_t i = 0; i < 16 * 8; ++i)
    for (int c = 0; c < 3; ++c) f.rgba[i * 4 + c] = 0.25f;
  EXPECT_EQ(shaft::preview_format("a/b.JPG"), shaft::PreviewFormat::kJpeg);
  EXPECT_EQ(shaft::preview_format("a.b/c"), shaft::PreviewFormat::kUnknown);
  shaft::write_preview(dir + "/p.jpeg", f, 0.0);
  std::FILE* fp = std::fopen((dir + "/p.jpeg").c_str(), "rb");
  ASSERT_NE(fp, nullptr);
  jpeg_decompress_struct cinfo{};
  jpeg_error_mgr jerr{};
  cinfo.err = jpeg_std_error(&jerr);
  jpeg_create_decompress(&cinfo);
  jpeg_stdio_src(&cinfo, fp);
  ASSERT_EQ(jpeg_read_header(&cinfo, TRUE), JPEG_HEADER_OK);
  jpeg_start_decompress(&cinfo);
  EXPECT_EQ(cinfo.output_width, 16u);
  EXPECT_EQ(cinfo.output_height, 8u);
  std::vector<uint8_t> row(16 * 3);
  JSAMPROW r = row.data();
  jpeg_read_scanlines(&cinfo, &r, 1);
  // 0.25 linear → sRGB 0.537 → 137; JPEG is lossy on flat colour by a level or two.
  EXPECT_NEAR(row[0], 137, 2);
  jpeg_abort_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  std::fclose(fp);
  EXPECT_THROW(shaft::write_preview(dir + "/p.tiff", f, 0.0), shaft::InputError);
  EXPECT_FALSE(fs::exists(dir + "/p.tiff"));
}

// Matrix attributes round-trip as OpenEXR M44f (the standard camera attributes).
TEST(ImageIo, MatrixAttributesRoundTrip) {
  const std::string dir = test_dir();
  std::array<double, 16> m{};
  for (int i = 0; i < 16; ++i) m[size_t(i)] = 0.5 * i - 3;
  shaft::write_exr(dir + "/m.exr", ramp(3, 2), {}, {{"worldToCamera", m}});
  const shaft::ExrImage img = shaft::read_exr(dir + "/m.exr");
  ASSERT_EQ(img.matrices.count("worldToCamera"), 1u);
  EXPECT_EQ(img.matrices.at("worldToCamera"), m);
}

// The camera's pixel aspect is the header's standard pixelAspectRatio (read back here by
// OpenEXR itself and by read_exr); square pixels by default.
TEST(ImageIo, PixelAspectRatioIsWritten) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/pa.exr", ramp(4, 3), {}, {}, 1.0 / 1.5);
  shaft::write_exr(dir + "/sq.exr", ramp(4, 3), {});
  Imf::InputFile file((dir + "/pa.exr").c_str());
  EXPECT_FLOAT_EQ(file.header().pixelAspectRatio(), float(1.0 / 1.5));
  EXPECT_FLOAT_EQ(float(shaft::read_exr(dir + "/pa.exr").pixel_aspect), float(1.0 / 1.5));
  EXPECT_EQ(shaft::read_exr(dir + "/sq.exr").pixel_aspect, 1.0);
  EXPECT_THROW(shaft::write_exr(dir + "/bad.exr", ramp(4, 3), {}, {}, 0.0), shaft::InputError);
}

}  // namespace

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <functional>

#include <openvdb/openvdb.h>

#include "shaft/core/error.h"
#include "shaft/io/vdb_io.h"

namespace {

// Issue 17: on a full disk the .vdb writer (OpenVDB's io::File) left a truncated file and
// reported success; the EXR writer's last flush happened in a destructor that swallows
// errors. Each writer, in a child process under a 64 KiB file size limit, must now throw
// RuntimeFailure naming the file and the reason, and leave the previous file and no
// temporary behind.
TEST(ImageIo, WritersReportAFileSizeLimit) {
  const std::string dir = shaft_test::test_dir();
  shaft::Frame f = ramp(400, 300);  // ~5 MB of floats; noise keeps the PNG far above 64 KiB
  uint32_t state = 12345;
  for (float& v : f.rgba) {
    state = state * 1664525u + 1013904223u;
    v = float(state >> 8) / float(1 << 24);
  }
  shaft::init_openvdb();
  auto grid = openvdb::FloatGrid::create(0.f);
  grid->setName("density");
  for (int i = 0; i < 200000; ++i) grid->tree().setValue(openvdb::Coord(i % 97, (i / 97) % 89, i / (97 * 89) * 3), float(i));
  const std::vector<std::pair<std::string, std::function<void(const std::string&)>>> writers = {
      {"out.exr", [&](const std::string& p) { shaft::write_exr(p, f, {}); }},
      {"out.png", [&](const std::string& p) { shaft::write_png_preview(p, f, 0.0); }},
      {"out.vdb", [&](const std::string& p) { shaft::write_vdb(p, {grid}, openvdb::MetaMap(), shaft::VdbCompression::kNone); }},
  };
  for (const auto& [name, write] : writers) {
    const std::string path = dir + "/" + name;
    { std::FILE* fp = std::fopen(path.c_str(), "wb"); std::fputs("previous", fp); std::fclose(fp); }
    const pid_t pid = fork();
    if (pid == 0) {
      std::signal(SIGXFSZ, SIG_IGN);
      const rlimit lim{64 << 10, 64 << 10};
      setrlimit(RLIMIT_FSIZE, &lim);
      try {
        write(path);
      } catch (const shaft::RuntimeFailure& e) {
        const std::string msg = e.what();
        std::fprintf(stderr, "%s: %s\n", name.c_str(), msg.c_str());
        _exit(msg.find(path + ": cannot write") != std::string::npos && msg.find("File too large") != std::string::npos ? 0 : 2);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "%s: not a RuntimeFailure: %s\n", name.c_str(), e.what());
        _exit(3);
      }
      _exit(1);  // wrote "successfully" past the limit
    }
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status)) << name << ": killed by signal " << WTERMSIG(status);
    EXPECT_EQ(WEXITSTATUS(status), 0) << name << ": 1 = no error reported, 2 = wrong message, 3 = wrong exception";
    std::FILE* fp = std::fopen(path.c_str(), "rb");
    char buf[16] = {};
    const size_t got = fp ? std::fread(buf, 1, sizeof buf, fp) : 0;
    if (fp) std::fclose(fp);
    EXPECT_EQ(std::string(buf, got), "previous") << name;
    for (const auto& e : std::filesystem::directory_iterator(dir))
      EXPECT_EQ(e.path().filename().string().find(".tmp-shaft-"), std::string::npos) << e.path();
  }
  // Without the limit the same writers succeed: the failure above was the limit's.
  for (const auto& [name, write] : writers) {
    write(dir + "/" + name);
    EXPECT_GT(std::filesystem::file_size(dir + "/" + name), size_t(64 << 10)) << name;
  }
}

}  // namespace
