#!/usr/bin/env bash
# Regenerates the README's images: one frame of each example scene, run briefly (a few tenths
# of a simulated second) with `usph run`, then drawn with `usph render` at 480x270.
# Usage: docs/images/make_images.sh [build dir] [NAME...]   (default: build, every image; run
# from the repository root). `--full` as a NAME adds the full-size dress, whose 1.58 s of
# 41,000 particles take about ten minutes on two cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
usph=${1:-build}/bin/usph
shift || true
only=("$@")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# wanted NAME: no NAME given, every image but the full-size dress (with --full, that too);
# else the images named.
wanted() {
  local name=$1 n full=0 named=0
  for n in "${only[@]}"; do
    if [ "$n" = --full ]; then full=1; else named=1; [ "$n" = "$name" ] && return 0; fi
  done
  [ $named -eq 0 ] && { [ "$name" != dress ] || [ $full -eq 1 ]; }
}
# image NAME END_TIME [usph render options...]: runs scenes/NAME.json until END_TIME and draws
# its last frame as docs/images/NAME.png.
image() {
  local name=$1 end=$2; shift 2
  wanted "$name" || return 0
  "$usph" run "scenes/$name.json" --end-time "$end" --out "$work/$name" -q
  local last; last=$(ls "$work/$name"/frame_*.ply | sort | tail -1)
  mkdir -p "$work/$name/last"
  ln "$last" "$work/$name/last/"
  "$usph" render "$work/$name/last" --out "$work/$name/png" --samples 3 "$@"
  cp "$work/$name/png/$(basename "${last%.ply}").png" "docs/images/$name.png"
  echo "docs/images/$name.png: $(du -k "docs/images/$name.png" | cut -f1) kB"
}

image dam_break 0.4 --color velocity
image water_to_honey 0.5 --weights water,honey --camera-position 0.45,0.2,1.4 --camera-look-at 0.45,0.2,0
image temperature_fade 0.3 --weights stiff,runny
image jet 0.6 --color velocity
image densities 0.3 --weights heavy_to_light,middle,light_to_heavy
image hydrostatic 0.2 --color pressure
image hydrostatic_obstacle 0.2 --color pressure
image rigid_dam_break 0.4 --weights water,rafts,stone
image rigid_float 0.3 --weights water,light,middle,heavy
image cloth_hanging 2.0 --color velocity
image elastic_ball 1.0
image droplet 0.4 --color pressure
image ducky_2d 3.0 --weights liquid,hard,walls --camera-position 0.4,0.35,1.3 --camera-look-at 0.4,0.35,0
image sand_pile 2.2 --color velocity --camera-position 0.3,0.1,0.55 --camera-look-at 0.3,0.08,0
image horse_ci 0.9 --scene scenes/horse_ci.json --weights material,grains
image dress 1.58 --scene scenes/dress.json --weights cloth,paint_flow
