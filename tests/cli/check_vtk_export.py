#!/usr/bin/env python3
"""Reads `usph export --format vtp` output back with VTK's own XML reader (what ParaView uses)
and compares it with the PLY frames it came from: every frame listed in frames.pvd at its
recorded time, one vertex cell per particle, the positions and every field as point data
(vec3 fields as 3-component arrays), value for value.

usage: check_vtk_export.py FRAMES_DIR EXPORT_DIR   (exit 77: VTK's Python module or NumPy is absent)"""
import os
import re
import struct
import sys
import xml.etree.ElementTree as ElementTree

try:
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
    from vtkmodules.util.numpy_support import vtk_to_numpy
except ImportError:
    print('skipped: VTK\'s Python module or NumPy is absent (Debian: apt-get install python3-vtk9 python3-numpy)')
    sys.exit(77)


def read_ply(path):
    """A usph frame: (time or None, {name: list of values}) in file order."""
    data = open(path, 'rb').read()
    end = data.index(b'end_header\n') + len(b'end_header\n')
    time, count, names, kinds = None, 0, [], ''
    for line in data[:end].decode().splitlines():
        words = line.split()
        if words[:3] == ['comment', 'usph', 'time']: time = float(words[3])
        elif words[:2] == ['element', 'vertex']: count = int(words[2])
        elif words[:1] == ['property']: kinds += 'i' if words[1] == 'int' else 'f'; names.append(words[2])
    rows = struct.iter_unpack('<' + kinds, data[end:end + 4 * len(kinds) * count])
    columns = list(zip(*rows)) if count else [() for _ in names]
    return time, {name: list(column) for name, column in zip(names, columns)}


def columns_of(name, components, ply):
    """The PLY columns a VTK point-data array stands for."""
    if components == 1: return [name]
    if components == 3 and name + '_x' in ply: return [name + '_x', name + '_y', name + '_z']
    return [f'{name}_{c}' for c in range(components)]


def check_frame(ply_path, vtp_path, failures):
    _, ply = read_ply(ply_path)
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(vtp_path)
    reader.Update()
    if reader.GetErrorCode() != 0: failures.append(f'{vtp_path}: VTK could not read it'); return
    poly = reader.GetOutput()
    count = len(ply['x'])
    if poly.GetNumberOfPoints() != count: failures.append(f'{vtp_path}: {poly.GetNumberOfPoints()} points, PLY {count}')
    if poly.GetNumberOfVerts() != count: failures.append(f'{vtp_path}: {poly.GetNumberOfVerts()} vertex cells, expected {count}')
    points = vtk_to_numpy(poly.GetPoints().GetData())
    for axis, name in enumerate('xyz'):
        if list(points[:, axis]) != [float(v) for v in ply[name]]: failures.append(f'{vtp_path}: positions {name} differ')
    covered = {'x', 'y', 'z'}
    data = poly.GetPointData()
    for a in range(data.GetNumberOfArrays()):
        array = data.GetArray(a)
        values = vtk_to_numpy(array).reshape(count, -1)
        names = columns_of(array.GetName(), array.GetNumberOfComponents(), ply)
        for c, column in enumerate(names):
            if column not in ply: failures.append(f'{vtp_path}: array {array.GetName()} has no PLY column {column}'); continue
            covered.add(column)
            if [float(v) for v in values[:, c]] != [float(v) for v in ply[column]]:
                failures.append(f'{vtp_path}: {column} differs from the PLY frame')
    missing = set(ply) - covered
    if missing: failures.append(f'{vtp_path}: PLY fields missing from the point data: {sorted(missing)}')


def main():
    frames_dir, export_dir = sys.argv[1:3]
    failures = []
    frames = sorted(f for f in os.listdir(frames_dir) if re.fullmatch(r'frame_\d+\.ply', f))
    collection = ElementTree.parse(os.path.join(export_dir, 'frames.pvd')).getroot()
    steps = collection.findall('./Collection/DataSet')
    if len(steps) != len(frames): failures.append(f'frames.pvd lists {len(steps)} frames, the folder holds {len(frames)}')
    for step, frame in zip(steps, frames):
        time, _ = read_ply(os.path.join(frames_dir, frame))
        if step.get('file') != frame.replace('.ply', '.vtp'): failures.append(f'frames.pvd: {step.get("file")} for {frame}')
        if time is not None and abs(float(step.get('timestep')) - time) > 1e-12 * max(1, abs(time)):
            failures.append(f'frames.pvd: {frame} at t = {step.get("timestep")}, the frame says {time}')
        check_frame(os.path.join(frames_dir, frame), os.path.join(export_dir, step.get('file')), failures)
    for failure in failures: print('FAIL:', failure)
    print(f'{len(frames)} frames read back with VTK {"" if failures else "match the PLY frames"}')
    sys.exit(1 if failures else 0)


if __name__ == '__main__':
    main()
