#!/usr/bin/env bash
# Builds oneTBB's libtbb with ThreadSanitizer, from Debian's own source package of the libtbb-dev
# that is installed (same version, same Debian patches), into PREFIX.
#
# Why: Debian's libtbb.so is not instrumented. TBB hands tasks to its workers and waits for them
# with atomics inside libtbb, which TSan cannot see, so every parallel_for looks racy: the unit
# case "results do not depend on the thread count" alone gives 505 false reports against the
# stock library, 423 with ignore_noninstrumented_modules=1 (it only affects intercepted calls).
# A suppression cannot fix that: a report's stacks include libtbb frames for every race in a TBB
# task, the real ones too, and `race:libtbb.so.12` also silenced a deliberately racy test.
# Instrumented, TBB's synchronization is visible and the unit suite runs with no report and no
# suppression.
#
# Needs `.ci/setup --checked` (deb-src entries and dpkg-dev). Usage: build_tbb_tsan.sh PREFIX
set -euo pipefail
prefix=$1
version=$(dpkg-query -W -f='${source:Version}' libtbb-dev)
source_package=$(dpkg-query -W -f='${source:Package}' libtbb-dev)
stamp="$prefix/.usph-tbb-tsan-$version"
if [ -f "$stamp" ]; then
  echo "tbb-tsan: $source_package $version already built in $prefix"
  exit 0
fi
work="$prefix.work"
rm -rf "$work" && mkdir -p "$work"
(cd "$work" && apt-get source -qq "$source_package=$version" >/dev/null 2>"$work/apt-source.log") || {
  cat "$work/apt-source.log" >&2
  echo "tbb-tsan: cannot get the source of $source_package $version; run .ci/setup --checked" >&2
  exit 1
}
src=$(find "$work" -mindepth 1 -maxdepth 1 -type d -name "${source_package}-*" | head -1)
# Only libtbb (the engine links TBB::tbb alone): no tbbmalloc, tbbbind, tests or examples.
# TBB_STRICT=OFF: GCC warns that TSan ignores atomic_thread_fence, which -Werror would fail on.
cmake -S "$src" -B "$work/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" -DTBB_SANITIZE=thread -DTBB_STRICT=OFF \
  -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF -DTBBMALLOC_BUILD=OFF -DTBBMALLOC_PROXY_BUILD=OFF \
  -DTBB_DISABLE_HWLOC_AUTOMATIC_SEARCH=ON -DCMAKE_INSTALL_PREFIX="$prefix" >"$work/configure.log"
cmake --build "$work/build" -j2 >"$work/build.log"
cmake --install "$work/build" >"$work/install.log"
touch "$stamp"
echo "tbb-tsan: $source_package $version built with -fsanitize=thread in $prefix"
