// The Sun05 table cache: tables built once per machine and reused by every later process
// (docs/sun05.md, "Table cache").
//
// One file per table set, named by what it holds: `tables-<res>.bin` (F, H, ρ and G0) and
// `gn-<res>-<n>.bin` (one Gn table). A file is
//   header: magic "SHAFTS05", format version, the key (sources' hash, compiler, resolution,
//           exponent), payload size and a 64-bit checksum of the payload
//   payload: the arrays, raw (floats and doubles as built, so a loaded table is
//           bit-identical to a built one)
// A reader accepts a file only when magic, version, key, size and checksum all match, and
// (for the F/H tables) a few entries recomputed by quadrature equal the stored ones bit for
// bit; anything else is a miss, and the caller builds and stores anew. A writer writes a
// unique temporary name in the same directory and renames it into place, so concurrent
// processes (farm tasks starting together) only ever see complete files: at worst several
// build the same table and the last rename wins with an identical file.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>

#include "shaft/core/cache_file.h"
#include "sun05_table.h"

#ifndef SHAFT_SUN05_SOURCE_HASH
#define SHAFT_SUN05_SOURCE_HASH "unknown"
#endif

namespace shaft::sun05 {

using namespace detail;
namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'S', 'H', 'A', 'F', 'T', 'S', '0', '5'};
constexpr uint32_t kFormatVersion = 1;

// The key: everything a table's values depend on. The hash of the Sun05 sources (CMake
// computes it at configure time and re-configures when they change) retires every file of
// an older build; the compiler version guards against code generation that rounds
// differently.
std::string key_text(const TableResolution& r, const char* kind, double n) {
  std::ostringstream os;
  os.precision(17);
  os << kind << " src=" << SHAFT_SUN05_SOURCE_HASH << " cc=" << __VERSION__ << " res=" << r.airlight_u << ","
     << r.airlight_v << "," << r.surface_t << "," << r.surface_angle << " n=" << n;
  return os.str();
}

// 64-bit checksum (FNV-1a over 8-byte words, then a final avalanche).
uint64_t checksum(const char* s, size_t size) {
  uint64_t h = 1469598103934665603ull;
  size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    uint64_t w;
    std::memcpy(&w, s + i, 8);
    h = (h ^ w) * 1099511628211ull;
    h ^= h >> 29;
  }
  for (; i < size; ++i) h = (h ^ uint8_t(s[i])) * 1099511628211ull;
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  return h;
}
uint64_t checksum(const std::string& s) { return checksum(s.data(), s.size()); }

class Writer {
 public:
  template <class T>
  void pod(const T& v) {
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <class T>
  void vec(const std::vector<T>& v) {
    pod(uint64_t(v.size()));
    out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void grid(const Grid& g) {
    pod(g.nx);
    pod(g.ny);
    pod(g.x_max);
    pod(g.y_max);
    pod(g.inv_dx);
    pod(g.inv_dy);
    vec(g.v);
  }
  void surface(const SurfaceTable& s) {
    pod(s.n);
    pod(uint8_t(s.cos_axis));
    grid(s.e);
    vec(s.b);
    vec(s.k);
  }
  const std::string& data() const { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(std::string_view s) : s_(s) {}
  template <class T>
  bool pod(T& v) {
    if (s_.size() - pos_ < sizeof(T)) return false;
    std::memcpy(&v, s_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <class T>
  bool vec(std::vector<T>& v, uint64_t expected) {
    uint64_t n = 0;
    if (!pod(n) || n != expected || (s_.size() - pos_) / sizeof(T) < n) return false;
    v.resize(n);
    std::memcpy(v.data(), s_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
    return true;
  }
  bool grid(Grid& g, int nx, int ny) {
    if (!pod(g.nx) || !pod(g.ny) || g.nx != nx || g.ny != ny) return false;
    return pod(g.x_max) && pod(g.y_max) && pod(g.inv_dx) && pod(g.inv_dy) && vec(g.v, uint64_t(nx) * ny);
  }
  bool surface(SurfaceTable& s, double n, int nt, int na) {
    uint8_t c = 0;
    if (!pod(s.n) || !(s.n == n) || !pod(c) || c > 1) return false;
    s.cos_axis = c == 1;
    return grid(s.e, nt, na) && vec(s.b, uint64_t(na)) && vec(s.k, uint64_t(na));
  }
  bool at_end() const { return pos_ == s_.size(); }

 private:
  std::string_view s_;
  size_t pos_ = 0;
};

std::string res_tag(const TableResolution& r) {
  return std::to_string(r.airlight_u) + "x" + std::to_string(r.airlight_v) + "-" + std::to_string(r.surface_t) +
         "x" + std::to_string(r.surface_angle | 1);
}

// The exponent in a file name: exact (its 17 significant digits), no locale.
std::string n_tag(double n) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", n);
  return buf;
}

// The whole file in one read into a string of its size (no growing copies).
bool read_file(const fs::path& p, std::string& out) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);
  if (!in) return false;
  const std::streamoff size = in.tellg();
  if (size < 0 || !in.seekg(0)) return false;
  out.resize(size_t(size));
  if (!in.read(out.data(), size) || in.gcount() != size) return false;
  return in.peek() == std::char_traits<char>::eof();  // grown while read: not a table file
}

// Header + payload, validated: the file read into `s` and its payload, a view into it; or false.
bool read_payload(const fs::path& p, const std::string& key, std::string& s, std::string_view& payload,
                  std::string& why) {
  if (!read_file(p, s)) {
    why = "missing";
    return false;
  }
  const size_t fixed = sizeof kMagic + 4 + 8;
  uint32_t version = 0;
  uint64_t key_len = 0;
  if (s.size() < fixed || std::memcmp(s.data(), kMagic, sizeof kMagic) != 0) {
    why = "not a shaft table file";
    return false;
  }
  std::memcpy(&version, s.data() + 8, 4);
  std::memcpy(&key_len, s.data() + 12, 8);
  if (version != kFormatVersion) {
    why = "format version " + std::to_string(version) + ", expected " + std::to_string(kFormatVersion);
    return false;
  }
  if (key_len != key.size() || s.size() < fixed + key_len + 16 || s.compare(fixed, key_len, key) != 0) {
    why = "stale (built by other sources, compiler or resolution)";
    return false;
  }
  uint64_t size = 0, sum = 0;
  std::memcpy(&size, s.data() + fixed + key_len, 8);
  std::memcpy(&sum, s.data() + fixed + key_len + 8, 8);
  const size_t start = fixed + key_len + 16;
  if (s.size() - start != size) {
    why = "truncated or padded";
    return false;
  }
  payload = std::string_view(s).substr(start);
  if (checksum(payload.data(), payload.size()) != sum) {
    why = "checksum mismatch (corrupt)";
    return false;
  }
  return true;
}

// Header + payload, written through write_cache_file (synced before the rename). Failures
// (read-only or full disk, no directory) leave no file behind and are not errors: the
// caller has its tables in memory either way.
bool write_payload(const fs::path& p, const std::string& key, const std::string& payload) {
  std::string head(kMagic, sizeof kMagic);
  const uint32_t version = kFormatVersion;
  const uint64_t key_len = key.size(), size = payload.size(), sum = checksum(payload);
  head.append(reinterpret_cast<const char*>(&version), 4);
  head.append(reinterpret_cast<const char*>(&key_len), 8);
  head += key;
  head.append(reinterpret_cast<const char*>(&size), 8);
  head.append(reinterpret_cast<const char*>(&sum), 8);
  return write_cache_file(p.string(), {head, payload}, true);
}

// A few F, H and ρ entries recomputed by quadrature must equal the loaded ones bit for bit:
// a last guard against a file whose key matches but whose values do not (a build that
// rounds differently, a quadrature changed without the hash seeing it).
bool spot_check(const Tables& tb) {
  const int nu = tb.res.airlight_u, nv = tb.res.airlight_v;
  const int is[3] = {1, nu / 3, nu - 2}, js[3] = {1, nv / 2, nv - 1};
  for (int a = 0; a < 3; ++a) {
    const int i = is[a], j = js[a];
    if (!(table_F_entry(tb, i, j) == tb.F.v[size_t(i) * nv + j])) return false;
    if (!(table_H_entry(tb, i, j) == tb.H.v[size_t(i) * nv + j])) return false;
  }
  for (int k : {1, kRhoNodes / 2, kRhoNodes - 2})
    if (!(table_rho_entry(k) == tb.rho[size_t(k)])) return false;
  return true;
}

}  // namespace

std::string table_cache_dir() {
  const std::string root = cache_root();
  return root.empty() ? "" : (fs::path(root) / "sun05").string();
}

namespace {
// The build in a file name (8 hex digits of the key's sources hash and compiler): two
// builds on one machine (two releases on a farm node, a benchmark's before and after) keep
// a file each instead of rebuilding and overwriting each other's on every start.
std::string build_tag() {
  const uint64_t h = checksum(std::string(SHAFT_SUN05_SOURCE_HASH) + " " + __VERSION__);
  char buf[9];
  std::snprintf(buf, sizeof buf, "%08x", unsigned(h & 0xffffffffu));
  return buf;
}
}  // namespace

std::string tables_cache_path(const std::string& dir, const TableResolution& res) {
  return (fs::path(dir) / ("tables-" + res_tag(res) + "-" + build_tag() + ".bin")).string();
}

std::string surface_cache_path(const std::string& dir, const TableResolution& res, double n) {
  return (fs::path(dir) / ("gn-" + res_tag(res) + "-" + n_tag(n) + "-" + build_tag() + ".bin")).string();
}

std::shared_ptr<Tables> load_tables(const std::string& dir, const TableResolution& res, std::string& why) {
  if (dir.empty()) {
    why = "cache off";
    return nullptr;
  }
  std::string file;
  std::string_view payload;
  if (!read_payload(tables_cache_path(dir, res), key_text(res, "tables", 1.0), file, payload, why)) return nullptr;
  auto tb = std::make_shared<Tables>();
  tb->res = res;
  Reader r(payload);
  const int nt = res.surface_t, na = res.surface_angle | 1;
  auto g0 = std::make_shared<SurfaceTable>();
  const bool ok = r.grid(tb->F, res.airlight_u, res.airlight_v) && r.grid(tb->H, res.airlight_u, res.airlight_v) &&
                  r.vec(tb->rho, kRhoNodes) && r.vec(tb->T_nodes, uint64_t(nt)) && r.surface(*g0, 1.0, nt, na) &&
                  r.at_end();
  if (!ok) {
    why = "malformed payload";
    return nullptr;
  }
  if (!spot_check(*tb)) {
    why = "entries differ from this build's quadrature";
    return nullptr;
  }
  tb->g0 = std::move(g0);
  return tb;
}

// The table set in its serialised order: what the cache file stores and the digest covers.
static void write_tables(Writer& w, const Tables& tb) {
  w.grid(tb.F);
  w.grid(tb.H);
  w.vec(tb.rho);
  w.vec(tb.T_nodes);
  w.surface(*tb.g0);
}

bool store_tables(const std::string& dir, const Tables& tb) {
  if (dir.empty()) return false;
  Writer w;
  write_tables(w, tb);
  return write_payload(tables_cache_path(dir, tb.res), key_text(tb.res, "tables", 1.0), w.data());
}

std::shared_ptr<SurfaceTable> load_surface(const std::string& dir, const TableResolution& res, double n) {
  if (dir.empty()) return nullptr;
  std::string file, why;
  std::string_view payload;
  if (!read_payload(surface_cache_path(dir, res, n), key_text(res, "gn", n), file, payload, why)) return nullptr;
  auto st = std::make_shared<SurfaceTable>();
  Reader r(payload);
  if (!r.surface(*st, n, res.surface_t, res.surface_angle | 1) || !r.at_end()) return nullptr;
  return st;
}

bool store_surface(const std::string& dir, const TableResolution& res, const SurfaceTable& st) {
  if (dir.empty()) return false;
  Writer w;
  w.surface(st);
  return write_payload(surface_cache_path(dir, res, st.n), key_text(res, "gn", st.n), w.data());
}

uint64_t table_digest(const Tables& tb, const std::vector<std::shared_ptr<const SurfaceTable>>& gn) {
  Writer w;
  write_tables(w, tb);
  for (const auto& s : gn) w.surface(*s);
  return checksum(w.data());
}

}  // namespace shaft::sun05
