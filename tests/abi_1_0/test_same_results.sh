#!/usr/bin/env bash
# A plugin built against the frozen ABI 1.0 headers gives, on this 1.1 host, the same frames bit
# for bit as its build against the current SDK: droplet.json (fluid, gravity, walls, and the test
# plugins cohesion and number_density) runs once with each build of the two test plugins.
# Usage: test_same_results.sh <usph> <1.0 plugin folder> <1.1 plugin folder> <work dir>
set -uo pipefail
usph=$1; old=$2; new=$3; work=$4
scene="$(dirname "$0")/droplet.json"
rm -rf "$work" && mkdir -p "$work"
failures=0; passes=0
ok() { passes=$((passes + 1)); }
fail() { failures=$((failures + 1)); echo "FAIL: $*"; }

for build in old new; do
  folder=${!build}
  # Which file provides each behavior, and at which ABI: the 1.0 build must say 1.0.
  env -u USPH_PLUGIN_PATH "$usph" plugins --plugin-path "$folder" >"$work/$build.txt" 2>&1 ||
    fail "usph plugins --plugin-path $folder"
  abi=$([ $build = old ] && echo 1.0 || echo 1.1)
  for id in cohesion number_density; do
    grep -qF "plugin $id 1.0.0 (ABI $abi) from $folder/usph_$id.so" "$work/$build.txt" && ok ||
      fail "$id is not listed as ABI $abi from $folder:$(grep -F "plugin $id " "$work/$build.txt")"
  done
  env -u USPH_PLUGIN_PATH "$usph" run "$scene" --plugin-path "$folder" --out "$work/$build" --threads 2 -q \
    >"$work/$build.log" 2>&1 || { fail "run with the $build build"; sed 's/^/  | /' "$work/$build.log"; }
done
frames=$(cd "$work/new" 2>/dev/null && ls frame_*.ply 2>/dev/null)
[ "$(echo "$frames" | wc -w)" -ge 5 ] && ok || fail "expected at least 5 frames, found: $frames"
head -c 2000 "$work/new/frame_00001.ply" 2>/dev/null | grep -aq "property float number_density" && ok ||
  fail "the frames hold no number_density column"
for f in $frames; do
  cmp -s "$work/old/$f" "$work/new/$f" && ok || fail "$f differs between the 1.0 and the 1.1 builds"
done
# The plugins act: the drop moved, so identical frames are not frames of nothing.
cmp -s "$work/new/frame_00000.ply" "$work/new/$(echo "$frames" | tail -1)" && fail "the drop did not move" || ok
echo "$passes passed, $failures failed"
[ "$failures" -eq 0 ]
