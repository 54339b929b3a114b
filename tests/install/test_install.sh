#!/usr/bin/env bash
# cmake --install puts the SDK headers, the CMake package, usph, the plugins and the authors'
# references (share/doc/usph) in a prefix, and the dam break runs from the installed tree alone.
# Usage: test_install.sh <build dir> <work dir>
set -euo pipefail
build=$1; work=$2
rm -rf "$work" && mkdir -p "$work"
prefix="$work/prefix"
cmake --install "$build" --prefix "$prefix" >/dev/null
for f in bin/usph include/usph/abi.h include/usph/sdk.hpp include/usph/kernels.hpp \
         lib/cmake/usph/usphConfig.cmake lib/cmake/usph/UsphPlugin.cmake \
         lib/usph/plugins/usph_fluid.so lib/usph/plugins/usph_gravity.so lib/usph/plugins/usph_boundary.so \
         share/usph/scenes/dam_break.json \
         share/doc/usph/plugin-guide.md share/doc/usph/behaviors.md share/doc/usph/scene-format.md; do
  [ -e "$prefix/$f" ] || { echo "FAIL: $f not installed"; exit 1; }
done
if ls "$prefix/lib/usph/plugins" | grep -q bad_; then echo "FAIL: a test plugin was installed"; exit 1; fi
cd "$work"
listing=$(env -u USPH_PLUGIN_PATH "$prefix/bin/usph" plugins)  # not piped: grep -q would cut usph off
grep -q "from $prefix/lib/usph/plugins/usph_fluid.so" <<<"$listing" || { echo "FAIL: fluid not listed"; exit 1; }
env -u USPH_PLUGIN_PATH "$prefix/bin/usph" run "$prefix/share/usph/scenes/dam_break.json" --end-time 0.04 --out frames -q
[ -s frames/frame_00001.ply ] || { echo "FAIL: no frames from the installed tree"; exit 1; }
echo "1 passed, 0 failed"
