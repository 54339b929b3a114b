#!/usr/bin/env bash
# A usph built with USPH_WITH_SURFACE=OFF (the checked builds): `usph surface`, `usph export` and a
# scene's output.surface are refused with one line naming the build option, the scene's refused
# before its run writes anything.
# Usage: test_without_surface.sh <usph> <source dir> <work dir>
set -uo pipefail
usph=$1; src=$2; work=$3
rm -rf "$work" && mkdir -p "$work"
failures=0
fails_with() {  # fails_with <description> <expected stderr text> <command...>
  local what=$1 expected=$2; shift 2
  if "$@" >"$work/last.out" 2>"$work/last.err"; then
    failures=$((failures + 1)); echo "FAIL (succeeded): $what"
  elif ! grep -qF -- "$expected" "$work/last.err" || [ "$(wc -l <"$work/last.err")" -ne 1 ]; then
    failures=$((failures + 1)); echo "FAIL: $what: expected one line with '$expected'"; sed 's/^/  | /' "$work/last.err" | head -5
  fi
}
fails_with "usph surface" "usph: error: surface: this usph was built without surface meshes" "$usph" surface "$work"
fails_with "usph export" "usph: error: export: this usph was built without surface meshes" "$usph" export "$work"
fails_with "a scene's output.surface" "surface_tiny.json:/output/surface: this usph was built without surface meshes and viewer exports (CMake option USPH_WITH_SURFACE=OFF)" \
  "$usph" run "$src/tests/cli/surface_tiny.json" --out "$work/frames" -q
[ ! -e "$work/frames" ] || { failures=$((failures + 1)); echo "FAIL: the refused run wrote $work/frames"; }
[ "$failures" -eq 0 ] && echo "without surface: all checks passed"
exit "$failures"
