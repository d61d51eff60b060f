#!/usr/bin/env bash
# Builds the loaders' libFuzzer targets (the `fuzz` preset: clang, AddressSanitizer + UBSan,
# tests/fuzz/) and runs the three at once, each for a bounded time, on a corpus seeded with the
# shipped scenes and meshes, the tests' bad scenes and OBJ files, the results files of
# reports/baselines/ and tests/python/data/, and every earlier crash (tests/fuzz/regressions/).
# Fails on any crash, sanitizer report, leak, hang (one input over -timeout) or memory blow-up
# (-rss_limit_mb); the input is kept as build/fuzz/artifacts/TARGET-crash-*: add it to
# tests/fuzz/regressions/TARGET/, where the unit tests replay it (fuzz_regressions_test.cpp).
# The corpus grows in build/fuzz/corpus/ from run to run.
# Usage: scripts/fuzz.sh [SECONDS_PER_TARGET]    (default: $FUZZ_SECONDS, else 60)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-${FUZZ_SECONDS:-60}}
dir=build/fuzz
start=$(date +%s)
mkdir -p "$dir"
cmake --preset fuzz >"$dir/configure.log" 2>&1 || { cat "$dir/configure.log"; exit 1; }
cmake --build --preset fuzz -j "$(nproc)" >"$dir/build.log" 2>&1 || { tail -40 "$dir/build.log"; exit 1; }
tail -1 "$dir/build.log"

seed() {  # target, files...
  local target=$1 f to
  shift
  mkdir -p "$dir/seeds/$target" "$dir/corpus/$target"
  for f in "$@"; do
    [ -f "$f" ] || continue
    to=$dir/seeds/$target/$(sha1sum "$f" | cut -c1-16)-$(basename "$f")
    # The scene fuzzer resolves meshes from scenes/ (fuzz_checks.h), so the scenes of a folder
    # below it get their mesh paths rewritten to match: as shipped, the hard scenes' meshes
    # (../meshes/...) are not found from there and their seeds never reach the OBJ loader.
    if [ "$target" = scene_json ]; then
      sed 's#"\.\./meshes/#"meshes/#g' "$f" >"$to"
    else
      cp "$f" "$to"
    fi
  done
  return 0
}
shopt -s nullglob globstar
seed scene_json scenes/**/*.json tests/unit/data/*.json tests/fuzz/regressions/scene_json/*
seed obj scenes/**/*.obj tests/unit/data/*.obj tests/fuzz/regressions/obj/*
seed results reports/baselines/*.json tests/python/data/**/*.json tests/python/data/**/*.jsonl \
  tests/fuzz/regressions/results/*
mkdir -p "$dir/artifacts"

# Inputs up to max_len bytes (longer seeds are cut there, as libFuzzer loads them): small
# inputs run hundreds of times a second, where a 100 kB results file runs a few times (the
# results reader's seeds are cut hardest: its JSON lines seeds keep their header and first
# records in 4 kB, and its regressions are small whole documents). Each
# target's dictionary (tests/fuzz/TARGET.dict: field names, values of every type, number forms)
# lets mutations write what the reader looks for.
run() {  # target, max_len
  local t=$1
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
    "$dir/tests/fuzz/${t}_fuzzer" "$dir/corpus/$t" "$dir/seeds/$t" -max_total_time="$seconds" \
    -timeout=10 -rss_limit_mb=2048 -max_len="$2" -dict="tests/fuzz/$t.dict" -print_final_stats=1 \
    -artifact_prefix="$dir/artifacts/$t-" >"$dir/$t.log" 2>&1
}

status=0
report() {  # target, exit code
  if [ "$2" -eq 0 ]; then
    echo "fuzz: $1: ok, $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$dir/$1.log" |
      grep -o '[0-9]*$') runs in ${seconds} s"
  else
    echo "fuzz: $1: FAILED (exit $2); input in $dir/artifacts/, log $dir/$1.log:"
    grep -E -A12 'ERROR: |==ERROR|runtime error|_fuzzer: |deadly signal|Test unit written' \
      "$dir/$1.log" | head -40
    status=1
  fi
}
run scene_json 32768 & a=$!
run obj 16384 & b=$!
run results 4096 & c=$!
rc=0; wait $a || rc=$?; report scene_json $rc
rc=0; wait $b || rc=$?; report obj $rc
rc=0; wait $c || rc=$?; report results $rc
echo "fuzz: done in $(($(date +%s) - start)) s"
exit $status
