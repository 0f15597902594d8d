// shaft-diff: compares a test EXR with a reference EXR over the reference's lit region
// (the metrics of libshaft/include/shaft/io/compare.h) and prints one line or one JSON object.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "shaft/core/error.h"
#include "shaft/core/version.h"
#include "shaft/io/compare.h"
#include "shaft/io/image_io.h"
#include "tool_common.h"

namespace {

struct Options {
  std::string test, reference, channels = "R,G,B";
  double lit_fraction = 0.01;
  bool json = false, exact = false;
};

// --exact: every channel of both images bit for bit, with the same windows.
int exact_main(const Options& o) {
  const shaft::ExrImage a = shaft::read_exr(o.test), b = shaft::read_exr(o.reference);
  auto windows = [](const shaft::ExrImage& i) {
    return std::to_string(i.width) + "x" + std::to_string(i.height) + "+" + std::to_string(i.x0) + "+" +
           std::to_string(i.y0) + " of " + std::to_string(i.display_width) + "x" + std::to_string(i.display_height);
  };
  auto names = [](const shaft::ExrImage& i) {
    std::string s;
    for (const auto& [n, v] : i.channels) s += (s.empty() ? "" : ",") + n;
    return s;
  };
  if (windows(a) != windows(b) || names(a) != names(b)) {
    std::printf("differ: %s: %s [%s]; %s: %s [%s]\n", o.test.c_str(), windows(a).c_str(), names(a).c_str(),
                o.reference.c_str(), windows(b).c_str(), names(b).c_str());
    return 1;
  }
  uint64_t differing = 0;
  std::string first;
  for (const auto& [name, va] : a.channels) {
    const std::vector<float>& vb = b.channels.at(name);
    for (size_t i = 0; i < va.size(); ++i)
      if (std::memcmp(&va[i], &vb[i], sizeof(float)) != 0 && differing++ == 0)
        first = "channel " + name + " at pixel (" + std::to_string(a.x0 + int(i % size_t(a.width))) + ", " +
                std::to_string(a.y0 + int(i / size_t(a.width))) + "): " + std::to_string(va[i]) + " vs " +
                std::to_string(vb[i]);
  }
  if (differing > 0) {
    std::printf("differ: %llu channel values, first %s\n", (unsigned long long)differing, first.c_str());
    return 1;
  }
  std::printf("identical: %zu channels, %s\n", a.channels.size(), windows(a).c_str());
  return shaft::kExitOk;
}

/// The test render's own timing (`shaft:render_seconds`), or NaN when the header has none.
double render_seconds(const shaft::ExrImage& img) {
  const auto it = img.attributes.find("shaft:render_seconds");
  if (it == img.attributes.end()) return std::nan("");
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  return end != it->second.c_str() && std::isfinite(v) ? v : std::nan("");
}

int diff_main(const Options& o) {
  if (o.exact) return exact_main(o);
  shaft::CompareOptions co;
  co.channels = shaft::parse_channel_list(o.channels);
  co.lit_fraction = o.lit_fraction;
  const shaft::ExrImage test = shaft::read_exr(o.test);
  const shaft::ExrImage reference = shaft::read_exr(o.reference);
  const shaft::CompareResult r = shaft::compare_images(test, reference, co, o.test, o.reference);
  const double seconds = render_seconds(test);
  if (o.json) {
    nlohmann::json j{{"rel_rmse", r.rel_rmse},   {"rel_bias", r.rel_bias}, {"max_err", r.max_err},
                     {"lit_pixels", r.lit_pixels}, {"pixels", r.pixels},   {"nonfinite", r.nonfinite},
                     {"reference_p999", r.reference_p999}};
    if (std::isfinite(seconds)) j["test_seconds"] = seconds;
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("rel_rmse %.6g  rel_bias %+.6g  max_err %.6g  lit %llu/%llu pixels  nonfinite %llu%s\n", r.rel_rmse,
                r.rel_bias, r.max_err, (unsigned long long)r.lit_pixels, (unsigned long long)r.pixels,
                (unsigned long long)r.nonfinite,
                std::isfinite(seconds) ? ("  test " + std::to_string(seconds) + " s").c_str() : "");
  }
  return shaft::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return shaft::tool::run("shaft-diff", [&]() -> int {
    Options o;
    CLI::App app{"shaft-diff " + shaft::version() +
                 ": error of a test EXR against a reference EXR over the reference's lit region\n"
                 "(pixels brighter than lit-fraction x the reference's 99.9th-percentile luminance).\n"
                 "rel_rmse = sqrt(sum (a-r)^2 / sum r^2), rel_bias = (sum a - sum r) / sum r,\n"
                 "max_err = max |a-r| / 99.9th-percentile luminance.\n"
                 "Exit codes: 0 ok, 1 images differ (--exact), 2 bad input, 3 runtime failure."};
    app.add_option("test", o.test, "the EXR to judge")->required();
    app.add_option("reference", o.reference, "the reference EXR (same size)")->required();
    app.add_option("--channels", o.channels, "comma-separated channels to compare, e.g. Io.R,Io.G,Io.B")
        ->capture_default_str();
    app.add_option("--lit-fraction", o.lit_fraction,
                   "lit region: reference luminance > this x its 99.9th percentile (0 <= f < 1)")
        ->capture_default_str();
    app.add_flag("--json", o.json, "print one JSON object (rel_rmse, rel_bias, max_err, lit_pixels, pixels, "
                                   "nonfinite, reference_p999, test_seconds when the header has it)");
    app.add_flag("--exact", o.exact, "compare every channel bit for bit (same data and display windows); exit 1 if any differs");
    app.set_version_flag("--version", "shaft-diff " + shaft::version());
    if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-diff")) return *done;
    return diff_main(o);
  });
}
