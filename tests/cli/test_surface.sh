#!/usr/bin/env bash
# usph surface, the scene's output.surface and usph export as a user drives them: meshes and
# level sets per frame, a ParaView time series that VTK's own reader reads back equal to the
# frames (tests/cli/check_vtk_export.py), OpenVDB points, a mesh Blender imports (when Blender is
# installed), and one-line errors naming the place for bad input.
# Usage: test_surface.sh <usph> <source dir> <work dir>
set -uo pipefail
usph=$1; src=$2; work=$3
rm -rf "$work" && mkdir -p "$work"
failures=0; passes=0; skipped=""
check() {  # check <description> <command...>: the command must succeed
  local what=$1; shift
  if "$@" >"$work/last.out" 2>"$work/last.err"; then passes=$((passes + 1)); else
    failures=$((failures + 1)); echo "FAIL: $what"; sed 's/^/  | /' "$work/last.out" "$work/last.err" | head -20; fi
}
fails_with() {  # fails_with <description> <expected stderr text> <command...>: must fail with one line saying that
  local what=$1 expected=$2; shift 2
  if "$@" >"$work/last.out" 2>"$work/last.err"; then
    failures=$((failures + 1)); echo "FAIL (succeeded): $what"
  elif ! grep -qF -- "$expected" "$work/last.err"; then
    failures=$((failures + 1)); echo "FAIL: $what: stderr lacks '$expected'"; sed 's/^/  | /' "$work/last.err" | head -10
  elif [ "$(wc -l <"$work/last.err")" -ne 1 ]; then
    failures=$((failures + 1)); echo "FAIL: $what: not one line"; sed 's/^/  | /' "$work/last.err" | head -10
  else passes=$((passes + 1)); fi
}
ply_faces() { grep -a -m1 '^element face' "$1" | awk '{print $3}'; }

frames=$work/frames
check "run with output.surface meshes every frame" "$usph" run "$src/tests/cli/surface_tiny.json" --out "$frames" -q --threads 2
check "  PLY meshes beside the frames" test -s "$frames/surface_00000.ply" -a -s "$frames/surface_00002.ply"
check "  with faces" test "$(ply_faces "$frames/surface_00002.ply")" -gt 100
check "  and level sets" test -s "$frames/surface_00002.vdb"
check "  OpenVDB's signature ' BDV' on them" test "$(head -c 4 "$frames/surface_00002.vdb" | od -An -tx1 | tr -d ' \n')" = "20424456"
check "usph surface to OBJ in another folder" "$usph" surface "$frames" --out "$work/obj" --threads 2 --instances water --smoothing 2
check "  an OBJ per frame" test "$(ls "$work/obj" | grep -c '^surface_0000[0-2]\.obj$')" = 3
check "  vertices and faces" test "$(grep -c '^f ' "$work/obj/surface_00001.obj")" -gt 100
check "  no temporary file left" bash -c "! ls '$work/obj' | grep -q tmp"

check "usph export --format vtp" "$usph" export "$frames" --out "$work/vtp" --threads 2
check "  a .vtp per frame and frames.pvd" test -s "$work/vtp/frame_00002.vtp" -a -s "$work/vtp/frames.pvd"
python=""
for candidate in python3 /usr/bin/python3; do
  if command -v "$candidate" >/dev/null && "$candidate" -c "import vtkmodules.vtkIOXML, vtkmodules.util.numpy_support" 2>/dev/null; then python=$candidate; break; fi
done
if [ -n "$python" ]; then
  check "  VTK's reader reads the series back equal to the frames" "$python" "$src/tests/cli/check_vtk_export.py" "$frames" "$work/vtp"
else
  skipped+=" VTK (python3-vtk9 or python3-numpy absent: the .vtp files were not read back)"
fi
check "usph export --format vdb" "$usph" export "$frames" --out "$work/vdb" --format vdb --threads 2
check "  a .vdb per frame" test -s "$work/vdb/frame_00002.vdb"

if command -v blender >/dev/null; then
  cat >"$work/import.py" <<'PY'
import sys, bpy
path = sys.argv[sys.argv.index('--') + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
if path.endswith('.vdb'):  # a level set: a volume object with its grid
    bpy.ops.object.volume_import(filepath=path)
    volume = bpy.context.selected_objects[0].data
    volume.grids.load()
    print('usph-blender grids', ' '.join(grid.name for grid in volume.grids))
    sys.exit(0)
if path.endswith('.obj'): bpy.ops.wm.obj_import(filepath=path)
else: bpy.ops.import_mesh.ply(filepath=path)
mesh = bpy.context.selected_objects[0].data
print(f'usph-blender vertices {len(mesh.vertices)} faces {len(mesh.polygons)}')
PY
  blender_counts() { blender --background --factory-startup --python "$work/import.py" -- "$1" 2>&1 | sed -n 's/^usph-blender //p'; }
  ply_vertices=$(grep -a -m1 '^element vertex' "$frames/surface_00002.ply" | awk '{print $3}')
  check "Blender imports the PLY mesh whole" test "$(blender_counts "$frames/surface_00002.ply")" = \
    "vertices $ply_vertices faces $(ply_faces "$frames/surface_00002.ply")"
  obj=$work/obj/surface_00002.obj
  check "Blender imports the OBJ mesh whole" test "$(blender_counts "$obj")" = \
    "vertices $(grep -c '^v ' "$obj") faces $(grep -c '^f ' "$obj")"
  check "Blender imports the level set as a volume" test "$(blender_counts "$frames/surface_00002.vdb")" = "grids surface"
else
  skipped+=" Blender (not on PATH: the meshes were not imported)"
fi

mkdir -p "$work/empty"; touch "$work/a_file"
fails_with "surface: a folder with no frames" "holds no frames (frame_NNNNN.ply files" "$usph" surface "$work/empty"
fails_with "export: a folder with no frames" "holds no frames (frame_NNNNN.ply files" "$usph" export "$work/empty"
fails_with "surface: an instance the frames lack, named with the frame" "frame_00000.ply: no behavior instance 'watr' in the frame (no field 'weight_watr'); did you mean 'water'?" \
  "$usph" surface "$frames" --instances watr --out "$work/bad_instance"
fails_with "surface: an output folder that cannot be made" "cannot create the output folder '$work/a_file/meshes'" \
  "$usph" surface "$frames" --out "$work/a_file/meshes"
fails_with "export: an output folder that cannot be made" "cannot create the output folder '$work/a_file/vtp'" \
  "$usph" export "$frames" --out "$work/a_file/vtp"
check "a 2D run" "$usph" run "$src/tests/cli/render_tiny.json" --out "$work/flat" -q --threads 2
fails_with "surface: 2D frames" "frame_00000.ply: the frame is flat (every z is 0): a surface mesh needs 3D particles" "$usph" surface "$work/flat"

echo "test_surface: $passes passed, $failures failed${skipped:+; skipped:$skipped}"
[ "$failures" -eq 0 ]
