// Strict reading of JSON parameter files (recipes, scenes).
//
// A ParamReader reads one JSON object. Every key is declared where it is read, with its
// default, unit and a one-line description; the same declarations generate the `--help`
// reference (pass a ParamDocs sink). Keys that were never asked for are errors that name
// the key and the nearest valid one (pbrt-v4's ReportUnused, but fatal).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace shaft {

using Json = nlohmann::json;

/// Deepest nesting of arrays and objects any parameter file may have. Our documents nest
/// a handful of levels; the limit keeps a file of a million `[` from exhausting the stack
/// in code that walks a parsed document recursively (nlohmann's dump() and copies recurse).
inline constexpr int kMaxJsonDepth = 64;

/// Throws InputError "NAME:LINE:COL: JSON nesting deeper than 64 levels" when `text` nests
/// arrays/objects deeper than kMaxJsonDepth. Called by every parser here before parsing;
/// a new JSON reader (keyframes, tile metadata) goes through parse_json_text or calls this.
void check_json_depth(const std::string& text, const std::string& name);

/// Reads and parses a JSON file. Syntax errors become InputError "FILE:LINE:COL: ...".
Json read_json_file(const std::string& path);

/// Parses JSON text; `name` stands for the file in messages.
Json parse_json_text(const std::string& text, const std::string& name);

/// Applies one `--set` override "a.b.c=value" to `doc`. The value is read as JSON when it
/// parses as JSON (numbers, true/false, arrays, quoted strings) and as a bare string
/// otherwise; text that looks like a malformed number, array or object (".02", "1,5",
/// "[1, 2") is refused with a hint on how to write it. Array elements are addressed by
/// index in either of the two forms messages and files use: "lights.0.intensity=5" or
/// "lights[0].intensity=5".
void apply_override(Json& doc, const std::string& assignment);

/// The key path of an override in the form messages print ("lights[0].intensity"): the
/// part before '=', with numeric components written as indices.
std::string override_key_path(const std::string& assignment);

/// True when the value of an override is not valid JSON (it is then read as a string).
bool override_value_is_bare(const std::string& assignment);

/// The nearest of `candidates` to `word` by edit distance, or "" when none is close.
std::string nearest_word(const std::string& word, const std::vector<std::string>& candidates);

/// An allowed numeric interval, for messages and checks.
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool hi_open = false;

  static Range any() { return {}; }
  static Range positive() { return {0.0, std::numeric_limits<double>::infinity(), true, false}; }
  static Range non_negative() { return {0.0, std::numeric_limits<double>::infinity(), false, false}; }
  static Range closed(double a, double b) { return {a, b, false, false}; }
  static Range open(double a, double b) { return {a, b, true, true}; }
  static Range left_open(double a, double b) { return {a, b, true, false}; }

  bool contains(double v) const;
  std::string describe() const;  // e.g. "a number in (0, inf)"
};

/// One documented parameter, as gathered while reading.
struct ParamDoc {
  std::string path;     // "density.mu"
  std::string type;     // "number", "integer", "bool", "string", "vec3", "choice", "object", "array"
  std::string fallback; // the default, as JSON text ("" when required)
  std::string unit;     // "world units", "voxels", "" when dimensionless
  std::string doc;      // one line
};
using ParamDocs = std::vector<ParamDoc>;

/// Prints the gathered docs as an aligned reference table.
std::string format_param_docs(const ParamDocs& docs);

class ParamReader {
 public:
  /// `file` names the source in messages; `path` is this object's key path ("" at the root).
  /// When `resolved` is given, every value read (defaults included) is written into it, so
  /// that the caller ends with the complete, resolved parameter set (for metadata/headers).
  ParamReader(const Json& object, std::string file, std::string path = "", ParamDocs* docs = nullptr,
              Json* resolved = nullptr);

  double number(const std::string& key, double fallback, const char* unit, const char* doc,
                Range range = Range::any());
  /// A required number (no default).
  double required_number(const std::string& key, const char* unit, const char* doc,
                         Range range = Range::any());
  int64_t integer(const std::string& key, int64_t fallback, const char* unit, const char* doc,
                  int64_t lo = std::numeric_limits<int32_t>::min(),
                  int64_t hi = std::numeric_limits<int32_t>::max());
  bool boolean(const std::string& key, bool fallback, const char* doc);
  std::string string(const std::string& key, const std::string& fallback, const char* doc);
  std::string required_string(const std::string& key, const char* doc);
  /// One of `allowed`; anything else is an error listing them.
  std::string choice(const std::string& key, const std::string& fallback,
                     const std::vector<std::string>& allowed, const char* doc);
  std::array<double, 3> vec3(const std::string& key, const std::array<double, 3>& fallback,
                             const char* unit, const char* doc, Range range = Range::any());
  /// A child object (missing: an empty object, so that its defaults apply).
  ParamReader object(const std::string& key, const char* doc);
  /// A child array of objects (missing: empty). Element i has path "key[i]".
  std::vector<ParamReader> object_array(const std::string& key, const char* doc);

  bool has(const std::string& key) const;
  /// Marks a key as known without reading it (e.g. "version" read elsewhere).
  void declare(const std::string& key);
  /// Throws InputError for the first key that was present but never declared.
  void finish() const;

  /// Messages about keys that one of these `--set` assignments set name the option
  /// ("--set render.step=0: render.step: ...") instead of the file. Inherited by children.
  void attribute_overrides(const std::vector<std::string>& assignments);

  const std::string& file() const { return file_; }
  /// The object being read (null when the key was missing).
  const Json& json() const { return object_; }
  const std::string& path() const { return path_; }
  /// "file: path.key" — the prefix of every message about `key`.
  std::string where(const std::string& key) const;
  /// Throws InputError "file: path.key: expected ..., found ...".
  [[noreturn]] void fail(const std::string& key, const std::string& expected) const;

 private:
  const Json* find(const std::string& key);
  void document(const std::string& key, const char* type, const std::string& fallback,
                const char* unit, const char* doc);
  template <typename T>
  T record(const std::string& key, T value) {
    if (resolved_) (*resolved_)[key] = value;
    return value;
  }

  Json object_;
  std::string file_;
  std::string path_;
  ParamDocs* docs_;
  Json* resolved_;
  std::vector<std::string> known_;
  std::shared_ptr<const std::vector<std::string>> overrides_;
};

}  // namespace shaft
