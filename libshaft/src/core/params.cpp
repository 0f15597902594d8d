#include "shaft/core/params.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include "shaft/core/error.h"

namespace shaft {
namespace {

std::string short_value(const Json& v) {
  // Replace, not throw, on invalid UTF-8: a message must never fail to print.
  std::string s = v.dump(-1, ' ', false, Json::error_handler_t::replace);
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return s;
}

// `s` itself when it is valid UTF-8, else with the invalid bytes replaced (a message must
// never fail to print).
std::string printable(const std::string& s) {
  try {
    (void)Json(s).dump();
    return s;
  } catch (const Json::exception&) {
    const std::string q = Json(s).dump(-1, ' ', false, Json::error_handler_t::replace);
    return q.substr(1, q.size() - 2);
  }
}

std::string format_number(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

// Line and column (1-based) of a byte offset in `text`.
std::pair<size_t, size_t> line_column(const std::string& text, size_t offset) {
  size_t line = 1, col = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  return {line, col};
}

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t sub = prev[j - 1] + (std::tolower(a[i - 1]) == std::tolower(b[j - 1]) ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

}  // namespace

void check_json_depth(const std::string& text, const std::string& name) {
  // Brackets inside strings and comments (the parser accepts // and /* */) do not count.
  // On malformed text the count may be off; the parser reports such text anyway.
  int depth = 0;
  const size_t n = text.size();
  for (size_t i = 0; i < n; ++i) {
    const char c = text[i];
    if (c == '"') {
      for (++i; i < n && text[i] != '"'; ++i)
        if (text[i] == '\\') ++i;
    } else if (c == '/' && i + 1 < n && text[i + 1] == '/') {
      while (i < n && text[i] != '\n') ++i;
    } else if (c == '/' && i + 1 < n && text[i + 1] == '*') {
      const size_t end = text.find("*/", i + 2);
      i = end == std::string::npos ? n : end + 1;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) {
        const auto [line, col] = line_column(text, i);
        throw InputError(name + ":" + std::to_string(line) + ":" + std::to_string(col) +
                         ": JSON nesting deeper than " + std::to_string(kMaxJsonDepth) +
                         " levels; parameter files nest a few levels");
      }
    } else if (c == ']' || c == '}') {
      if (depth > 0) --depth;
    }
  }
}

Json parse_json_text(const std::string& text, const std::string& name) {
  check_json_depth(text, name);
  try {
    return Json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const Json::parse_error& e) {
    // e.byte is the 1-based offset of the character that broke the parse.
    const size_t offset = e.byte > 0 ? e.byte - 1 : 0;
    const auto [line, col] = line_column(text, offset);
    std::string what = e.what();
    // nlohmann's message: "[json.exception.parse_error.101] parse error at line L, column C: ..."
    const auto colon = what.find(": ", what.find("parse error"));
    const std::string reason = colon == std::string::npos ? what : what.substr(colon + 2);
    throw InputError(name + ":" + std::to_string(line) + ":" + std::to_string(col) +
                     ": JSON syntax error: " + reason);
  } catch (const Json::exception& e) {
    // Not a syntax error but a value JSON cannot hold (e.g. "number overflow parsing
    // '1e999'"): locate the quoted token in the text for the line and column.
    std::string what = e.what();
    const auto open = what.find('\'');
    const auto close = open == std::string::npos ? open : what.find('\'', open + 1);
    size_t offset = 0;
    if (close != std::string::npos) {
      const auto at = text.find(what.substr(open + 1, close - open - 1));
      if (at != std::string::npos) offset = at;
    }
    const auto [line, col] = line_column(text, offset);
    const auto bracket = what.find("] ");
    throw InputError(name + ":" + std::to_string(line) + ":" + std::to_string(col) + ": JSON error: " +
                     (bracket == std::string::npos ? what : what.substr(bracket + 2)));
  }
}

Json read_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open file for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError(path + ": read error");
  const std::string text = ss.str();
  if (text.size() > (64u << 20)) throw InputError(path + ": file is larger than 64 MiB; not a parameter file");
  return parse_json_text(text, path);
}

namespace {

// Splits an override key into components: '.' separates them and "[N]" is one more
// component, so "lights[0].x" and "lights.0.x" both give {"lights", "0", "x"}.
std::vector<std::string> split_key(const std::string& key, const std::string& assignment) {
  std::vector<std::string> names;
  std::string cur;
  for (size_t i = 0; i < key.size(); ++i) {
    const char c = key[i];
    if (c == '.') {
      names.push_back(cur);
      cur.clear();
    } else if (c == '[') {
      const auto close = key.find(']', i);
      if (close == std::string::npos) throw InputError("--set " + assignment + ": unmatched '[' in the key");
      if (!cur.empty() || names.empty() || i == 0) names.push_back(cur);
      cur.clear();
      names.push_back(key.substr(i + 1, close - i - 1));
      i = close;
      if (i + 1 < key.size() && key[i + 1] == '.') ++i;  // "a[0].b": the '.' after ']' is no extra empty part
      else if (i + 1 < key.size() && key[i + 1] != '[')
        throw InputError("--set " + assignment + ": expected '.' or '[' after ']' in the key");
      if (i + 1 == key.size()) return names;
    } else {
      cur += c;
    }
  }
  names.push_back(cur);
  return names;
}

bool all_digits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

// Text that the user most likely meant as a number, an array or an object, but that is
// not valid JSON: refusing it beats reading it as a string and failing later.
bool looks_like_malformed_json(const std::string& t) {
  if (t.empty()) return false;
  const char c0 = t[0];
  if (c0 == '[' || c0 == '{' || c0 == '"') return true;
  // Numbers: ".02", "-.5", "+1", "1.", "01", "1,5", "1e", "0x10".
  const bool numeric_start = std::isdigit(static_cast<unsigned char>(c0)) || c0 == '.' || c0 == '+' || c0 == '-';
  return numeric_start && t.find_first_not_of("0123456789.+-eExX,abcdefABCDEF_") == std::string::npos;
}

}  // namespace

std::string override_key_path(const std::string& assignment) {
  const auto eq = assignment.find('=');
  const std::string key = assignment.substr(0, eq);
  std::vector<std::string> names;
  try {
    names = split_key(key, assignment);
  } catch (const InputError&) {
    return key;
  }
  std::string out;
  for (const auto& n : names) {
    if (all_digits(n) && !out.empty()) out += "[" + n + "]";
    else out += (out.empty() ? "" : ".") + n;
  }
  return out;
}

bool override_value_is_bare(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos) return false;
  try {
    return Json::parse(assignment.substr(eq + 1)).is_discarded();
  } catch (const Json::exception&) {
    return true;
  }
}

void apply_override(Json& doc, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError("--set " + assignment + ": expected key=value (e.g. density.mu=2)");
  const std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  check_json_depth(text, "--set " + key);
  Json value;
  try {
    value = Json::parse(text);
  } catch (const Json::out_of_range&) {  // 1e999: valid syntax, beyond a double
    throw InputError("--set " + printable(assignment) + ": the number is too large (beyond ±1.8e308)");
  } catch (const Json::exception&) {  // parse_error
    if (looks_like_malformed_json(text))
      throw InputError("--set " + printable(assignment) + ": the value is not valid JSON; write numbers as 0.02 (not .02 or 1,5), strings in "
                       "quotes or as a bare word (\"table\" or table), arrays as [1, 2, 3]");
    value = text;  // a bare word: a string
  }
  // Strings from the command line skip the JSON parser's UTF-8 check; the resolved scene
  // must dump (it goes into the output's header).
  try {
    (void)value.dump();
  } catch (const Json::exception&) {
    throw InputError("--set " + Json(key).dump(-1, ' ', false, Json::error_handler_t::replace) +
                     ": the value is not valid UTF-8");
  }
  if (!doc.is_object()) doc = Json::object();
  Json* node = &doc;
  std::string walked;
  const std::vector<std::string> names = split_key(key, assignment);
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string& name = names[i];
    if (name.empty()) throw InputError("--set " + assignment + ": empty key component");
    const bool last = i + 1 == names.size();
    if (node->is_array()) {
      walked += "[" + name + "]";
      char* end = nullptr;
      const long index = std::strtol(name.c_str(), &end, 10);
      if (!all_digits(name) || *end != '\0' || index < 0 || size_t(index) >= node->size())
        throw InputError("--set " + assignment + ": " + walked + ": expected an index below " +
                         std::to_string(node->size()));
      node = &(*node)[size_t(index)];
    } else {
      walked += (walked.empty() ? "" : ".") + name;
      if (node->is_null()) *node = Json::object();
      if (!node->is_object())
        throw InputError("--set " + assignment + ": " + walked + " is not an object");
      node = &(*node)[name];
    }
    if (last) *node = value;
  }
}

std::string nearest_word(const std::string& word, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_d = std::string::npos;
  for (const auto& c : candidates) {
    const size_t d = edit_distance(word, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  // Close enough to be a likely typo: at most a third of the word's letters (at least 2).
  const size_t limit = std::max<size_t>(2, word.size() / 3);
  return best_d <= limit ? best : std::string();
}

bool Range::contains(double v) const {
  if (std::isnan(v)) return false;
  if (lo_open ? !(v > lo) : !(v >= lo)) return false;
  if (hi_open ? !(v < hi) : !(v <= hi)) return false;
  return true;
}

std::string Range::describe() const {
  if (std::isinf(lo) && std::isinf(hi)) return "a finite number";
  return std::string("a number in ") + (lo_open || std::isinf(lo) ? "(" : "[") + format_number(lo) + ", " +
         format_number(hi) + (hi_open || std::isinf(hi) ? ")" : "]");
}

std::string format_param_docs(const ParamDocs& docs) {
  size_t w_path = 4, w_def = 7;
  for (const auto& d : docs) {
    w_path = std::max(w_path, d.path.size());
    w_def = std::max(w_def, std::min<size_t>(d.fallback.size(), 24));
  }
  std::ostringstream os;
  for (const auto& d : docs) {
    std::string path = d.path;
    path.resize(w_path, ' ');
    std::string def = d.fallback.empty() ? "(required)" : d.fallback;
    if (def.size() < w_def) def.resize(w_def, ' ');
    os << "  " << path << "  " << def << "  " << d.doc;
    if (!d.unit.empty()) os << " [" << d.unit << "]";
    os << "\n";
  }
  return os.str();
}

ParamReader::ParamReader(const Json& object, std::string file, std::string path, ParamDocs* docs,
                         Json* resolved)
    : object_(object), file_(std::move(file)), path_(std::move(path)), docs_(docs), resolved_(resolved) {
  if (resolved_ && !resolved_->is_object()) *resolved_ = Json::object();
  if (!object_.is_null() && !object_.is_object()) {
    const std::string where = file_ + ": " + (path_.empty() ? std::string("top level") : path_);
    throw InputError(where + ": expected an object, found " + short_value(object_));
  }
}

namespace {

// True when `a` is `b` or a key path inside it ("lights[0].x" is inside "lights[0]").
bool path_within(const std::string& a, const std::string& b) {
  return a.size() >= b.size() && a.compare(0, b.size(), b) == 0 &&
         (a.size() == b.size() || a[b.size()] == '.' || a[b.size()] == '[');
}

}  // namespace

void ParamReader::attribute_overrides(const std::vector<std::string>& assignments) {
  overrides_ = std::make_shared<const std::vector<std::string>>(assignments);
}

// The last --set that set `full` (or an object around it, or a key inside it), or null.
static const std::string* override_for(const std::shared_ptr<const std::vector<std::string>>& overrides,
                                       const std::string& full) {
  if (!overrides) return nullptr;
  for (auto it = overrides->rbegin(); it != overrides->rend(); ++it) {
    const std::string p = override_key_path(*it);
    if (path_within(full, p) || path_within(p, full)) return &*it;
  }
  return nullptr;
}

std::string ParamReader::where(const std::string& key) const {
  const std::string full = path_.empty() ? key : path_ + "." + key;
  if (const std::string* o = override_for(overrides_, full)) return "--set " + printable(*o) + ": " + full;
  return file_ + ": " + full;
}

void ParamReader::fail(const std::string& key, const std::string& expected) const {
  const auto it = object_.is_object() ? object_.find(key) : object_.end();
  const std::string found = (object_.is_object() && it != object_.end()) ? short_value(*it) : "nothing";
  std::string hint;
  const std::string full = path_.empty() ? key : path_ + "." + key;
  if (const std::string* o = override_for(overrides_, full)) {
    const bool wants_string = expected.rfind("one of", 0) == 0 || expected.rfind("a string", 0) == 0 ||
                              expected.rfind("a non-empty string", 0) == 0;
    if (override_value_is_bare(*o) && !wants_string)
      hint = " (the value is not valid JSON, so it was read as a string; write numbers as 0.02, "
             "arrays as [1, 2, 3], true/false unquoted)";
  }
  throw InputError(where(key) + ": expected " + expected + ", found " + found + hint);
}

const Json* ParamReader::find(const std::string& key) {
  if (std::find(known_.begin(), known_.end(), key) == known_.end()) known_.push_back(key);
  if (!object_.is_object()) return nullptr;
  const auto it = object_.find(key);
  return it == object_.end() ? nullptr : &*it;
}

void ParamReader::document(const std::string& key, const char* type, const std::string& fallback,
                           const char* unit, const char* doc) {
  if (!docs_) return;
  // Array elements share one entry: "drivers[2].type" is documented as "drivers[].type".
  std::string full;
  const std::string raw = path_.empty() ? key : path_ + "." + key;
  for (size_t i = 0; i < raw.size(); ++i) {
    full += raw[i];
    if (raw[i] == '[') {
      while (i + 1 < raw.size() && raw[i + 1] != ']') ++i;
    }
  }
  for (const auto& d : *docs_)
    if (d.path == full) return;
  docs_->push_back({full, type, fallback, unit ? unit : "", doc ? doc : ""});
}

bool ParamReader::has(const std::string& key) const { return object_.is_object() && object_.contains(key); }

void ParamReader::declare(const std::string& key) {
  if (std::find(known_.begin(), known_.end(), key) == known_.end()) known_.push_back(key);
}

double ParamReader::number(const std::string& key, double fallback, const char* unit, const char* doc,
                           Range range) {
  document(key, "number", format_number(fallback), unit, doc);
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  if (!v->is_number()) fail(key, range.describe() + (unit && *unit ? std::string(" (") + unit + ")" : ""));
  const double x = v->get<double>();
  if (!std::isfinite(x) || !range.contains(x))
    fail(key, range.describe() + (unit && *unit ? std::string(" (") + unit + ")" : ""));
  return record(key, x);
}

double ParamReader::required_number(const std::string& key, const char* unit, const char* doc, Range range) {
  document(key, "number", "", unit, doc);
  if (!has(key)) {
    find(key);
    fail(key, range.describe() + " (required)");
  }
  return number(key, 0.0, unit, doc, range);
}

int64_t ParamReader::integer(const std::string& key, int64_t fallback, const char* unit, const char* doc,
                             int64_t lo, int64_t hi) {
  document(key, "integer", std::to_string(fallback), unit, doc);
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  const std::string expected =
      "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  int64_t x = 0;
  if (v->is_number_integer()) {
    if (v->is_number_unsigned() && v->get<uint64_t>() > uint64_t(std::numeric_limits<int64_t>::max()))
      fail(key, expected);
    x = v->get<int64_t>();
  } else if (v->is_number_float()) {
    const double d = v->get<double>();
    if (!std::isfinite(d) || d != std::floor(d) || std::fabs(d) > 9e15) fail(key, expected);
    x = int64_t(d);
  } else {
    fail(key, expected);
  }
  if (x < lo || x > hi) fail(key, expected);
  return record(key, x);
}

bool ParamReader::boolean(const std::string& key, bool fallback, const char* doc) {
  document(key, "bool", fallback ? "true" : "false", "", doc);
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  if (!v->is_boolean()) fail(key, "true or false");
  return record(key, v->get<bool>());
}

std::string ParamReader::string(const std::string& key, const std::string& fallback, const char* doc) {
  document(key, "string", Json(fallback).dump(), "", doc);
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  if (!v->is_string()) fail(key, "a string");
  return record(key, v->get<std::string>());
}

std::string ParamReader::required_string(const std::string& key, const char* doc) {
  document(key, "string", "", "", doc);
  const Json* v = find(key);
  if (!v || !v->is_string() || v->get<std::string>().empty()) fail(key, "a non-empty string (required)");
  return record(key, v->get<std::string>());
}

std::string ParamReader::choice(const std::string& key, const std::string& fallback,
                                const std::vector<std::string>& allowed, const char* doc) {
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
  document(key, "choice", Json(fallback).dump(), "", (std::string(doc) + ": " + list).c_str());
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  if (!v->is_string()) fail(key, "one of " + list);
  const std::string s = v->get<std::string>();
  if (std::find(allowed.begin(), allowed.end(), s) != allowed.end()) return record(key, s);
  // By meaning first (a "cube" is a box, not a "cone"), then by spelling.
  static const std::vector<std::pair<const char*, const char*>> kSynonyms{
      {"cube", "box"},          {"cuboid", "box"},         {"aabb", "box"},        {"ball", "sphere"},
      {"globe", "sphere"},      {"sun", "directional"},    {"distant", "directional"}, {"parallel", "directional"},
      {"omni", "point"},        {"bulb", "point"},         {"spotlight", "spot"},  {"cone", "spot"},
      {"sky", "ambient"},       {"environment", "ambient"}, {"dome", "ambient"},   {"plane", "quad"},
      {"rectangle", "quad"},    {"mesh", "obj"},           {"linear", "trilinear"}, {"point", "nearest"},
      {"random", "uniform"},    {"sphere", "uniform"},     {"noise", "gabor"},     {"perlin", "gabor"},
      {"paper", "shaft"},       {"pbr", "physical"},       {"reference", "physical"}};
  std::string lower = s;
  for (char& c : lower) c = char(std::tolower(static_cast<unsigned char>(c)));
  std::string near;
  for (const auto& [word, meaning] : kSynonyms)
    if (lower == word && std::find(allowed.begin(), allowed.end(), meaning) != allowed.end()) {
      near = meaning;
      break;
    }
  if (near.empty()) near = nearest_word(s, allowed);
  fail(key, "one of " + list + (near.empty() ? "" : " (did you mean \"" + near + "\"?)"));
}

std::array<double, 3> ParamReader::vec3(const std::string& key, const std::array<double, 3>& fallback,
                                        const char* unit, const char* doc, Range range) {
  document(key, "vec3",
           "[" + format_number(fallback[0]) + ", " + format_number(fallback[1]) + ", " +
               format_number(fallback[2]) + "]",
           unit, doc);
  const Json* v = find(key);
  if (!v) return record(key, fallback);
  const std::string expected = "an array of 3 numbers, each " + range.describe();
  if (!v->is_array() || v->size() != 3) fail(key, expected);
  std::array<double, 3> out{};
  for (size_t i = 0; i < 3; ++i) {
    const Json& e = (*v)[i];
    if (!e.is_number()) fail(key, expected);
    out[i] = e.get<double>();
    if (!std::isfinite(out[i]) || !range.contains(out[i])) fail(key, expected);
  }
  return record(key, out);
}

ParamReader ParamReader::object(const std::string& key, const char* doc) {
  document(key, "object", "{}", "", doc);  // missing: an empty object, whose members have defaults
  const Json* v = find(key);
  const std::string child = path_.empty() ? key : path_ + "." + key;
  if (v && !v->is_object()) fail(key, "an object");
  Json* sub = nullptr;
  if (resolved_) {
    sub = &(*resolved_)[key];
    *sub = Json::object();
  }
  ParamReader out(v ? *v : Json::object(), file_, child, docs_, sub);
  out.overrides_ = overrides_;
  return out;
}

std::vector<ParamReader> ParamReader::object_array(const std::string& key, const char* doc) {
  document(key, "array", "[]", "", doc);
  const Json* v = find(key);
  std::vector<ParamReader> out;
  if (!v) return out;
  if (!v->is_array()) fail(key, "an array of objects");
  const std::string child = path_.empty() ? key : path_ + "." + key;
  Json* arr = nullptr;
  if (resolved_) {
    arr = &(*resolved_)[key];
    *arr = Json::array();
    for (size_t i = 0; i < v->size(); ++i) arr->push_back(Json::object());
  }
  for (size_t i = 0; i < v->size(); ++i) {
    if (!(*v)[i].is_object()) fail(key, "an array of objects (element " + std::to_string(i) + " is not)");
    out.emplace_back((*v)[i], file_, child + "[" + std::to_string(i) + "]", docs_, arr ? &(*arr)[i] : nullptr);
    out.back().overrides_ = overrides_;
  }
  return out;
}

void ParamReader::finish() const {
  if (!object_.is_object()) return;
  for (const auto& item : object_.items()) {
    if (std::find(known_.begin(), known_.end(), item.key()) != known_.end()) continue;
    const std::string near = nearest_word(item.key(), known_);
    std::string allowed;
    for (const auto& k : known_) allowed += (allowed.empty() ? "" : ", ") + k;
    throw InputError(where(item.key()) + ": unknown key" +
                     (near.empty() ? "" : " (did you mean \"" + near + "\"?)") + "; valid keys here: " +
                     allowed);
  }
}

}  // namespace shaft
