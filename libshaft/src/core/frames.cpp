#include "shaft/core/frames.h"

#include <cctype>
#include <set>

#include "shaft/core/error.h"

namespace shaft {
namespace {

// A non-negative decimal integer ≤ kMaxFrame, the whole of `s`.
bool parse_number(const std::string& s, int64_t& out) {
  if (s.empty() || s.size() > 10) return false;
  int64_t v = 0;
  for (char c : s) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
    v = v * 10 + (c - '0');
  }
  if (v > kMaxFrame) return false;
  out = v;
  return true;
}

std::string::size_type name_start(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? 0 : slash + 1;
}

}  // namespace

std::vector<int64_t> parse_frames(const std::string& spec, const std::string& option) {
  const std::string expected = "expected frames such as 12, 1-48, 1-10,20 or 1-48x2 (frames 0.." +
                               std::to_string(kMaxFrame) + ")";
  if (spec.empty()) throw InputError(option + ": empty; " + expected);
  std::vector<int64_t> out;
  std::set<int64_t> seen;
  size_t pos = 0;
  while (pos <= spec.size()) {
    const size_t comma = spec.find(',', pos);
    const std::string item = spec.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    const std::string where = option + " " + spec + ": item \"" + item + "\": ";
    int64_t a = 0, b = 0, step = 1;
    const size_t dash = item.find('-');
    if (dash == std::string::npos) {
      if (!parse_number(item, a)) throw InputError(where + expected);
      b = a;
    } else {
      std::string hi = item.substr(dash + 1);
      const size_t x = hi.find('x');
      if (x != std::string::npos) {
        if (!parse_number(hi.substr(x + 1), step) || step < 1) throw InputError(where + "the step after 'x' must be an integer >= 1");
        hi = hi.substr(0, x);
      }
      if (!parse_number(item.substr(0, dash), a) || !parse_number(hi, b)) throw InputError(where + expected);
      if (b < a) throw InputError(where + "the range ends before it starts (write " + std::to_string(b) + "-" + std::to_string(a) + ")");
    }
    if ((b - a) / step + 1 + int64_t(out.size()) > kMaxFrames)
      throw InputError(where + "more than " + std::to_string(kMaxFrames) + " frames in one list");
    for (int64_t f = a; f <= b; f += step) {
      if (!seen.insert(f).second) throw InputError(where + "frame " + std::to_string(f) + " is listed twice");
      out.push_back(f);
    }
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return out;
}

bool has_frame_pattern(const std::string& path) { return path.find('#', name_start(path)) != std::string::npos; }

std::string frame_path(const std::string& pattern, int64_t frame) {
  const auto start = name_start(pattern);
  const auto first = pattern.find('#', start);
  if (first == std::string::npos) return pattern;
  auto last = pattern.find_first_not_of('#', first);
  if (last == std::string::npos) last = pattern.size();
  if (pattern.find('#', last) != std::string::npos)
    throw InputError(pattern + ": more than one run of '#' in the file name (one run is the frame number)");
  std::string digits = std::to_string(frame);
  const size_t width = last - first;
  if (digits.size() < width) digits.insert(0, width - digits.size(), '0');
  return pattern.substr(0, first) + digits + pattern.substr(last);
}

void check_frame_pattern(const std::string& pattern, const std::vector<int64_t>& frames, const std::string& option) {
  if (frames.size() > 1 && !has_frame_pattern(pattern))
    throw InputError(option + " " + pattern + ": " + std::to_string(frames.size()) +
                     " frames need a run of '#' in the file name for the frame number (e.g. out.####.ext); "
                     "otherwise each frame would overwrite the last");
  if (has_frame_pattern(pattern)) (void)frame_path(pattern, frames.empty() ? 0 : frames.front());
}

std::vector<int64_t> job_frames(const std::string& spec, int64_t single, const std::string& pattern,
                                const std::string& option) {
  if (spec.empty()) {
    if (has_frame_pattern(pattern))
      throw InputError(option + " " + pattern + ": the name holds '#' (a frame pattern); give --frames");
    return {single};
  }
  const std::vector<int64_t> frames = parse_frames(spec, "--frames");
  check_frame_pattern(pattern, frames, option);
  return frames;
}

}  // namespace shaft
