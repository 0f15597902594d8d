#include "shaft/io/image_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstddef>
#include <csetjmp>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <ostream>
#include <stdexcept>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfIO.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfMatrixAttribute.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfThreading.h>
#include <png.h>
#include <pthread.h>
#include <tbb/global_control.h>
// jpeglib.h needs FILE and size_t declared before it (cstdio, cstddef above).
#include <jpeglib.h>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"
#include "shaft/io/exr_output.h"

namespace shaft {
namespace {

struct Plane {
  const char* name;
  const float* base;
  size_t stride;  // floats per pixel
};

void png_write_to_stream(png_structp png, png_bytep data, png_size_t n) {
  auto* os = static_cast<std::ostream*>(png_get_io_ptr(png));
  os->write(reinterpret_cast<const char*>(data), std::streamsize(n));
  if (!*os) png_error(png, "write failed");
}

void png_flush_stream(png_structp png) { static_cast<std::ostream*>(png_get_io_ptr(png))->flush(); }

uint8_t srgb8(double v) {
  v = std::clamp(tone_curve(v), 0.0, 1.0);
  const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
  return uint8_t(std::lround(s * 255.0));
}

// The preview's rows, asked for in increasing y: a pointer to row y's 8-bit RGB, valid
// until the next call.
using RowSource = std::function<const uint8_t*(int y)>;

void encode_row(const float* rgba, int width, double gain, uint8_t* out) {
  for (size_t i = 0; i < size_t(width); ++i)
    for (int c = 0; c < 3; ++c) out[i * 3 + c] = srgb8(double(rgba[i * 4 + c]) * gain);
}

// The rows of f's beauty exposed by `exposure_stops`, one row held.
RowSource frame_rows(const Frame& f, double exposure_stops, std::vector<uint8_t>& row) {
  row.assign(size_t(f.width) * 3, 0);
  const double gain = std::exp2(exposure_stops);
  return [&f, &row, gain](int y) {
    encode_row(f.rgba.data() + size_t(y) * size_t(f.width) * 4, f.width, gain, row.data());
    return row.data();
  };
}

struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
};

void jpeg_fail(j_common_ptr c) { std::longjmp(reinterpret_cast<JpegError*>(c->err)->jump, 1); }

void write_jpeg_rows(const std::string& path, int width, int height, const RowSource& rows) {
  AtomicOutput out(path);
  jpeg_compress_struct cinfo{};
  JpegError err{};
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = jpeg_fail;
  if (setjmp(err.jump)) {
    jpeg_destroy_compress(&cinfo);
    std::free(buf);
    throw RuntimeFailure(path + ": libjpeg failed to write the preview");
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, &buf, &size);
  cinfo.image_width = JDIMENSION(width);
  cinfo.image_height = JDIMENSION(height);
  cinfo.input_components = 3;
  cinfo.in_color_space = JCS_RGB;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, 92, TRUE);
  jpeg_start_compress(&cinfo, TRUE);
  try {
    while (cinfo.next_scanline < cinfo.image_height) {
      JSAMPROW row = const_cast<uint8_t*>(rows(int(cinfo.next_scanline)));
      jpeg_write_scanlines(&cinfo, &row, 1);
    }
  } catch (...) {  // the rows' source failed (an EXR read back)
    jpeg_destroy_compress(&cinfo);
    std::free(buf);
    throw;
  }
  jpeg_finish_compress(&cinfo);
  jpeg_destroy_compress(&cinfo);
  out.stream().write(reinterpret_cast<const char*>(buf), std::streamsize(size));
  std::free(buf);
  out.commit();
}

double luminance(const Frame& f, size_t i) {
  return 0.2126 * f.rgba[i * 4] + 0.7152 * f.rgba[i * 4 + 1] + 0.0722 * f.rgba[i * 4 + 2];
}

void write_png_rows(const std::string& path, int width, int height, const RowSource& rows) {
  AtomicOutput out(path);
  std::ostream& os = out.stream();
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    out.throw_if_failed();
    throw RuntimeFailure(path + ": libpng failed to write the preview");
  }
  png_set_write_fn(png, &os, png_write_to_stream, png_flush_stream);
  png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
  png_write_info(png, info);
  try {
    for (int y = 0; y < height; ++y) png_write_row(png, rows(y));
  } catch (...) {  // the rows' source failed (an EXR read back)
    png_destroy_write_struct(&png, &info);
    throw;
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  out.commit();
}

}  // namespace

double tone_curve(double v) {
  if (!(v > kToneKnee)) return v;
  const double span = 1.0 - kToneKnee;
  return kToneKnee - span * std::expm1(-(v - kToneKnee) / span);
}

void LuminanceAccumulator::add(const Frame& f) {
  const size_t n = size_t(f.width) * f.height;
  for (size_t i = 0; i < n; ++i) {
    values_.push_back(luminance(f, i));
    zeros_ += values_.back() == 0.0;
  }
}

LuminanceStats LuminanceAccumulator::stats() {
  LuminanceStats s;
  std::vector<double>& l = values_;
  const size_t n = l.size();
  if (n == 0) return s;
  // Nearest rank: the smallest value with at least p·n values at or below it. Order
  // statistics by selection, in increasing rank, each on what lies above the last: the
  // values a full sort would give, in linear time (whatever order the pixels came in).
  auto from = l.begin();
  const auto q = [&](double p) {
    const size_t rank = size_t(std::ceil(p * double(n)));
    const auto at = l.begin() + std::ptrdiff_t(std::min(n, std::max<size_t>(rank, 1)) - 1);
    std::nth_element(from, at, l.end());
    from = at;
    return *at;
  };
  s.p50 = q(0.5);
  s.p90 = q(0.9);
  s.p99 = q(0.99);
  s.p999 = q(0.999);
  s.max = *std::max_element(from, l.end());
  s.zero_fraction = double(zeros_) / double(n);
  return s;
}

LuminanceStats luminance_stats(const Frame& f) {
  LuminanceAccumulator a;
  a.add(f);
  return a.stats();
}

double auto_exposure(const Frame& f) { return auto_exposure(luminance_stats(f)); }

double auto_exposure(const LuminanceStats& s) {
  const double ref = s.p99 > 0 ? s.p99 : s.max;
  if (!(ref > 0) || !std::isfinite(ref)) return 0.0;
  return std::clamp(std::log2(kToneKnee / ref), -64.0, 64.0);
}

namespace {

size_t saturated(const uint8_t* row, int width) {
  size_t sat = 0;
  for (size_t i = 0; i < size_t(width); ++i) sat += row[i * 3] == 255 || row[i * 3 + 1] == 255 || row[i * 3 + 2] == 255;
  return sat;
}

}  // namespace

double preview_saturated_fraction(const Frame& f, double exposure_stops) {
  const size_t n = size_t(f.width) * f.height;
  if (n == 0) return 0;
  std::vector<uint8_t> row;
  const RowSource rows = frame_rows(f, exposure_stops, row);
  size_t sat = 0;
  for (int y = 0; y < f.height; ++y) sat += saturated(rows(y), f.width);
  return double(sat) / double(n);
}

PreviewFormat preview_format(const std::string& path) {
  const auto dot = path.find_last_of('.');
  const auto slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return PreviewFormat::kUnknown;
  std::string ext = path.substr(dot + 1);
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  if (ext == "png") return PreviewFormat::kPng;
  if (ext == "jpg" || ext == "jpeg") return PreviewFormat::kJpeg;
  return PreviewFormat::kUnknown;
}

namespace {

void write_preview_rows(const std::string& path, int width, int height, const RowSource& rows) {
  switch (preview_format(path)) {
    case PreviewFormat::kPng: return write_png_rows(path, width, height, rows);
    case PreviewFormat::kJpeg: return write_jpeg_rows(path, width, height, rows);
    case PreviewFormat::kUnknown: break;
  }
  throw InputError(path + ": unknown preview format; expected a name ending in .png, .jpg or .jpeg");
}

}  // namespace

void write_preview(const std::string& path, const Frame& f, double exposure_stops) {
  std::vector<uint8_t> row;
  write_preview_rows(path, f.width, f.height, frame_rows(f, exposure_stops, row));
}

void write_png_preview(const std::string& path, const Frame& f, double exposure_stops) {
  std::vector<uint8_t> row;
  write_png_rows(path, f.width, f.height, frame_rows(f, exposure_stops, row));
}

double write_preview_of_exr(const std::string& path, const std::string& exr_path, double exposure_stops) {
  try {
    Imf::InputFile file(exr_path.c_str());
    const Imath::Box2i dw = file.header().dataWindow();
    const int width = dw.max.x - dw.min.x + 1, height = dw.max.y - dw.min.y + 1;
    // R, G, B (A unread) of kRows rows at a time as rgba: OpenEXR's pool decodes a band's
    // blocks in parallel.
    constexpr int kRows = 16;
    std::vector<float> rgba(size_t(width) * kRows * 4, 0.f);
    std::vector<uint8_t> row(size_t(width) * 3, 0);
    const double gain = std::exp2(exposure_stops);
    size_t sat = 0;
    int band = -1;  // the band held
    write_preview_rows(path, width, height, [&](int y) {
      if (y / kRows != band) {
        band = y / kRows;
        const int y0 = dw.min.y + band * kRows, y1 = std::min(dw.max.y, y0 + kRows - 1);
        // OpenEXR addresses pixel (x, y) of the data window at base + x·xStride + y·yStride.
        const ptrdiff_t origin = (ptrdiff_t(dw.min.x) + ptrdiff_t(y0) * width) * 4;
        Imf::FrameBuffer fb;
        const char* names[] = {"R", "G", "B"};
        for (int c = 0; c < 3; ++c)
          fb.insert(names[c], Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(rgba.data() + c - origin),
                                         4 * sizeof(float), 4 * sizeof(float) * size_t(width)));
        file.setFrameBuffer(fb);
        file.readPixels(y0, y1);
      }
      encode_row(rgba.data() + size_t(y % kRows) * size_t(width) * 4, width, gain, row.data());
      sat += saturated(row.data(), width);
      return row.data();
    });
    return width > 0 && height > 0 ? double(sat) / (double(width) * double(height)) : 0.0;
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw RuntimeFailure(path + ": cannot read back " + exr_path + " for the preview (" + e.what() + ")");
  }
}

ExrOutStream::ExrOutStream(std::ostream& os, const std::string& name) : Imf::OStream(name.c_str()), os_(os) {}

void ExrOutStream::write(const char c[], int n) {
  os_.write(c, n);
  if (!os_) throw std::runtime_error("write failed");
}

uint64_t ExrOutStream::tellp() { return uint64_t(os_.tellp()); }

void ExrOutStream::seekp(uint64_t pos) {
  os_.seekp(std::streamoff(pos));
  if (!os_) throw std::runtime_error("seek failed");
}

namespace {

// OpenEXR's global pool, sized to TBB's thread limit (0: compress on the calling thread).
// Its workers do not survive a fork(): a child would wait on them forever in its first
// write (the writer's file-size-limit test forks). So before any fork() the pool is
// emptied, its workers joined; the parent's next write starts them again.
int exr_threads() {
  static std::once_flag once;
  std::call_once(once, [] {
    pthread_atfork([] { if (Imf::globalThreadCount() != 0) Imf::setGlobalThreadCount(0); }, nullptr, nullptr);
  });
  const int limit = int(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  const int want = limit > 1 ? std::min(limit, 8) : 0;
  if (Imf::globalThreadCount() != want) Imf::setGlobalThreadCount(want);
  return want;
}

}  // namespace

namespace {

// The header of a frame's EXR: display window the full frame, data window the rendered
// region (a tile of a farm render), the twelve float channels, ZIPS at zlib level 1.
Imf::Header exr_header(const Frame& f, const std::map<std::string, std::string>& attributes,
                       const std::map<std::string, std::array<double, 16>>& matrices, double pixel_aspect) {
  const Imath::Box2i display(Imath::V2i(0, 0), Imath::V2i(f.display_width() - 1, f.display_height() - 1));
  const Imath::Box2i data(Imath::V2i(f.x0, f.y0), Imath::V2i(f.x0 + f.width - 1, f.y0 + f.height - 1));
  Imf::Header header(display, data, float(pixel_aspect));
  // Zip, one scanline per block: the pool's threads stay busy to the end (the preview's
  // write 0.066 -> 0.044 s on 2 threads against 16-line blocks, files 2.6 % larger).
  header.compression() = Imf::ZIPS_COMPRESSION;
  // zlib's fastest level: the write ~30 % shorter than at OpenEXR's default level 4, for
  // files ~2 % larger (the default scene's preview); the pixels are the same either way.
  header.zipCompressionLevel() = 1;
  for (const auto& [k, v] : attributes) header.insert(k, Imf::StringAttribute(v));
  for (const auto& [k, m] : matrices) {
    Imath::M44f x;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) x[i][j] = float(m[size_t(i * 4 + j)]);
    header.insert(k, Imf::M44fAttribute(x));
  }
  for (const char* name : {"R", "G", "B", "A", "Io.R", "Io.G", "Io.B", "Is.R", "Is.G", "Is.B", "depth.Z", "steps.Y"})
    header.channels().insert(name, Imf::Channel(Imf::FLOAT));
  return header;
}

// The frame buffer over f's layers: pixel (x, y) of the frame, for the rows f holds (from
// f.y0: a whole region, or one band of it).
Imf::FrameBuffer exr_frame_buffer(const Frame& f) {
  const Plane planes[] = {
      {"R", f.rgba.data() + 0, 4},  {"G", f.rgba.data() + 1, 4},  {"B", f.rgba.data() + 2, 4},
      {"A", f.rgba.data() + 3, 4},  {"Io.R", f.io.data() + 0, 3}, {"Io.G", f.io.data() + 1, 3},
      {"Io.B", f.io.data() + 2, 3}, {"Is.R", f.is.data() + 0, 3}, {"Is.G", f.is.data() + 1, 3},
      {"Is.B", f.is.data() + 2, 3}, {"depth.Z", f.depth.data(), 1}, {"steps.Y", f.steps.data(), 1},
  };
  // OpenEXR addresses pixel (x, y) of the data window at base + x·xStride + y·yStride.
  const ptrdiff_t origin = ptrdiff_t(f.x0) + ptrdiff_t(f.y0) * f.width;
  Imf::FrameBuffer fb;
  for (const Plane& p : planes) {
    const float* base = p.base - origin * ptrdiff_t(p.stride);
    fb.insert(p.name, Imf::Slice(Imf::FLOAT, (char*)base, sizeof(float) * p.stride,
                                 sizeof(float) * p.stride * size_t(f.width)));
  }
  return fb;
}

void check_pixel_aspect(const std::string& path, double pixel_aspect) {
  if (!(pixel_aspect > 0 && std::isfinite(pixel_aspect)))
    throw InputError(path + ": pixel aspect " + std::to_string(pixel_aspect) + ": expected a positive finite number");
}

}  // namespace

void write_exr(const std::string& path, const Frame& f, const std::map<std::string, std::string>& attributes,
               const std::map<std::string, std::array<double, 16>>& matrices, double pixel_aspect) {
  check_pixel_aspect(path, pixel_aspect);
  AtomicOutput out(path);
  try {
    const Imf::Header header = exr_header(f, attributes, matrices, pixel_aspect);
    // The blocks are compressed independently: OpenEXR's pool compresses them on the cores
    // TBB may use (--threads) and writes them in order, so the bytes do not depend on the
    // thread count.
    ExrOutStream stream(out.stream(), path);
    {
      Imf::OutputFile file(stream, header, exr_threads());
      file.setFrameBuffer(exr_frame_buffer(f));
      file.writePixels(f.height);
    }  // the destructor writes the line offset table
  } catch (const std::exception& e) {
    out.throw_if_failed();
    throw RuntimeFailure(path + ": cannot write EXR (" + e.what() + ")");
  }
  out.commit();
}

struct ExrBandWriter::Impl {
  std::string path;
  Frame shape;  // the data and display windows (no pixels)
  double pixel_aspect = 1;
  int next_y = 0;
  AtomicOutput pixels;  // the temporary EXR, never committed: removed with the writer
  std::optional<ExrOutStream> stream;
  std::optional<Imf::OutputFile> file;
  explicit Impl(const std::string& p) : path(p), pixels(p) {}
};

ExrBandWriter::ExrBandWriter(const std::string& path, const Frame& shape, double pixel_aspect) {
  check_pixel_aspect(path, pixel_aspect);
  impl_ = std::make_unique<Impl>(path);
  Impl& m = *impl_;
  m.shape.width = shape.width;
  m.shape.height = shape.height;
  m.shape.x0 = shape.x0;
  m.shape.y0 = shape.y0;
  m.shape.full_width = shape.full_width;
  m.shape.full_height = shape.full_height;
  m.pixel_aspect = pixel_aspect;
  m.next_y = shape.y0;
  try {
    m.stream.emplace(m.pixels.stream(), path);
    m.file.emplace(*m.stream, exr_header(m.shape, {}, {}, pixel_aspect), exr_threads());
  } catch (const std::exception& e) {
    m.pixels.throw_if_failed();
    throw RuntimeFailure(path + ": cannot write EXR (" + e.what() + ")");
  }
}

ExrBandWriter::~ExrBandWriter() = default;

void ExrBandWriter::write(const Frame& band) {
  Impl& m = *impl_;
  if (!m.file || band.y0 != m.next_y || band.x0 != m.shape.x0 || band.width != m.shape.width ||
      band.y0 + band.height > m.shape.y0 + m.shape.height)
    throw RuntimeFailure(m.path + ": EXR band at row " + std::to_string(band.y0) + " out of order (expected row " +
                         std::to_string(m.next_y) + ")");
  try {
    m.file->setFrameBuffer(exr_frame_buffer(band));
    m.file->writePixels(band.height);
  } catch (const std::exception& e) {
    m.pixels.throw_if_failed();
    throw RuntimeFailure(m.path + ": cannot write EXR (" + e.what() + ")");
  }
  m.next_y += band.height;
}

void ExrBandWriter::finish(const std::map<std::string, std::string>& attributes,
                           const std::map<std::string, std::array<double, 16>>& matrices) {
  Impl& m = *impl_;
  if (m.next_y != m.shape.y0 + m.shape.height)
    throw RuntimeFailure(m.path + ": EXR finished at row " + std::to_string(m.next_y) + " of " +
                         std::to_string(m.shape.y0 + m.shape.height));
  AtomicOutput out(m.path);
  try {
    m.file.reset();  // writes the temporary's line offset table
    m.stream.reset();
    m.pixels.stream().flush();
    m.pixels.throw_if_failed();
    // The temporary's compressed blocks, copied as they are behind the full header.
    Imf::InputFile in(m.pixels.temp_path().c_str());
    ExrOutStream stream(out.stream(), m.path);
    Imf::OutputFile file(stream, exr_header(m.shape, attributes, matrices, m.pixel_aspect));
    file.copyPixels(in);
  } catch (const std::exception& e) {
    m.pixels.throw_if_failed();
    out.throw_if_failed();
    throw RuntimeFailure(m.path + ": cannot write EXR (" + e.what() + ")");
  }
  out.commit();
  impl_.reset();  // removes the temporary
}

ExrImage read_exr(const std::string& path, bool pixels) {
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
    img.pixel_aspect = double(file.header().pixelAspectRatio());
    Imf::FrameBuffer fb;
    // Every channel is read into a FLOAT slice: OpenEXR converts HALF (what vdb_render
    // writes) and UINT on the way in. Sub-sampled channels would need another layout.
    // Without `pixels`, every row is decoded into the same one-row buffers (y stride 0):
    // a damaged file still throws, and no more than a row is held.
    const size_t rows = pixels ? size_t(img.height) : 1;
    for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it) {
      if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
        throw InputError(path + ": channel \"" + std::string(it.name()) + "\" is sub-sampled, which is not supported");
      auto& v = img.channels[it.name()];
      v.assign(size_t(img.width) * rows, 0.f);
      // OpenEXR addresses pixel (x, y) of the data window at base + x·xStride + y·yStride.
      const ptrdiff_t origin =
          (ptrdiff_t(dw.min.x) + (pixels ? ptrdiff_t(dw.min.y) * img.width : 0)) * ptrdiff_t(sizeof(float));
      fb.insert(it.name(), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(v.data()) - origin, sizeof(float),
                                      pixels ? sizeof(float) * size_t(img.width) : 0));
    }
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    if (!pixels) img.channels.clear();
    for (auto it = file.header().begin(); it != file.header().end(); ++it) {
      if (const auto* s = dynamic_cast<const Imf::StringAttribute*>(&it.attribute())) img.attributes[it.name()] = s->value();
      if (const auto* m = dynamic_cast<const Imf::M44fAttribute*>(&it.attribute())) {
        auto& out = img.matrices[it.name()];
        for (int i = 0; i < 4; ++i)
          for (int j = 0; j < 4; ++j) out[size_t(i * 4 + j)] = m->value()[i][j];
      }
    }
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path + ": cannot read EXR (" + e.what() + ")");
  }
  return img;
}

}  // namespace shaft
