#!/usr/bin/env bash
# The project's test command (README, .ci/run): installs what is missing, builds with
# warnings as errors, runs the whole suite under CTest, then the same suite once more in an
# AddressSanitizer + UndefinedBehaviorSanitizer build (one process; SHAFT_SKIP_ASAN=1 skips).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-debian.sh
scripts/build.sh -DSHAFT_WERROR=ON
ctest --test-dir build --output-on-failure -j "$(nproc)"
if [ "${SHAFT_SKIP_ASAN:-0}" != "1" ]; then
  # -O1 -g1 (line tables only): stack traces still name file and line, and the build is
  # faster than RelWithDebInfo's -O2 -g, which dominates this script's time on 2 cores.
  cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" \
    -DSHAFT_SANITIZE=ON -DSHAFT_BUILD_BENCH=OFF -DSHAFT_WERROR=ON >/dev/null
  cmake --build build-asan -j "$(nproc)"
  echo "test.sh: the suite under ASan + UBSan" >&2
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ./build-asan/shaft_tests --gtest_brief=1
fi
