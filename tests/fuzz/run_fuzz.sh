#!/usr/bin/env bash
# Runs the scene-loader fuzz target: every input in tests/fuzz/regressions/ once, then fuzzing
# for SECONDS from the seed corpus (the project's scenes, bench scenes and bad scenes). Any
# crash, sanitizer report, leak, timeout (10 s per input) or out-of-memory fails the script
# and leaves the input in <build>/tests/fuzz/artifacts/.
# Usage: tests/fuzz/run_fuzz.sh <fuzz build dir> [seconds, default 60]
set -euo pipefail
build=$(cd "$1" && pwd); seconds=${2:-60}
here=$(cd "$(dirname "$0")" && pwd)
fuzzer=$build/bin/fuzz_scene
seeds=$build/tests/fuzz/seeds
corpus=$build/tests/fuzz/corpus        # new inputs; kept between local runs
artifacts=$build/tests/fuzz/artifacts
[ -x "$fuzzer" ] || { echo "run_fuzz.sh: no $fuzzer; build the fuzz_scene target first" >&2; exit 1; }
mkdir -p "$corpus" "$artifacts"
symbolizer=$(command -v llvm-symbolizer-16 || command -v llvm-symbolizer || true)
symbolize=${symbolizer:+:external_symbolizer_path=$symbolizer}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1$symbolize}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1$symbolize}
options=(-timeout=10 -rss_limit_mb=2048 -max_len=8192 -dict="$here/scene.dict" -artifact_prefix="$artifacts/")

shopt -s nullglob
regressions=()
for f in "$here"/regressions/*; do [[ $f == *.md ]] || regressions+=("$f"); done  # not the README
if [ ${#regressions[@]} -gt 0 ]; then
  echo "fuzz: ${#regressions[@]} regression inputs"
  "$fuzzer" "${options[@]}" "${regressions[@]}"
fi
echo "fuzz: ${seconds} s from $(ls "$seeds" | wc -l) seeds and $(ls "$corpus" | wc -l) corpus inputs"
if ! "$fuzzer" "${options[@]}" -max_total_time="$seconds" -print_final_stats=1 "$corpus" "$seeds" >"$build/tests/fuzz/last.log" 2>&1; then
  tail -n 80 "$build/tests/fuzz/last.log"
  echo "fuzz: FAILED; the input is in $artifacts (reproduce: $fuzzer <file>)" >&2
  exit 1
fi
grep -E "^#[0-9]+.*DONE|stat::number_of_executed_units|stat::new_units_added|stat::peak_rss_mb" "$build/tests/fuzz/last.log" || true
