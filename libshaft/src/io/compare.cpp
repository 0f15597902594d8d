#include "shaft/io/compare.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "shaft/core/error.h"

namespace shaft {
namespace {

std::string size_of(const ExrImage& img) { return std::to_string(img.width) + "x" + std::to_string(img.height); }

/// The planes of `names` in `img`, or an InputError that lists what the image has.
std::vector<const std::vector<float>*> planes_of(const ExrImage& img, const std::vector<std::string>& names,
                                                 const std::string& label) {
  std::vector<const std::vector<float>*> planes;
  for (const std::string& name : names) {
    const auto it = img.channels.find(name);
    if (it == img.channels.end()) {
      std::string have;
      for (const auto& [k, v] : img.channels) have += (have.empty() ? "" : ",") + k;
      throw InputError(label + ": no channel \"" + name + "\" (channels: " + (have.empty() ? "none" : have) + ")");
    }
    planes.push_back(&it->second);
  }
  return planes;
}

/// Luminance of the reference as compare.h defines it.
double luminance(const std::vector<const std::vector<float>*>& ref, size_t i) {
  if (ref.size() == 3) return 0.2126 * (*ref[0])[i] + 0.7152 * (*ref[1])[i] + 0.0722 * (*ref[2])[i];
  double s = 0;
  for (const auto* p : ref) s += (*p)[i];
  return s / double(ref.size());
}

/// Nearest-rank 99.9th percentile (the ceil(0.999 n)-th smallest); 0 for no values.
double percentile_999(std::vector<double> values) {
  if (values.empty()) return 0;
  const size_t rank = std::max<size_t>(1, size_t(std::ceil(0.999 * double(values.size()))));
  std::nth_element(values.begin(), values.begin() + (rank - 1), values.end());
  return values[rank - 1];
}

}  // namespace

std::vector<std::string> parse_channel_list(const std::string& text) {
  std::vector<std::string> names;
  std::stringstream ss(text);
  std::string name;
  while (std::getline(ss, name, ',')) {
    if (name.empty()) throw InputError("--channels " + text + ": empty channel name (expected e.g. R,G,B)");
    names.push_back(name);
  }
  if (names.empty() || text.back() == ',')
    throw InputError("--channels " + text + ": expected a comma-separated list such as R,G,B");
  return names;
}

CompareResult compare_images(const ExrImage& test, const ExrImage& reference, const CompareOptions& options,
                             const std::string& test_name, const std::string& reference_name) {
  if (options.channels.empty()) throw InputError("compare: no channels to compare");
  if (!(options.lit_fraction >= 0 && options.lit_fraction < 1))
    throw InputError("lit fraction " + std::to_string(options.lit_fraction) + ": expected 0 <= f < 1");
  if (test.width != reference.width || test.height != reference.height)
    throw InputError(test_name + " is " + size_of(test) + " but " + reference_name + " is " + size_of(reference) +
                     ": images of different sizes cannot be compared");
  const auto a = planes_of(test, options.channels, test_name);
  const auto r = planes_of(reference, options.channels, reference_name);
  const size_t n = size_t(test.width) * size_t(test.height);

  CompareResult res;
  res.pixels = n;
  std::vector<char> finite(n, 1);
  std::vector<double> lum;  // P depends on the reference alone, not on the test's NaNs
  lum.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    bool ref_finite = true, test_finite = true;
    for (size_t c = 0; c < a.size(); ++c) {
      ref_finite = ref_finite && std::isfinite((*r[c])[i]);
      test_finite = test_finite && std::isfinite((*a[c])[i]);
    }
    finite[i] = ref_finite && test_finite;
    res.nonfinite += !finite[i];
    if (ref_finite) lum.push_back(luminance(r, i));
  }
  res.reference_p999 = percentile_999(lum);
  const double threshold = options.lit_fraction * res.reference_p999;

  double sum_sq_err = 0, sum_sq_ref = 0, sum_a = 0, sum_r = 0, max_abs = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!finite[i] || !(luminance(r, i) > threshold)) continue;
    ++res.lit_pixels;
    for (size_t c = 0; c < a.size(); ++c) {
      const double av = (*a[c])[i], rv = (*r[c])[i], d = av - rv;
      sum_sq_err += d * d;
      sum_sq_ref += rv * rv;
      sum_a += av;
      sum_r += rv;
      max_abs = std::max(max_abs, std::abs(d));
    }
  }
  if (res.lit_pixels == 0 || !(res.reference_p999 > 0) || sum_sq_ref == 0)
    throw InputError(reference_name + ": the reference has no lit pixel (99.9th-percentile luminance " +
                     std::to_string(res.reference_p999) + "): relative errors are undefined");
  res.rel_rmse = std::sqrt(sum_sq_err / sum_sq_ref);
  res.rel_bias = sum_r != 0 ? (sum_a - sum_r) / sum_r : 0;
  res.max_err = max_abs / res.reference_p999;
  return res;
}

CompareResult compare_exr(const std::string& test_path, const std::string& reference_path,
                          const CompareOptions& options) {
  const ExrImage test = read_exr(test_path);
  const ExrImage reference = read_exr(reference_path);
  return compare_images(test, reference, options, test_path, reference_path);
}

}  // namespace shaft
