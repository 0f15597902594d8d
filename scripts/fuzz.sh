#!/usr/bin/env bash
# Bounded fuzz run of every libFuzzer target (tests/fuzz/fuzz_*.cpp), clang + ASan/UBSan.
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET=60] [TARGET...]
# Crashing inputs land in build-fuzz/findings/<target>/; the exit code is non-zero if any, or
# if a target does not build (the others still run). Targets: fuzz_recipe, fuzz_scene,
# fuzz_vdb, fuzz_specs (frame lists, regions, tiles, keys).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DSHAFT_FUZZ=ON -DSHAFT_BUILD_TESTS=OFF -DSHAFT_BUILD_BENCH=OFF >/dev/null
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for f in tests/fuzz/fuzz_*.cpp; do targets+=("$(basename "$f" .cpp)"); done
fi
status=0
for t in "${targets[@]}"; do
  # A target that does not build is a finding too, and must not stop the others running.
  if ! cmake --build build-fuzz -j "$(nproc)" --target "$t" >build-fuzz/"$t".build.log 2>&1; then
    echo "fuzz: $t DOES NOT BUILD, see build-fuzz/$t.build.log" >&2
    status=1
    continue
  fi
  name=${t#fuzz_}
  corpus=build-fuzz/corpus/$name findings=build-fuzz/findings/$name
  mkdir -p "$corpus" "$findings"
  cp -n tests/fuzz/corpus/"$name"/* "$corpus"/ 2>/dev/null || true
  echo "fuzz: $t for ${seconds}s" >&2
  if ! ASAN_OPTIONS=detect_leaks=0 ./build-fuzz/"$t" "$corpus" -max_total_time="$seconds" -timeout=10 \
      -rss_limit_mb=4096 -max_len=262144 -artifact_prefix="$findings"/ -print_final_stats=1 2>build-fuzz/"$t".log; then
    echo "fuzz: $t FOUND A PROBLEM, see build-fuzz/$t.log and $findings/" >&2
    status=1
  fi
  grep -E "stat::number_of_executed_units|stat::new_units_added" build-fuzz/"$t".log >&2 || true
done
exit $status
