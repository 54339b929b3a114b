#!/usr/bin/env bash
# A third party's whole path, from the installed tree alone: copy the installed template, build
# it out of tree against find_package(usph) (Release by default), list it, pass usph conform —
# directly and through the template's own ctest (usph::usph) —, run its scene.
# Then a plugin in plain C (tests/plugins/buoyancy.c) in a project of the C language alone, against
# the same package: it builds without a C++ compiler and passes usph conform.
# Usage: test_template.sh <build dir> <work dir> <cmake> <generator> <C++ compiler> <C compiler> <source dir>
set -uo pipefail
build=$1; work=$2; cmake=$3; generator=$4; cxx=$5; cc=$6; src=$7
rm -rf "$work" && mkdir -p "$work"
prefix="$work/prefix"
usph="$prefix/bin/usph"
fail() { echo "FAIL: $1"; [ -n "${2:-}" ] && sed 's/^/  | /' "$2" | tail -30; exit 1; }

"$cmake" --install "$build" --prefix "$prefix" >"$work/install.log" 2>&1 || fail "cmake --install" "$work/install.log"
for f in CMakeLists.txt README.md drag.cpp scene.json; do
  [ -f "$prefix/share/usph/template/$f" ] || fail "template file $f not installed"
done
cp -r "$prefix/share/usph/template" "$work/my_plugin"
cd "$work/my_plugin"
"$cmake" -S . -B build -G "$generator" -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_PREFIX_PATH="$prefix" \
  >"$work/configure.log" 2>&1 || fail "configuring the template against the installed package" "$work/configure.log"
grep -q "^CMAKE_BUILD_TYPE:STRING=Release$" build/CMakeCache.txt || fail "the template does not build Release by default"
"$cmake" --build build >"$work/build.log" 2>&1 || fail "building the template" "$work/build.log"
[ -f build/usph_drag.so ] || fail "no build/usph_drag.so"
nm -D --defined-only build/usph_drag.so | awk '$2 ~ /^[TDBW]$/ { print $3 }' >"$work/exports.txt"
[ "$(cat "$work/exports.txt")" = usph_plugin_entry ] || fail "the plugin exports more than usph_plugin_entry" "$work/exports.txt"

env -u USPH_PLUGIN_PATH "$usph" plugins --plugin-path build >"$work/plugins.txt" 2>&1 || fail "usph plugins" "$work/plugins.txt"
grep -q "^drag 1.0.0" "$work/plugins.txt" || fail "usph plugins --plugin-path build does not list drag" "$work/plugins.txt"
grep -q "^gravity " "$work/plugins.txt" || fail "the installed plugins are not listed beside it" "$work/plugins.txt"
env -u USPH_PLUGIN_PATH "$usph" conform build/usph_drag.so >"$work/conform.txt" 2>&1 || fail "usph conform" "$work/conform.txt"
grep -q "0 failed" "$work/conform.txt" || fail "usph conform report" "$work/conform.txt"
# The template's own test: usph conform through the package's usph::usph, the installed usph.
ctest=$(dirname "$cmake")/ctest
env -u USPH_PLUGIN_PATH "$ctest" --test-dir build -N -V >"$work/ctest_list.txt" 2>&1
grep -q "Test command: $usph \"*conform" "$work/ctest_list.txt" ||
  fail "the template's test does not run the installed usph conform" "$work/ctest_list.txt"
env -u USPH_PLUGIN_PATH "$ctest" --test-dir build --output-on-failure >"$work/ctest.txt" 2>&1 ||
  fail "the template's ctest" "$work/ctest.txt"
grep -q "100% tests passed, 0 tests failed out of 1" "$work/ctest.txt" || fail "the template's ctest report" "$work/ctest.txt"
env -u USPH_PLUGIN_PATH "$usph" run scene.json --end-time 0.1 --out frames -q >"$work/run.txt" 2>&1 ||
  fail "usph run scene.json" "$work/run.txt"
[ -s frames/frame_00003.ply ] || fail "no frames from the template's scene" "$work/run.txt"

mkdir -p "$work/c_plugin" && cd "$work/c_plugin"
cp "$src/tests/plugins/buoyancy.c" .
cat >CMakeLists.txt <<'CMAKE'
cmake_minimum_required(VERSION 3.25)
project(c_plugin LANGUAGES C)
find_package(usph 0.1 REQUIRED)
usph_add_behavior_plugin(buoyancy SOURCES buoyancy.c)
CMAKE
"$cmake" -S . -B build -G "$generator" -DCMAKE_C_COMPILER="$cc" -DCMAKE_PREFIX_PATH="$prefix" \
  >"$work/c_configure.log" 2>&1 || fail "configuring a C-only plugin project against the package" "$work/c_configure.log"
"$cmake" --build build >"$work/c_build.log" 2>&1 || fail "building the C plugin" "$work/c_build.log"
env -u USPH_PLUGIN_PATH "$usph" conform build/usph_buoyancy.so >"$work/c_conform.txt" 2>&1 ||
  fail "usph conform on the C plugin" "$work/c_conform.txt"
echo "template installed, built against the package, listed, conformed (also by its ctest) and run; a C-only plugin project built and conformed: 1 passed, 0 failed"
