#!/usr/bin/env python3
"""Stability of a dam-break frame: do the fluid particles stay inside the walls, and how far
does their density rise above rest? Standard library only (a usph frame is binary PLY).

usage: stability.py FRAME.ply [--rest-density 1000] [--inner MINX MINY MINZ MAXX MAXY MAXZ]

Fluid particles are those with fixed == 0; walls those with fixed != 0. "Inside" means inside
the bounding box of the wall particles' centres; --inner also reports the particles beyond the
container's inner faces (the walls' surface) and how far. Walls without particles (box_walls)
need --inner: then "inside" means inside the inner faces."""
import argparse
import struct
import sys

TYPES = {'float': 'f', 'int': 'i', 'uint': 'I', 'uchar': 'B', 'char': 'b', 'short': 'h', 'ushort': 'H', 'double': 'd'}


def read_ply(path):
    with open(path, 'rb') as f:
        if f.readline().strip() != b'ply':
            sys.exit(f'{path}: not a PLY file')
        names, codes, count = [], [], 0
        while True:
            line = f.readline().decode('ascii').split()
            if not line:
                sys.exit(f'{path}: header ends early')
            if line[0] == 'format' and line[1] != 'binary_little_endian':
                sys.exit(f'{path}: only binary_little_endian PLY is read')
            if line[:2] == ['element', 'vertex']:
                count = int(line[2])
            elif line[0] == 'property':
                codes.append(TYPES[line[1]])
                names.append(line[2])
            elif line[0] == 'end_header':
                break
        layout = '<' + ''.join(codes)
        rows = list(struct.iter_unpack(layout, f.read(count * struct.calcsize(layout))))
    return {name: [row[k] for row in rows] for k, name in enumerate(names)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('frame')
    parser.add_argument('--rest-density', type=float, default=1000.0)
    parser.add_argument('--inner', type=float, nargs=6, metavar='X')
    args = parser.parse_args()
    p = read_ply(args.frame)
    fixed = p['fixed']
    fluid = [i for i, f in enumerate(fixed) if f == 0]
    walls = [i for i, f in enumerate(fixed) if f != 0]
    axes = [a for a in 'xyz' if a in p]
    if walls:
        lo = [min(p[a][i] for i in walls) for a in axes]
        hi = [max(p[a][i] for i in walls) for a in axes]
    elif args.inner:
        lo, hi = args.inner[:len(axes)], args.inner[3:3 + len(axes)]
    else:
        sys.exit(f'{args.frame}: no wall particles; give the walls\' inner faces with --inner')
    outside = [i for i in fluid if any(not (lo[k] <= p[a][i] <= hi[k]) for k, a in enumerate(axes))]
    density = sorted(p['density'][i] for i in fluid)
    rest = args.rest_density
    excess = lambda d: 100.0 * (d / rest - 1.0)
    print(f'{args.frame}: {len(fluid)} fluid, {len(walls)} wall particles')
    print(f'  fluid outside the {"wall particles" if walls else "inner faces"}: {len(outside)}')
    if args.inner:
        inner_lo, inner_hi = args.inner[:3], args.inner[3:]
        depth = 0.0
        beyond = 0
        for i in fluid:
            d = max([inner_lo[k] - p[a][i] for k, a in enumerate(axes)] + [p[a][i] - inner_hi[k] for k, a in enumerate(axes)])
            if d > 0:
                beyond += 1
                depth = max(depth, d)
        print(f'  fluid beyond the inner faces: {beyond}, deepest by {depth:.4g} m')
    top = sorted(fluid, key=lambda i: -p['density'][i])[:3]
    print(f'  density over rest: max {excess(density[-1]):.2f}%, 2nd {excess(density[-2]):.2f}%, '
          f'99.9th percentile {excess(density[int(0.999 * (len(density) - 1))]):.2f}%')
    for i in top:
        where = ', '.join(f'{p[a][i]:.4f}' for a in axes)
        speed = sum(p['velocity_' + a][i] ** 2 for a in axes) ** 0.5
        print(f'    {excess(p["density"][i]):.2f}% at ({where}), speed {speed:.3f} m/s')
    return 1 if outside else 0


if __name__ == '__main__':
    sys.exit(main())
