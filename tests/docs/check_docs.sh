#!/usr/bin/env bash
# The generated and copied parts of the docs are up to date:
#   - docs/behaviors.md is exactly what `usph plugins --markdown` prints for the in-tree plugins;
#   - every code block of docs/plugin-guide.md preceded by <!-- file: PATH --> is that file.
# Usage: check_docs.sh <usph> <source dir> <work dir> [--update]   (--update rewrites both)
set -uo pipefail
usph=$1; src=$2; work=$3; update=${4:-}
rm -rf "$work" && mkdir -p "$work"
failures=0

# In-tree plugins only: the install folder beside usph, nothing from the environment.
env -u USPH_PLUGIN_PATH "$usph" plugins --markdown >"$work/behaviors.md" || { echo "FAIL: usph plugins --markdown"; exit 1; }
if [ "$update" = --update ]; then
  cp "$work/behaviors.md" "$src/docs/behaviors.md"
elif ! diff -u "$src/docs/behaviors.md" "$work/behaviors.md" >"$work/behaviors.diff"; then
  failures=$((failures + 1))
  echo "FAIL: docs/behaviors.md is stale; regenerate it from a build with"
  echo "  env -u USPH_PLUGIN_PATH build/bin/usph plugins --markdown > docs/behaviors.md"
  echo "or run: bash tests/docs/check_docs.sh build/bin/usph . /tmp/usph_docs --update"
  head -40 "$work/behaviors.diff"
fi

# The guide's copies of the example sources.
guide="$src/docs/plugin-guide.md"
awk -v src="$src" -v work="$work" '
  /^<!-- file: .* -->$/ { file = $3; next }
  file != "" && /^```/ && !inside { inside = 1; out = work "/block_" ++n; print file > (work "/files"); printf "" > out; next }
  inside && /^```$/ { inside = 0; file = ""; close(out); next }
  inside { print >> out }
' "$guide"
n=0
if [ -f "$work/files" ]; then
  while read -r file; do
    n=$((n + 1))
    if [ "$update" = --update ]; then continue; fi
    if ! diff -u "$src/$file" "$work/block_$n" >"$work/block_$n.diff"; then
      failures=$((failures + 1))
      echo "FAIL: docs/plugin-guide.md's copy of $file differs from the file; refresh the copies with"
      echo "  bash tests/docs/check_docs.sh build/bin/usph . /tmp/usph_docs --update"
      head -20 "$work/block_$n.diff"
    fi
  done <"$work/files"
fi
if [ "$update" = --update ]; then
  # Rewrite each copied block with the file's current text.
  awk -v src="$src" '
    /^<!-- file: .* -->$/ { file = $3; print; next }
    file != "" && /^```/ && !inside { inside = 1; print; while ((getline line < (src "/" file)) > 0) print line; close(src "/" file); next }
    inside && /^```$/ { inside = 0; file = ""; print; next }
    inside { next }
    { print }
  ' "$guide" >"$work/guide.md" && cp "$work/guide.md" "$guide"
  echo "updated docs/behaviors.md and $n copied blocks of docs/plugin-guide.md"
  exit 0
fi
[ "$n" -ge 3 ] || { failures=$((failures + 1)); echo "FAIL: the guide copies $n example files, expected at least 3"; }
echo "$((n + 1 - failures)) passed, $failures failed"
[ "$failures" -eq 0 ]
