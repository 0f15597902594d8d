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
