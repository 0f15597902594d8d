// Image comparison: the lit-region metrics of compare.h on small EXRs written with the real
// writer (and a HALF file written with OpenEXR directly), checked against sums done by hand,
// and the shaft-diff tool end to end.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <Imath/half.h>
#include <nlohmann/json.hpp>

#include "render_fixtures.h"
#include "shaft/core/error.h"
#include "shaft/io/compare.h"
#include "shaft/io/image_io.h"

namespace {

using namespace shaft_test;

constexpr int kW = 40, kH = 25;  // 1000 pixels: the 99.9th percentile is the 2nd largest

shaft::Frame blank(int w, int h) {
  shaft::Frame f;
  f.width = w;
  f.height = h;
  const size_t n = size_t(w) * h;
  f.rgba.assign(n * 4, 0.f);
  f.io.assign(n * 3, 0.f);
  f.is.assign(n * 3, 0.f);
  f.depth.assign(n, 0.f);
  f.steps.assign(n, 0.f);
  return f;
}

void set_rgb(shaft::Frame& f, size_t i, float r, float g, float b) {
  f.rgba[i * 4 + 0] = r;
  f.rgba[i * 4 + 1] = g;
  f.rgba[i * 4 + 2] = b;
}

// Reference: 100 grey pixels at 2 (the lit body), one firefly at 10, one red pixel
// R = 0.125 (Y = 0.2126 · 0.125 = 0.026575, just lit: the threshold is 0.01 · 2 = 0.02),
// one blue pixel B = 0.25 (Y = 0.01805: not lit), the rest 0.
// Test: the body at 2.25, the firefly at 9, the red pixel at R = 0.25, the blue pixel at 5,
// the background at 0.5 and one NaN in the background (none of which is lit).
constexpr size_t kFirefly = 500, kRed = 600, kBlue = 601, kNan = 999;

shaft::Frame reference_frame() {
  shaft::Frame f = blank(kW, kH);
  for (size_t i = 0; i < 100; ++i) set_rgb(f, i, 2, 2, 2);
  set_rgb(f, kFirefly, 10, 10, 10);
  set_rgb(f, kRed, 0.125f, 0, 0);
  set_rgb(f, kBlue, 0, 0, 0.25f);
  return f;
}

shaft::Frame test_frame() {
  shaft::Frame f = blank(kW, kH);
  for (size_t i = 0; i < size_t(kW) * kH; ++i) set_rgb(f, i, 0.5f, 0.5f, 0.5f);
  for (size_t i = 0; i < 100; ++i) set_rgb(f, i, 2.25f, 2.25f, 2.25f);
  set_rgb(f, kFirefly, 9, 9, 9);
  set_rgb(f, kRed, 0.25f, 0, 0);
  set_rgb(f, kBlue, 0, 0, 5);
  set_rgb(f, kNan, std::numeric_limits<float>::quiet_NaN(), 0.5f, 0.5f);
  return f;
}

TEST(Compare, LitRegionMetricsMatchHandSums) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/ref.exr", reference_frame(), {});
  shaft::write_exr(dir + "/test.exr", test_frame(), {});
  const shaft::CompareResult r = shaft::compare_exr(dir + "/test.exr", dir + "/ref.exr");
  // Lit: the 100 body pixels, the firefly and the red pixel; 3 channels each.
  // Σ(a − r)² = 300 · 0.25² + 3 · 1² + 0.125² = 18.75 + 3 + 0.015625
  // Σ r²      = 300 · 2² + 3 · 10² + 0.125²   = 1200 + 300 + 0.015625
  // Σ a − Σ r = (675 + 27 + 0.25) − (600 + 30 + 0.125)
  EXPECT_EQ(r.pixels, 1000u);
  EXPECT_EQ(r.lit_pixels, 102u);
  EXPECT_EQ(r.nonfinite, 1u);
  EXPECT_DOUBLE_EQ(r.reference_p999, 2.0);  // the firefly (10) is the maximum, not the percentile
  EXPECT_NEAR(r.rel_rmse, std::sqrt(21.765625 / 1500.015625), 1e-12);
  EXPECT_NEAR(r.rel_bias, 72.125 / 630.125, 1e-12);
  EXPECT_NEAR(r.max_err, 1.0 / 2.0, 1e-12);
}

TEST(Compare, LitFractionMovesTheThreshold) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/ref.exr", reference_frame(), {});
  shaft::write_exr(dir + "/test.exr", test_frame(), {});
  shaft::CompareOptions o;
  o.lit_fraction = 0.005;  // threshold 0.01: the blue pixel (Y = 0.01805) is now lit
  const shaft::CompareResult r = shaft::compare_exr(dir + "/test.exr", dir + "/ref.exr", o);
  EXPECT_EQ(r.lit_pixels, 103u);
  EXPECT_NEAR(r.max_err, (5.0 - 0.25) / 2.0, 1e-12);
  EXPECT_NEAR(r.rel_rmse, std::sqrt((21.765625 + 4.75 * 4.75) / (1500.015625 + 0.0625)), 1e-12);
}

TEST(Compare, IdenticalImagesHaveZeroError) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/ref.exr", reference_frame(), {});
  const shaft::CompareResult r = shaft::compare_exr(dir + "/ref.exr", dir + "/ref.exr");
  EXPECT_EQ(r.rel_rmse, 0.0);
  EXPECT_EQ(r.rel_bias, 0.0);
  EXPECT_EQ(r.max_err, 0.0);
  EXPECT_EQ(r.nonfinite, 0u);
}

TEST(Compare, AnyChannelListAndItsLuminance) {
  const std::string dir = test_dir();
  shaft::Frame ref = reference_frame(), test = reference_frame();
  for (size_t i = 0; i < size_t(kW) * kH; ++i) {
    ref.io[i * 3 + 0] = test.io[i * 3 + 0] = i < 10 ? 1.f : 0.f;  // Io.R only
    test.rgba[i * 4] += 1;                                          // the beauty differs everywhere
  }
  test.io[0] = 1.5f;
  shaft::write_exr(dir + "/ref.exr", ref, {});
  shaft::write_exr(dir + "/test.exr", test, {});
  shaft::CompareOptions o;
  o.channels = shaft::parse_channel_list("Io.R,Io.G,Io.B");
  const shaft::CompareResult r = shaft::compare_exr(dir + "/test.exr", dir + "/ref.exr", o);
  // Y = 0.2126 on the 10 pixels; P = 0.2126 (10 ≥ 1000 − 999 values at the top).
  EXPECT_EQ(r.lit_pixels, 10u);
  EXPECT_NEAR(r.rel_rmse, std::sqrt(0.25 / 10.0), 1e-12);
  EXPECT_NEAR(r.rel_bias, 0.5 / 10.0, 1e-12);
  EXPECT_NEAR(r.max_err, 0.5 / 0.2126, 1e-9);
  // One channel: its luminance is the value itself.
  o.channels = {"Io.R"};
  const shaft::CompareResult one = shaft::compare_exr(dir + "/test.exr", dir + "/ref.exr", o);
  EXPECT_NEAR(one.max_err, 0.5, 1e-12);
}

TEST(Compare, ReadsHalfChannels) {
  // vdb_render writes HALF R,G,B,A; read_exr must widen them, not read garbage.
  const std::string dir = test_dir();
  const int w = 4, h = 3;
  std::vector<Imath::half> px(size_t(w) * h * 3);
  for (size_t i = 0; i < px.size(); ++i) px[i] = Imath::half(0.25f * float(i));  // exact in half
  {
    Imf::Header header(w, h);
    Imf::FrameBuffer fb;
    const char* names[3] = {"R", "G", "B"};
    for (int c = 0; c < 3; ++c) {
      header.channels().insert(names[c], Imf::Channel(Imf::HALF));
      fb.insert(names[c], Imf::Slice(Imf::HALF, reinterpret_cast<char*>(px.data() + c), 3 * sizeof(Imath::half),
                                     3 * sizeof(Imath::half) * w));
    }
    Imf::OutputFile file((dir + "/half.exr").c_str(), header);
    file.setFrameBuffer(fb);
    file.writePixels(h);
  }
  const shaft::ExrImage img = shaft::read_exr(dir + "/half.exr");
  ASSERT_EQ(img.width, w);
  ASSERT_EQ(img.height, h);
  for (size_t i = 0; i < size_t(w) * h; ++i) {
    EXPECT_EQ(img.channels.at("R")[i], 0.25f * float(i * 3));
    EXPECT_EQ(img.channels.at("B")[i], 0.25f * float(i * 3 + 2));
  }
  // The same values as FLOAT through shaft's writer compare as identical.
  shaft::Frame f = blank(w, h);
  for (size_t i = 0; i < size_t(w) * h; ++i) set_rgb(f, i, float(px[i * 3]), float(px[i * 3 + 1]), float(px[i * 3 + 2]));
  shaft::write_exr(dir + "/float.exr", f, {});
  EXPECT_EQ(shaft::compare_exr(dir + "/half.exr", dir + "/float.exr").rel_rmse, 0.0);
}

TEST(Compare, RefusesWhatCannotBeCompared) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/a.exr", reference_frame(), {});
  shaft::write_exr(dir + "/small.exr", blank(4, 2), {});
  std::string msg = input_error_of([&] { shaft::compare_exr(dir + "/small.exr", dir + "/a.exr"); });
  EXPECT_NE(msg.find("small.exr is 4x2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("a.exr is 40x25"), std::string::npos) << msg;

  shaft::CompareOptions o;
  o.channels = {"R", "Q"};
  msg = input_error_of([&] { shaft::compare_exr(dir + "/a.exr", dir + "/a.exr", o); });
  EXPECT_NE(msg.find("no channel \"Q\""), std::string::npos) << msg;
  EXPECT_NE(msg.find("Io.R"), std::string::npos) << msg;  // lists what the file has

  shaft::write_exr(dir + "/black.exr", blank(kW, kH), {});
  msg = input_error_of([&] { shaft::compare_exr(dir + "/a.exr", dir + "/black.exr"); });
  EXPECT_NE(msg.find("no lit pixel"), std::string::npos) << msg;

  EXPECT_NE(input_error_of([&] { shaft::compare_exr(dir + "/missing.exr", dir + "/a.exr"); }).find("missing.exr"),
            std::string::npos);
  EXPECT_NE(input_error_of([] { shaft::parse_channel_list("R,,B"); }), "");
  EXPECT_NE(input_error_of([] { shaft::parse_channel_list("R,G,"); }), "");
  o.channels = {"R"};
  o.lit_fraction = 1.5;
  EXPECT_NE(input_error_of([&] { shaft::compare_exr(dir + "/a.exr", dir + "/a.exr", o); }), "");
}

TEST(ShaftDiff, PrintsJsonWithTheTestsRenderTime) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/ref.exr", reference_frame(), {});
  shaft::write_exr(dir + "/test.exr", test_frame(), {{"shaft:render_seconds", "1.250000"}});
  const RunResult r = run(SHAFT_DIFF_EXE, "'" + dir + "/test.exr' '" + dir + "/ref.exr' --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(line_count(r.out), 1);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j.at("rel_rmse").get<double>(), std::sqrt(21.765625 / 1500.015625), 1e-12);
  EXPECT_NEAR(j.at("rel_bias").get<double>(), 72.125 / 630.125, 1e-12);
  EXPECT_NEAR(j.at("max_err").get<double>(), 0.5, 1e-12);
  EXPECT_EQ(j.at("lit_pixels").get<int>(), 102);
  EXPECT_EQ(j.at("pixels").get<int>(), 1000);
  EXPECT_EQ(j.at("nonfinite").get<int>(), 1);
  EXPECT_DOUBLE_EQ(j.at("test_seconds").get<double>(), 1.25);
  // Without the attribute there is no test_seconds; the plain form is one line too.
  const RunResult self = run(SHAFT_DIFF_EXE, "'" + dir + "/ref.exr' '" + dir + "/ref.exr' --json");
  ASSERT_EQ(self.exit_code, 0) << self.err;
  EXPECT_FALSE(nlohmann::json::parse(self.out).contains("test_seconds"));
  const RunResult plain = run(SHAFT_DIFF_EXE, "'" + dir + "/test.exr' '" + dir + "/ref.exr' --lit-fraction 0.005");
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_EQ(line_count(plain.out), 1);
  EXPECT_NE(plain.out.find("lit 103/1000"), std::string::npos) << plain.out;
}

TEST(ShaftDiff, BadInputIsOneLineAndExitTwo) {
  const std::string dir = test_dir();
  shaft::write_exr(dir + "/ref.exr", reference_frame(), {});
  shaft::write_exr(dir + "/small.exr", blank(3, 3), {});
  for (const std::string& args :
       {"'" + dir + "/small.exr' '" + dir + "/ref.exr'", "'" + dir + "/ref.exr' '" + dir + "/nope.exr'",
        "'" + dir + "/ref.exr' '" + dir + "/ref.exr' --channels R,X", "'" + dir + "/ref.exr'",
        "'" + dir + "/ref.exr' '" + dir + "/ref.exr' --frobnicate"}) {
    const RunResult r = run(SHAFT_DIFF_EXE, args);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_EQ(line_count(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("shaft-diff: error: ", 0), 0u) << r.err;
    EXPECT_TRUE(r.out.empty());
  }
}

}  // namespace
