// Image output: the EXR round trip (every layer, header attributes) and the sRGB preview.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include <png.h>

#include "render_fixtures.h"
#include "shaft/io/image_io.h"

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

}  // namespace
