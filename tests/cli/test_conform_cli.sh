#!/usr/bin/env bash
# usph conform as a plugin author drives it: exit status 0 only when every check holds, a FAIL
# line naming the check for each faulty plugin, --json, --behavior, --with, --field, a bad
# command line.
# Usage: test_conform_cli.sh <usph> <in-tree plugin dir> <faulty plugin dir> <work dir> <test plugin dir>
set -uo pipefail
usph=$1; plugins=$2; faulty=$3; work=$4; examples=$5
rm -rf "$work" && mkdir -p "$work"
failures=0; passes=0
expect_status() {  # expect_status <status | nonzero> <description> <command...>
  local status=$1 what=$2; shift 2
  "$@" >"$work/last.out" 2>"$work/last.err"
  local got=$?
  if [ "$got" = "$status" ] || { [ "$status" = nonzero ] && [ "$got" -ne 0 ]; }; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $what: exit status $got, expected $status"; head -5 "$work/last.out" "$work/last.err"; fi
}
expect() {  # expect <description> <text>: the last command's stdout or stderr holds the text
  if grep -qF -- "$2" "$work/last.out" "$work/last.err"; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $1: output lacks '$2'"; fi
}

expect_status 0 "a conforming plugin" "$usph" conform "$plugins/usph_fluid.so"
# the state checks: no state fields; no emit pass; robustness.memory in sanitizer builds (no address-space limit)
if grep -q "SKIP  robustness.memory .*sanitizer builds" "$work/last.out"; then
  expect "  the summary line" "26 checks: 22 passed, 0 failed, 4 skipped"
else
  expect "  the summary line" "26 checks: 23 passed, 0 failed, 3 skipped"
fi
expect_status 0 "--json" "$usph" conform "$plugins/usph_gravity.so" --json
expect "  machine-readable verdict" '"passed": true'
expect "  every check by name" '"check": "symmetry.momentum"'
expect_status 0 "--behavior" "$usph" conform "$plugins/usph_gravity.so" --behavior gravity
expect_status 1 "--behavior of no such behavior" "$usph" conform "$plugins/usph_gravity.so" --behavior nope
expect "  names the behaviors it has" "has no behavior 'nope'; it has: gravity"
expect_status nonzero "no plugin given" "$usph" conform
expect "  says so" "plugin is required"
expect_status 0 "--set switches a pass on" "$usph" conform "$plugins/usph_box_walls.so" --set wall_viscosity=0.01
expect "  the friction pass is checked for weight linearity" "PASS  weights.linear "
expect_status 1 "--set of a property no behavior has" "$usph" conform "$plugins/usph_box_walls.so" --set viscosty=1
expect "  names it" "--set viscosty: no checked behavior of plugin 'box_walls' has this property"
expect_status 1 "--set out of range" "$usph" conform "$plugins/usph_box_walls.so" --set wall_viscosity=-1
expect "  gives the range" "-1 is outside the range [0, 1000] of property 'wall_viscosity'"
expect_status 1 "--set without =" "$usph" conform "$plugins/usph_box_walls.so" --set wall_viscosity
expect "  says what it expected" "expected NAME=VALUE"
# A behavior reading a field another plugin declares (compression reads fluid's density).
expect_status 1 "a plugin reading another plugin's field, alone" "$usph" conform "$examples/usph_compression.so" --plugin-path "$plugins"
expect "  names the field and the --with that loads it" "reads field 'density', which neither the engine nor any behavior of the scene declares; load the plugins that declare what it reads ('density' is declared on the plugin path by: --with cloth, --with dfsph, --with elastic, --with fluid"
expect_status 0 "--with a behavior id on the plugin path" "$usph" conform "$examples/usph_compression.so" --with fluid --plugin-path "$plugins"
expect "  the dependency's passes run in the graph" "passes run fluid.mass -> fluid.density -> measure -> fluid.pressure_viscosity"
expect_status 0 "--with a plugin file, and --field" "$usph" conform "$examples/usph_compression.so" --with "$plugins/usph_fluid.so" --field velocity=[0.1,0,0]
expect_status 1 "--with of no such behavior" "$usph" conform "$examples/usph_compression.so" --with fluidd --plugin-path "$plugins"
expect "  names what the path has" "--with fluidd: no behavior 'fluidd' on the plugin path"
expect_status 1 "--field of no such field" "$usph" conform "$examples/usph_compression.so" --with fluid --plugin-path "$plugins" --field densty=1
expect "  names it" "--field densty: no standard field and no field of the loaded plugins has this name"
expect_status 1 "--field of the wrong shape" "$usph" conform "$examples/usph_compression.so" --with fluid --plugin-path "$plugins" --field compression=[1,2,3]
expect "  says what it expected" "--field compression=[1,2,3]: the field is float; expected a number"
expect_status 1 "--with a plugin declaring a field in another unit" "$usph" conform "$examples/usph_grams_density.so" --with "$plugins/usph_fluid.so"
expect "  names both behaviors, plugins and units" "field 'density' is declared as float in 'g/cm^3' by behavior 'grams_density' (plugin 'grams_density', $examples/usph_grams_density.so) and as float in 'kg/m^3' by behavior 'fluid' (plugin 'fluid', $plugins/usph_fluid.so)"
expect_status nonzero "--threads 1 (no second thread count to compare)" "$usph" conform "$plugins/usph_gravity.so" --threads 1
expect "  says so" "--threads"

while read -r plugin check; do
  expect_status 1 "faulty $plugin" "$usph" conform "$faulty/usph_faulty_$plugin.so"
  expect "  $plugin fails $check" "FAIL  $check "
done <<'LIST'
writes_undeclared_field passes.declared_writes
keeps_hidden_state passes.hidden_state
nondeterministic determinism.repeat
depends_on_batches determinism.threads
produces_nan passes.finite
throws robustness.errors_reported
breaks_momentum symmetry.momentum
default_out_of_range declarations.defaults_in_range
ignores_weight weights.zero_has_no_effect
not_weight_linear weights.linear
bad_version loading.version
undocumented declarations.units_docs
reads_unproduced_field declarations.fields_produced
misused_standard_name declarations.standard_names
cell_path_disagrees passes.cell_batches_agree
caches_indices state.follows_resort
keeps_state_outside_fields state.survives_resume
crashes robustness.no_crash
LIST
expect "  the crash is named with what ran" "while running pass 'follow' of behavior 'crashes' on block 'isolated_2d'"
expect "  and the checks not reached are skipped" "SKIP  passes.finite                   not reached: the plugin crashed"
expect "  while those found before still report" "PASS  declarations.units_docs         crashes:"
expect_status 1 "--json of a faulty plugin" "$usph" conform "$faulty/usph_faulty_throws.so" --json
expect "  says it did not pass" '"passed": false'

echo "$passes passed, $failures failed"
[ "$failures" -eq 0 ]
