// Merging the tiles of a frame (EXRs whose display window is the full frame and whose data
// window is the tile, as `shaft-render --tile` writes them) into one EXR, streaming: the
// output is written in bands of scanlines, and each tile is read one band at a time, so
// memory is a band of the frame plus a band of each tile, not the frame.
#pragma once

#include <string>
#include <vector>

#include "shaft/core/progress.h"

namespace shaft {

struct MergeOptions {
  int band_rows = 64;  ///< scanlines per band (a multiple of ZIP's 16-line blocks)
  /// OpenEXR (de)compression threads (sets its global pool; 0: none, all in this thread).
  /// Threads buy little here and cost a line buffer per thread in every open tile.
  int threads = 0;
  /// Require the same `shaft:fingerprint` attribute in every tile (off: tiles from elsewhere).
  bool require_fingerprint = true;
};

struct MergeReport {
  int width = 0, height = 0;    ///< the display window
  size_t tiles = 0, channels = 0;
  uint64_t overlap_pixels = 0;  ///< pixels given by more than one tile (all identical)
  double buffer_bytes = 0;      ///< the band buffers the merge allocated
};

/// Checks every tile before writing (one display window, one fingerprint, one channel list
/// with the same types, data windows inside the display window and covering it), then
/// streams the frame into `output` atomically. Overlapping tiles must agree bit for bit.
/// Every refusal is an InputError naming the tile(s) or the uncovered rectangle; nothing is
/// written then. All channels are kept, and the first tile's header attributes (minus
/// `shaft:region`; `shaft:render_seconds` becomes the tiles' sum).
MergeReport merge_tiles(const std::vector<std::string>& tiles, const std::string& output, const MergeOptions& options,
                        Progress& progress);

}  // namespace shaft
