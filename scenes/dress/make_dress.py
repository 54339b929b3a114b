#!/usr/bin/env python3
"""A small procedural dancer in a dress, for scenes/dress.json (the paper's Figure 8).

The dancer is a torso (a surface of revolution with an elliptic cross-section: hips, waist,
bust, shoulders), a neck, a head and two arms held out, each its own OBJ object. She twists
back and forth about the vertical axis (0 to 100 degrees and back, starting and ending at
rest) and sways sideways (3 degrees about the floor), one cycle per --cycle seconds; every
frame has the same vertices and triangles (usph interpolates per vertex), looping.

The dress is written as points (OBJ vertices; sample them with "sample": "vertices"), a lattice
at the given spacing on the surface she wears it in at time 0: a bodice fitted to the torso
from under the arms to the hips, and an A-line skirt flaring from the hips to a hem 15 cm
above the floor. Rings one spacing apart along the profile, points one spacing apart along each
ring (alternate rings shifted half a step): a sheet lattice for the cloth behavior. Paint starts
on the same points (the dress takes up no volume, so the two may share them): the whole dress
(use the dress file), or with --paint-down-to Y the points from the top down to height Y.

    python3 make_dress.py [--out FOLDER] [--frames 24] [--cycle 1.6]
                          [--spacing 0.01] [--paint-down-to 0.0] [--tag s010]

writes FOLDER/frames/dancer_0000.obj ... (frame k at time k * cycle / frames; play at
frames / cycle frames per second, looping), FOLDER/dress_TAG_0000.obj and, with --paint-down-to,
FOLDER/paint_TAG_0000.obj (one-frame "animations").
Standard library only.
"""
import argparse
import bisect
import math
import os

ASPECT = 0.85  # the torso's depth (z) over its width (x)

# The torso's profile: (height y, half-width x) from the hips' underside to the neck.
TORSO = [(0.88, 0.0), (0.885, 0.12), (0.90, 0.165), (1.00, 0.125), (1.18, 0.15), (1.36, 0.16), (1.41, 0.10), (1.42, 0.0)]
DRESS_TOP, HIPS, HEM, HEM_RADIUS = 1.28, 0.90, 0.15, 0.45
TURN = math.radians(100.0)
SWAY = math.radians(3.0)


def smooth_profile(points, y):
    """Half-width at height y between the profile's points (cosine ease: no kinks)."""
    for (y0, r0), (y1, r1) in zip(points, points[1:]):
        if y0 <= y <= y1:
            f = (y - y0) / (y1 - y0)
            return r0 + (r1 - r0) * (1 - math.cos(math.pi * f)) / 2
    return 0.0


def dress_radius(y):
    """The dress's half-width (x) and depth ratio at height y: fitted above the hips, A-line below."""
    if y >= HIPS:
        return smooth_profile(TORSO, y), ASPECT
    f = (HIPS - y) / (HIPS - HEM)
    r = TORSO[2][1] + (HEM_RADIUS - TORSO[2][1]) * f
    return r, ASPECT + (1 - ASPECT) * min(1.0, 1.5 * f)


def pose(t, cycle):
    """Twist about y and sway about z (about the floor) at time t."""
    phase = 2 * math.pi * t / cycle
    return TURN * (1 - math.cos(phase)) / 2, SWAY * math.sin(phase)


def move(p, twist, sway):
    x, y, z = p
    c, s = math.cos(twist), math.sin(twist)
    x, z = c * x + s * z, -s * x + c * z
    c, s = math.cos(sway), math.sin(sway)
    return (c * x - s * y, s * x + c * y, z)


def revolve(profile, segments):
    """Vertices and triangles of a closed surface of revolution with elliptic rings."""
    verts, tris = [], []
    for y, r in profile:
        for k in range(segments):
            a = 2 * math.pi * k / segments
            verts.append((r * math.cos(a), y, ASPECT * r * math.sin(a)))
    for ring in range(len(profile) - 1):
        for k in range(segments):
            a, b = ring * segments + k, ring * segments + (k + 1) % segments
            c, d = a + segments, b + segments
            tris += [(a, c, b), (b, c, d)]
    return verts, tris


def box(x0, x1, y0, y1, z0, z1):
    verts = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    tris = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
            (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return verts, tris


def sphere(cx, cy, cz, radius, rings=6, segments=8):
    profile = [(cy - radius * math.cos(math.pi * i / rings), radius * math.sin(math.pi * i / rings)) for i in range(rings + 1)]
    verts, tris = [], []
    for y, r in profile:
        for k in range(segments):
            a = 2 * math.pi * k / segments
            verts.append((cx + r * math.cos(a), y, cz + r * math.sin(a)))
    for ring in range(rings):
        for k in range(segments):
            a, b = ring * segments + k, ring * segments + (k + 1) % segments
            tris += [(a, a + segments, b), (b, a + segments, b + segments)]
    return verts, tris


def dancer_parts():
    ys = [0.88, 0.885, 0.90, 0.95, 1.00, 1.09, 1.18, 1.27, 1.36, 1.41, 1.42]
    torso = revolve([(y, smooth_profile(TORSO, y)) for y in ys], 16)
    neck_verts, neck_tris = revolve([(1.40, 0.0), (1.401, 0.045), (1.50, 0.045), (1.501, 0.0)], 8)
    neck = ([(x, y, z / ASPECT) for x, y, z in neck_verts], neck_tris)  # round
    return [("torso", torso), ("neck", neck), ("head", sphere(0.0, 1.58, 0.0, 0.1)),
            ("left_arm", box(0.14, 0.68, 1.33, 1.39, -0.03, 0.03)), ("right_arm", box(-0.68, -0.14, 1.33, 1.39, -0.03, 0.03))]


def write_obj(path, parts, twist, sway):
    with open(path, "w") as f:
        f.write("# usph scenes/dress/make_dress.py: the dancer\n")
        base = 1
        for name, (verts, tris) in parts:
            f.write(f"o {name}\n")
            for p in verts:
                f.write("v {:.5f} {:.5f} {:.5f}\n".format(*move(p, twist, sway)))
            for a, b, c in tris:
                f.write(f"f {a + base} {b + base} {c + base}\n")
            base += len(verts)


def profile_by_arc_length(step):
    """(y, half-width, aspect) of the dress's profile every `step` of arc length, top to hem."""
    fine = [DRESS_TOP - (DRESS_TOP - HEM) * i / 20000 for i in range(20001)]
    pts = [(y,) + dress_radius(y) for y in fine]
    lengths = [0.0]
    for (y0, r0, _), (y1, r1, _) in zip(pts, pts[1:]):
        lengths.append(lengths[-1] + math.hypot(y1 - y0, r1 - r0))
    rings, target = [], 0.0
    while target <= lengths[-1] + 1e-12:
        k = min(bisect.bisect_left(lengths, target), len(pts) - 1)
        rings.append(pts[k])
        target += step
    return rings


def ring_points(radius, aspect, step, shift):
    """Points one `step` apart along the ellipse (radius, aspect * radius), shifted by shift steps."""
    n_fine = 4000
    angles = [2 * math.pi * i / n_fine for i in range(n_fine + 1)]
    pts = [(radius * math.cos(a), aspect * radius * math.sin(a)) for a in angles]
    lengths = [0.0]
    for (x0, z0), (x1, z1) in zip(pts, pts[1:]):
        lengths.append(lengths[-1] + math.hypot(x1 - x0, z1 - z0))
    n = max(3, round(lengths[-1] / step))
    out = []
    for k in range(n):
        target = (k + shift) * lengths[-1] / n
        i = min(bisect.bisect_left(lengths, target), n_fine)
        out.append(pts[i])
    return out


def dress_lattice(step):
    points = []
    for ring, (y, r, aspect) in enumerate(profile_by_arc_length(step)):
        for x, z in ring_points(r, aspect, step, 0.5 * (ring % 2)):
            points.append((x, y, z))
    return points


def write_points(path, points, what):
    with open(path, "w") as f:
        f.write(f"# usph scenes/dress/make_dress.py: {what} ({len(points)} points)\n")
        for p in points:
            f.write("v {:.5f} {:.5f} {:.5f}\n".format(*p))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)))
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--cycle", type=float, default=1.6, help="seconds per twist-and-sway cycle")
    parser.add_argument("--spacing", type=float, default=0.01, help="the dress lattice's spacing (m)")
    parser.add_argument("--paint-down-to", type=float, default=None, help="write paint from the top down to this height (m)")
    parser.add_argument("--tag", default="s010", help="suffix of the dress and paint files")
    parser.add_argument("--no-frames", action="store_true", help="write the dress and paint only")
    args = parser.parse_args()
    if not args.no_frames:
        os.makedirs(os.path.join(args.out, "frames"), exist_ok=True)
        parts = dancer_parts()
        for k in range(args.frames):
            twist, sway = pose(k * args.cycle / args.frames, args.cycle)
            write_obj(os.path.join(args.out, "frames", f"dancer_{k:04d}.obj"), parts, twist, sway)
    dress = dress_lattice(args.spacing)
    write_points(os.path.join(args.out, f"dress_{args.tag}_0000.obj"), dress, f"the dress at spacing {args.spacing} m")
    print(f"dress: {len(dress)} points")
    if args.paint_down_to is not None:
        paint = [p for p in dress if p[1] >= args.paint_down_to]
        write_points(os.path.join(args.out, f"paint_{args.tag}_0000.obj"), paint, f"paint on the dress down to y = {args.paint_down_to} m")
        print(f"paint: {len(paint)} points")


if __name__ == "__main__":
    main()
