#include "shaft/io/image_io.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <memory>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <png.h>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"

namespace shaft {
namespace {

struct Plane {
  const char* name;
  const float* base;
  size_t stride;  // floats per pixel
};

uint8_t srgb8(double v) {
  v = std::clamp(v, 0.0, 1.0);
  const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
  return uint8_t(std::lround(s * 255.0));
}

}  // namespace

void write_exr(const std::string& path, const Frame& f, const std::map<std::string, std::string>& attributes) {
  AtomicOutput out(path);
  const Plane planes[] = {
      {"R", f.rgba.data() + 0, 4},  {"G", f.rgba.data() + 1, 4},  {"B", f.rgba.data() + 2, 4},
      {"A", f.rgba.data() + 3, 4},  {"Io.R", f.io.data() + 0, 3}, {"Io.G", f.io.data() + 1, 3},
      {"Io.B", f.io.data() + 2, 3}, {"Is.R", f.is.data() + 0, 3}, {"Is.G", f.is.data() + 1, 3},
      {"Is.B", f.is.data() + 2, 3}, {"depth.Z", f.depth.data(), 1}, {"steps.Y", f.steps.data(), 1},
  };
  try {
    // Display window: the full frame; data window: the rendered region (a tile of a farm render).
    const Imath::Box2i display(Imath::V2i(0, 0), Imath::V2i(f.display_width() - 1, f.display_height() - 1));
    const Imath::Box2i data(Imath::V2i(f.x0, f.y0), Imath::V2i(f.x0 + f.width - 1, f.y0 + f.height - 1));
    Imf::Header header(display, data);
    header.compression() = Imf::ZIP_COMPRESSION;
    // OpenEXR addresses pixel (x, y) of the data window at base + x·xStride + y·yStride.
    const ptrdiff_t origin = ptrdiff_t(f.x0) + ptrdiff_t(f.y0) * f.width;
    for (const auto& [k, v] : attributes) header.insert(k, Imf::StringAttribute(v));
    Imf::FrameBuffer fb;
    for (const Plane& p : planes) {
      header.channels().insert(p.name, Imf::Channel(Imf::FLOAT));
      const float* base = p.base - origin * ptrdiff_t(p.stride);
      fb.insert(p.name, Imf::Slice(Imf::FLOAT, (char*)base, sizeof(float) * p.stride,
                                   sizeof(float) * p.stride * size_t(f.width)));
    }
    Imf::OutputFile file(out.temp_path().c_str(), header);
    file.setFrameBuffer(fb);
    file.writePixels(f.height);
  } catch (const std::exception& e) {
    throw RuntimeFailure(path + ": cannot write EXR (" + e.what() + ")");
  }
  out.commit();
}

void write_png_preview(const std::string& path, const Frame& f, double exposure_stops) {
  AtomicOutput out(path);
  const double gain = std::exp2(exposure_stops);
  std::vector<uint8_t> rows(size_t(f.width) * f.height * 3);
  for (size_t i = 0; i < size_t(f.width) * f.height; ++i)
    for (int c = 0; c < 3; ++c) rows[i * 3 + c] = srgb8(double(f.rgba[i * 4 + c]) * gain);
  std::FILE* fp = std::fopen(out.temp_path().c_str(), "wb");
  if (!fp) throw RuntimeFailure(path + ": cannot open for writing");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(fp);
    throw RuntimeFailure(path + ": libpng failed to write the preview");
  }
  png_init_io(png, fp);
  png_set_IHDR(png, info, png_uint_32(f.width), png_uint_32(f.height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  for (int y = 0; y < f.height; ++y) png_write_row(png, rows.data() + size_t(y) * f.width * 3);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fclose(fp) != 0) throw RuntimeFailure(path + ": write error");
  out.commit();
}

ExrImage read_exr(const std::string& path) {
  ExrImage img;
  try {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i dw = file.header().dataWindow();
    img.width = dw.max.x - dw.min.x + 1;
    img.height = dw.max.y - dw.min.y + 1;
    img.x0 = dw.min.x;
    img.y0 = dw.min.y;
    const Imath::Box2i disp = file.header().displayWindow();
    img.display_x0 = disp.min.x;
    img.display_y0 = disp.min.y;
    img.display_width = disp.max.x - disp.min.x + 1;
    img.display_height = disp.max.y - disp.min.y + 1;
    Imf::FrameBuffer fb;
    // Every channel is read into a FLOAT slice: OpenEXR converts HALF (what vdb_render
    // writes) and UINT on the way in. Sub-sampled channels would need another layout.
    for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it) {
      if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
        throw InputError(path + ": channel \"" + std::string(it.name()) + "\" is sub-sampled, which is not supported");
      auto& v = img.channels[it.name()];
      v.assign(size_t(img.width) * img.height, 0.f);
      // OpenEXR addresses pixel (x, y) of the data window at base + x·xStride + y·yStride.
      const ptrdiff_t origin = (ptrdiff_t(dw.min.x) + ptrdiff_t(dw.min.y) * img.width) * ptrdiff_t(sizeof(float));
      fb.insert(it.name(), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(v.data()) - origin, sizeof(float),
                                      sizeof(float) * size_t(img.width)));
    }
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    for (auto it = file.header().begin(); it != file.header().end(); ++it)
      if (const auto* s = dynamic_cast<const Imf::StringAttribute*>(&it.attribute())) img.attributes[it.name()] = s->value();
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read EXR (" + e.what() + ")");
  }
  return img;
}

}  // namespace shaft
