// shaft-merge: assembles the tiles of a frame (shaft-render --tile / --region) into one EXR,
// streaming in bands of scanlines (libshaft/include/shaft/io/merge.h). Refuses any broken
// tile set with one line naming the tile or the missing pixels (exit 2, nothing written).
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "shaft/core/error.h"
#include "shaft/core/output_file.h"
#include "shaft/core/progress.h"
#include "shaft/core/version.h"
#include "shaft/io/merge.h"
#include "tool_common.h"

namespace {

struct Options {
  std::vector<std::string> tiles;
  std::string output;
  int band_rows = 64, threads = 0;
  bool no_fingerprint = false, quiet = false;
};

int merge_main(const Options& o) {
  if (o.tiles.empty()) throw shaft::InputError("missing TILES.exr (see --help)");
  if (o.output.empty()) throw shaft::InputError("missing -o FULL.exr");
  const auto t0 = std::chrono::steady_clock::now();
  shaft::MergeOptions mo;
  mo.band_rows = o.band_rows;
  mo.threads = o.threads;
  mo.require_fingerprint = !o.no_fingerprint;
  shaft::StreamProgress progress(stderr, o.quiet);
  const shaft::MergeReport r = shaft::merge_tiles(o.tiles, o.output, mo, progress);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!o.quiet)
    std::fprintf(stderr,
                 "shaft-merge: %zu tiles → %s (%d×%d, %zu channels, %llu overlapping pixels, all identical); "
                 "band buffers %s, peak memory %s, %s\n",
                 r.tiles, o.output.c_str(), r.width, r.height, r.channels, (unsigned long long)r.overlap_pixels,
                 shaft::format_bytes(r.buffer_bytes).c_str(), shaft::format_bytes(shaft::peak_memory_bytes()).c_str(),
                 shaft::format_duration(seconds).c_str());
  return shaft::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return shaft::tool::run("shaft-merge", [&]() -> int {
    Options o;
    CLI::App app{"shaft-merge " + shaft::version() +
                 ": merges the tiles of one frame (shaft-render --tile I/N or --region) into one EXR.\n"
                 "Every tile must carry the same fingerprint, display window and channels, and together\n"
                 "they must cover the frame (overlaps only where identical); all layers and the first\n"
                 "tile's metadata are kept. Exit codes: 0 ok, 2 bad input, 3 runtime failure, 130 interrupted."};
    app.add_option("tiles", o.tiles, "the tiles (EXR)");
    app.add_option("-o,--output", o.output, "the merged frame (EXR; written atomically)");
    app.add_option("--band-rows", o.band_rows, "scanlines per band: memory is one band of the frame and of each tile");
    app.add_option("--threads", o.threads, "OpenEXR (de)compression threads (0: none; each costs a line buffer per tile)");
    app.add_flag("--no-fingerprint", o.no_fingerprint, "merge tiles without a shaft:fingerprint (they must still agree)");
    app.add_flag("-q,--quiet", o.quiet, "no progress or report on stderr");
    app.set_version_flag("--version", "shaft-merge " + shaft::version() + " (" + shaft::library_versions() + ")");
    if (const auto done = shaft::tool::parse_command_line(app, argc, argv, "shaft-merge")) return *done;
    return merge_main(o);
  });
}
