#!/usr/bin/env bash
# The command line as a user drives it: usph plugins / validate / graph / run.
# Usage: test_cli.sh <usph> <source dir> <bad plugin dir> <work dir>
set -uo pipefail
usph=$1; src=$2; bad_plugins=$3; work=$4
rm -rf "$work" && mkdir -p "$work"
failures=0; passes=0
check() {  # check <description> <command...>: the command must succeed
  local what=$1; shift
  if "$@" >"$work/last.out" 2>"$work/last.err"; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $what"; sed 's/^/  | /' "$work/last.out" "$work/last.err" | head -20; fi
}
fails_with() {  # fails_with <description> <expected stderr text> <command...>: must fail, saying that
  local what=$1 expected=$2; shift 2
  if "$@" >"$work/last.out" 2>"$work/last.err"; then
    failures=$((failures + 1)); echo "FAIL (succeeded): $what"
  elif grep -qF -- "$expected" "$work/last.err"; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $what: stderr lacks '$expected'"; sed 's/^/  | /' "$work/last.err" | head -10; fi
}
expect() {  # expect <description> <text>: the last command's output holds the text
  if grep -qF -- "$2" "$work/last.out"; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $1: output lacks '$2'"; fi
}

check "plugins lists behaviors with properties and passes" "$usph" plugins
expect "  fluid with its rest_density" "rest_density"
expect "  pass kinds and stages" "NEIGHBOR STATE"
check "plugins --json" "$usph" plugins --json
expect "  json names the fluid" '"id": "fluid"'
expect "  json names the plugin file" 'usph_fluid.so'
check "plugins --markdown" "$usph" plugins --markdown
expect "  markdown has a property table" "| \`rest_density\` |"
check "refused plugins are listed with the reason" "$usph" plugins --plugin-path "$bad_plugins"
expect "  ABI mismatch named" "ABI major version 2 (plugin) differs from 1 (engine)"
expect "  good plugins still listed" "fluid 1.4.0"

check "validate a good scene" "$usph" validate "$src/scenes/dam_break.json"
expect "  says ok with counts" "ok: 4088 particles"
fails_with "validate a bad scene" "did you mean 'viscosity'?" "$usph" validate "$src/tests/bad_scenes/unknown_property.json"
fails_with "validate reports every error" "property 'speed_of_sound' expects a number" "$usph" validate "$src/tests/bad_scenes/several_errors.json"
fails_with "missing scene file" "cannot open the scene file" "$usph" validate "$work/nope.json"

check "graph as text" "$usph" graph "$src/scenes/dam_break.json" --time 0.5
expect "  groups and dependencies" "boundary.volume -> fluid.density  [volume, barrier]"
check "graph as DOT" "$usph" graph "$src/scenes/dam_break.json" --dot
expect "  is a digraph" "digraph usph_passes"

check "run writes frames and stats" "$usph" run "$src/scenes/hydrostatic.json" --end-time 0.2 --out "$work/frames" --stats "$work/stats.json" --threads 2 -q
check "  frame 0 and the last frame" test -s "$work/frames/frame_00000.ply" -a -s "$work/frames/frame_00002.ply"
check "  no temporary file left" bash -c "! ls '$work/frames' | grep -q tmp"
check "  stats has ms per step" grep -q '"median"' "$work/stats.json"
check "  stats has per-pass times" grep -q '"pressure_viscosity"' "$work/stats.json"
check "  stats has mean neighbors" grep -q '"mean_neighbors"' "$work/stats.json"
check "  stats has pairs per second" grep -q '"pairs_per_second"' "$work/stats.json"
check "  stats has step sizes" grep -q '"step_size_s"' "$work/stats.json"
check "  PLY header has every field" bash -c "head -c 2000 '$work/frames/frame_00001.ply' | grep -aq 'property float pressure'"
fails_with "unwritable output folder" "cannot create the output folder" "$usph" run "$src/scenes/hydrostatic.json" --out /proc/usph_frames -q
fails_with "bad thread count" "--threads" "$usph" run "$src/scenes/hydrostatic.json" --threads 0
fails_with "periodic scene refuses list positions" "not shifted to periodic images" env USPH_NEIGHBOR_LISTS=1 "$usph" run "$src/scenes/poiseuille.json" --out "$work/poiseuille" --end-time 0.01 -q
check "periodic scene runs" "$usph" run "$src/scenes/poiseuille.json" --out "$work/poiseuille" --end-time 0.01 -q
# A property value a plugin refuses at run time: the error names the scene's instance.
fails_with "box_walls narrower than the support" \
  "narrow_box_walls.json:/behaviors/2) failed: the box is 0.010000 m along x; it must be at least twice the support radius" \
  "$usph" run "$src/tests/cli/narrow_box_walls.json" --out "$work/narrow_frames" -q
# A step that fails while settling says so: settling, its step, the relaxation so far.
sed 's/"max_step": 0.001,/"fixed_step": 0.005,/' "$src/tests/cli/settle_tank.json" >"$work/settle_runaway.json"
# (--force past the stable-step check; the rest lattice starts at rest density, so the runaway
# comes once gravity has compressed it.)
fails_with "runaway while settling" "while settling, in its step 3 after 0.01 s of relaxation: step 0 at t = 0 s: runaway velocity" \
  "$usph" run "$work/settle_runaway.json" --out "$work/settle_runaway" -q --force

# A fixed step above a behavior's stable step: exit status 1 and this one line, from run and
# validate alike; found mid-run when a key lowers the bound; --force runs it, warns once and
# counts the steps in the stats.
exits_with() {  # exits_with <description> <status> <exact stderr line> <command...>
  local what=$1 want=$2 line=$3; shift 3
  "$@" >"$work/last.out" 2>"$work/last.err"; local got=$?
  if [ "$got" -ne "$want" ]; then failures=$((failures + 1)); echo "FAIL: $what: exit status $got, expected $want"
  elif ! grep -qxF -- "$line" "$work/last.err"; then
    failures=$((failures + 1)); echo "FAIL: $what: stderr lacks the line '$line'"; sed 's/^/  | /' "$work/last.err" | head -5
  else passes=$((passes + 1)); fi
}
unstable="$src/tests/cli/unstable_step.json"
unstable_error="usph: error: $unstable:/time/fixed_step: 0.0005 s is above the stable step 0.000133 s of behavior 'water' (fluid, /behaviors/1); use a step <= 0.000133 s or --force"
exits_with "run refuses a fixed step above the fluid's stable step" 1 "$unstable_error" \
  "$usph" run "$unstable" --out "$work/unstable" -q
exits_with "validate refuses it too" 1 "$unstable_error" "$usph" validate "$unstable"
keyed="$src/tests/cli/unstable_step_keyed.json"
exits_with "a keyed viscosity lowers the bound mid-run" 1 \
  "usph: error: $keyed:/time/fixed_step: 0.0001 s is above the stable step 2.49e-05 s of behavior 'water' (fluid, /behaviors/1) at t = 0.0011 s (step 11); use a step <= 2.49e-05 s or --force" \
  "$usph" run "$keyed" --out "$work/unstable_keyed" -q
check "--force runs it" "$usph" run "$unstable" --out "$work/unstable" -q --force --stats "$work/unstable_stats.json"
cat "$work/last.out" "$work/last.err" >"$work/force.log"
check "  warns once, not every step" bash -c "[ \"\$(grep -c 'is above the stable step' '$work/force.log')\" = 1 ]"
check "  the stats count the 4 forced steps" grep -q '"forced_unstable_steps": 4' "$work/unstable_stats.json"
check "  and hold the warning" grep -qF "$unstable:/time/fixed_step: 0.0005 s is above the stable step 0.000133 s" "$work/unstable_stats.json"
check "  a stable run counts none" grep -q '"forced_unstable_steps": 0' "$work/stats.json"

echo "$passes passed, $failures failed"
[ "$failures" -eq 0 ]
