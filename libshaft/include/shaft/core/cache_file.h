// shaft's caches on disk (the Sun05 tables, the input digests): where they live and how a
// cache file is written. A cache is an optimisation: failing to write one is never an error.
#pragma once

#include <initializer_list>
#include <string>
#include <string_view>

namespace shaft {

/// The directory of shaft's caches: $SHAFT_CACHE_DIR (empty, "0" or "off": none, ""),
/// else $XDG_CACHE_HOME/shaft, else $HOME/.cache/shaft, else "".
std::string cache_root();

/// Writes `parts` in order to a unique hidden temporary beside `path` (creating its
/// directory) and renames it onto `path`, so that concurrent readers and writers only ever
/// see complete files; with `sync`, fsyncs it first. False, with no file left behind, when
/// anything fails (read-only or full disk).
bool write_cache_file(const std::string& path, std::initializer_list<std::string_view> parts, bool sync);

}  // namespace shaft
