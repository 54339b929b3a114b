#!/usr/bin/env bash
# Nothing written is lost: a run killed partway and resumed from its newest checkpoint writes
# the same frames, bit for bit, as an uninterrupted run; SIGINT stops with a checkpoint and
# status 130; damaged or foreign checkpoints are refused with a message.
# Usage: test_resume.sh <usph> <source dir> <work dir>
set -uo pipefail
usph=$1; src=$2; work=$3
rm -rf "$work" && mkdir -p "$work"
scene="$src/scenes/dam_break.json"
run=("$usph" run "$scene" --end-time 0.3 --threads 2 -q --checkpoint-every 2)
failures=0; passes=0
ok() { passes=$((passes + 1)); }
fail() { failures=$((failures + 1)); echo "FAIL: $*"; }
wait_for() {  # wait_for <file>: up to 120 s
  for _ in $(seq 1200); do [ -e "$1" ] && return 0; sleep 0.1; done; return 1
}
# same_on_threads <name> <command array>: the run on 2 threads (into $work/<name>) and on 1 thread
# write the same bytes in every frame.
same_on_threads() {
  local name=$1; local -n command=$2
  "${command[@]}" --threads 2 --out "$work/$name" >/dev/null 2>&1 || fail "$name run"
  "${command[@]}" --threads 1 --out "$work/${name}_one" >/dev/null 2>&1 || fail "$name run on 1 thread"
  for f in "$work/$name"/frame_*.ply; do
    cmp -s "$f" "$work/${name}_one/$(basename "$f")" && ok || fail "$name frame $(basename "$f") differs between 1 and 2 threads"
  done
}
# same_after_resume <name> <command array> <checkpoint> <last frame>: resumed from that checkpoint
# alone, the run writes frames <checkpoint>..<last frame> as the run in $work/<name> did.
same_after_resume() {
  local name=$1; local -n command=$2; local checkpoint=$3 last=$4 n f
  mkdir -p "$work/${name}_resumed" && cp "$work/$name/$(printf 'checkpoint_%05d.usph' "$checkpoint")" "$work/${name}_resumed/"
  "${command[@]}" --threads 2 --out "$work/${name}_resumed" --resume >/dev/null 2>&1 || fail "$name resume"
  for n in $(seq "$checkpoint" "$last"); do
    f=$(printf 'frame_%05d.ply' "$n")
    cmp -s "$work/$name/$f" "$work/${name}_resumed/$f" && ok || fail "$name $f differs after resuming checkpoint $checkpoint"
  done
}

"${run[@]}" --out "$work/whole" >/dev/null 2>&1 || fail "uninterrupted run"

# Killed without warning after checkpoint 4 (frames 0-3 written), then resumed.
"${run[@]}" --out "$work/killed" >/dev/null 2>&1 &
pid=$!
wait_for "$work/killed/checkpoint_00004.usph" || fail "no checkpoint appeared"
kill -9 $pid; wait $pid 2>/dev/null
if ls "$work/killed" | grep -q '\.tmp$'; then echo "note: a temporary file was left by the kill (never under a final name)"; fi
"${run[@]}" --out "$work/killed" --resume >"$work/resume.log" 2>&1 || { fail "resume after kill"; cat "$work/resume.log"; }
for f in "$work"/whole/frame_*.ply; do
  cmp -s "$f" "$work/killed/$(basename "$f")" && ok || fail "frame $(basename "$f") differs after kill and resume"
done

# SIGINT: stops after the current step with a checkpoint and status 130; resume completes it.
"${run[@]}" --out "$work/interrupted" >/dev/null 2>"$work/sigint.err" &
pid=$!
wait_for "$work/interrupted/frame_00002.ply" || fail "no frame appeared"
kill -INT $pid; wait $pid; status=$?
[ $status -eq 130 ] && ok || fail "SIGINT exit status $status, expected 130"
grep -q "continue with: usph run" "$work/sigint.err" && ok || fail "SIGINT message: $(cat "$work/sigint.err")"
"${run[@]}" --out "$work/interrupted" --resume >/dev/null 2>&1 && ok || fail "resume after SIGINT"
for f in "$work"/whole/frame_*.ply; do
  cmp -s "$f" "$work/interrupted/$(basename "$f")" && ok || fail "frame $(basename "$f") differs after SIGINT and resume"
done

# A damaged newest checkpoint is skipped for the older valid one; with none valid, refused.
mkdir -p "$work/damaged" && cp "$work"/whole/checkpoint_*.usph "$work/damaged/"
newest=$(ls "$work"/damaged/checkpoint_*.usph | sort | tail -1)
printf '\x00\x00\x00\x00' | dd of="$newest" bs=1 seek=200 conv=notrunc 2>/dev/null
"${run[@]}" --out "$work/damaged" --resume >"$work/damaged.log" 2>&1 && ok || fail "resume past a damaged checkpoint"
grep -q "checksum mismatch" "$work/damaged.log" && ok || fail "damaged checkpoint not reported: $(cat "$work/damaged.log")"
for f in "$work"/damaged/checkpoint_*.usph; do printf 'XXXX' | dd of="$f" bs=1 seek=0 conv=notrunc 2>/dev/null; done
"${run[@]}" --out "$work/damaged" --resume >/dev/null 2>"$work/none.err" && fail "resumed from damaged checkpoints" || ok
grep -q "no valid checkpoint to resume" "$work/none.err" && ok || fail "message: $(cat "$work/none.err")"

# A checkpoint of another scene is refused.
mkdir -p "$work/foreign" && cp "$work"/whole/checkpoint_*.usph "$work/foreign/"
"$usph" run "$src/scenes/hydrostatic.json" --out "$work/foreign" --resume -q >/dev/null 2>"$work/foreign.err" && fail "resumed a foreign checkpoint" || ok
grep -q "written for another scene" "$work/foreign.err" && ok || fail "message: $(cat "$work/foreign.err")"

# Particles created and removed (scenes/jet.json: a nozzle fills an empty set, a sink drains it):
# frames hold each step's particles, the same bytes on 1 and 2 threads, and a run resumed from a
# checkpoint written mid-emission (only that one kept: the run keeps its last two) writes the same frames.
jet=("$usph" run "$src/scenes/jet.json" --end-time 0.9 -q --checkpoint-every 4)
same_on_threads jet jet
first=$(head -c 400 "$work/jet/frame_00001.ply" | grep -a -m1 'element vertex' | cut -d' ' -f3)
last=$(head -c 400 "$work/jet/frame_00027.ply" | grep -a -m1 'element vertex' | cut -d' ' -f3)
[ -n "$first" ] && [ -n "$last" ] && [ "$last" -gt "$first" ] && ok || fail "jet frames do not grow: $first then $last particles"
same_after_resume jet jet 24 27
# DFSPH keeps its neighbor records in transient fields (ABI 1.5), which checkpoints do not save:
# resumed from a checkpoint, the run writes the same frames, and on 1 and 2 threads the same bytes.
dfsph=("$usph" run "$src/scenes/dam_break_dfsph.json" --end-time 0.2 -q --checkpoint-every 3)
same_on_threads dfsph dfsph
head -c 2000 "$work/dfsph/frame_00001.ply" | grep -aq "dfsph_record" && fail "a transient field is in the frames" || ok
same_after_resume dfsph dfsph 3 6
# A checkpoint of another format version (the magic's last byte) is refused, naming both.
mkdir -p "$work/version" && cp "$work"/whole/checkpoint_*.usph "$work/version/"
for f in "$work"/version/checkpoint_*.usph; do printf '1' | dd of="$f" bs=1 seek=7 conv=notrunc 2>/dev/null; done
"${run[@]}" --out "$work/version" --resume >/dev/null 2>"$work/version.err" && fail "resumed a checkpoint of format version 1" || ok
grep -q "checkpoint format version 1; this engine reads version 2 only" "$work/version.err" && ok || fail "message: $(cat "$work/version.err")"

# A settled scene: frame 0 is the settled state; a run stopped partway and resumed does not
# settle again and writes the same frames; --stats reports the settling.
settle=("$usph" run "$src/tests/cli/settle_tank.json" --threads 2 --checkpoint-every 2)
"${settle[@]}" --out "$work/settle_whole" --stats "$work/settle_stats.json" >"$work/settle_whole.log" 2>&1 || fail "settled run"
grep -q "settled water for" "$work/settle_whole.log" && ok || fail "no settle line: $(cat "$work/settle_whole.log")"
grep -q '"stopped_early"' "$work/settle_stats.json" && ! grep -q '"steps": 0,' <(sed -n '/"settle"/,/}/p' "$work/settle_stats.json") \
  && ok || fail "settle statistics: $(cat "$work/settle_stats.json")"
"${settle[@]}" --out "$work/settle_cut" --end-time 0.1 >/dev/null 2>&1 || fail "settled run to 0.1 s"
"${settle[@]}" --out "$work/settle_cut" --resume >"$work/settle_resume.log" 2>&1 || fail "settled resume"
grep -q "settled" "$work/settle_resume.log" && fail "a resumed run settled again" || ok
for f in "$work"/settle_whole/frame_*.ply; do
  cmp -s "$f" "$work/settle_cut/$(basename "$f")" && ok || fail "frame $(basename "$f") differs after a settled resume"
done

# A scene too large for memory is refused before anything is allocated.
"$usph" validate "$src/tests/cli/huge_scene.json" >/dev/null 2>"$work/huge.err" && fail "huge scene accepted" || ok
grep -q "GiB are available" "$work/huge.err" && ok || fail "message: $(cat "$work/huge.err")"

echo "$passes passed, $failures failed"
[ "$failures" -eq 0 ]
