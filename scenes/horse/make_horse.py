#!/usr/bin/env python3
"""A small procedural galloping quadruped, written as a sequence of OBJ frames.

Body, neck, head, tail and four legs (upper and lower segments) are boxes, each its own OBJ
object (a closed part: usph's volume sampling takes the union of overlapping parts). A rotary
gallop cycle: the hind legs strike, then the fore legs a half cycle later, each pair a tenth of
a cycle apart; the body bounces twice and pitches once per stride, the neck nods. The horse is
about 1 m long from nose to tail and gallops in place (a treadmill), or moves forward at
--speed m/s. Every frame has the same vertices and triangles (usph interpolates per vertex).

    python3 make_horse.py [--out FOLDER] [--frames 12] [--cycle 0.5] [--speed 0]

writes FOLDER/horse_0000.obj ... (frame k at time k * cycle / frames; play at frames / cycle
frames per second, looping). Standard library only.
"""
import argparse
import math
import os

# Leg: hip position on the body (x, y, z), phase of its swing in the cycle.
LEGS = {
    "hind_left": ((-0.22, -0.08, 0.07), 0.00),
    "hind_right": ((-0.22, -0.08, -0.07), 0.10),
    "fore_left": ((0.22, -0.08, 0.07), 0.55),
    "fore_right": ((0.22, -0.08, -0.07), 0.65),
}


def compose(a, b):
    """Rigid motions in the x-y plane (angle about z, offset): a after b."""
    (ta, xa, ya), (tb, xb, yb) = a, b
    c, s = math.cos(ta), math.sin(ta)
    return (ta + tb, xa + c * xb - s * yb, ya + s * xb + c * yb)


def rotate_at(angle, x, y):
    """Rotation by `angle` about the point (x, y) of the parent frame, which becomes the origin."""
    return (angle, x, y)


def box(frame, x0, x1, y0, y1, z0, z1):
    """The eight corners of a box given in the local frame, in world coordinates."""
    t, ox, oy = frame
    c, s = math.cos(t), math.sin(t)
    corners = []
    for x in (x0, x1):
        for y in (y0, y1):
            for z in (z0, z1):
                corners.append((ox + c * x - s * y, oy + s * x + c * y, z))
    return corners


# Triangles of a box over its corners (index = 4 * ix + 2 * iy + iz), two per face.
BOX_TRIANGLES = [
    (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5),  # x = x0, x = x1
    (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),  # y = y0, y = y1
    (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),  # z = z0, z = z1
]


def horse(phase, forward):
    """The boxes of the horse at `phase` (0..1 of the gallop cycle): (name, corners)."""
    w = 2 * math.pi * phase
    body = (0.08 * math.sin(w), forward, 0.62 + 0.025 * math.sin(2 * w))
    parts = [("body", box(body, -0.28, 0.28, -0.10, 0.10, -0.10, 0.10))]
    neck = compose(body, rotate_at(0.85 + 0.12 * math.sin(w + 1.0), 0.22, 0.05))
    parts.append(("neck", box(neck, 0.0, 0.34, -0.06, 0.06, -0.05, 0.05)))
    head = compose(neck, rotate_at(-1.45, 0.32, 0.0))
    parts.append(("head", box(head, -0.02, 0.24, -0.06, 0.05, -0.045, 0.045)))
    tail = compose(body, rotate_at(-2.5 + 0.2 * math.sin(w), -0.27, 0.06))
    parts.append(("tail", box(tail, 0.0, 0.22, -0.025, 0.025, -0.025, 0.025)))
    for name, ((hx, hy, hz), offset) in LEGS.items():
        swing = 2 * math.pi * (phase - offset)
        upper = compose(body, rotate_at(0.55 * math.sin(swing), hx, hy))
        parts.append((name + "_upper", box(upper, -0.035, 0.035, -0.24, 0.0, hz - 0.03, hz + 0.03)))
        knee = 0.5 * (1.0 - math.cos(swing)) * (0.9 if offset < 0.5 else -0.9)
        lower = compose(upper, rotate_at(knee, 0.0, -0.24))
        parts.append((name + "_lower", box(lower, -0.025, 0.025, -0.24, 0.0, hz - 0.025, hz + 0.025)))
    return parts


def write_frame(path, parts):
    lines = ["# usph procedural galloping quadruped (scenes/horse/make_horse.py)"]
    for k, (name, corners) in enumerate(parts):
        lines.append("o " + name)
        lines.extend("v %.6f %.6f %.6f" % c for c in corners)
        base = 8 * k + 1
        lines.extend("f %d %d %d" % (base + a, base + b, base + c) for a, b, c in BOX_TRIANGLES)
    with open(path, "w") as out:
        out.write("\n".join(lines) + "\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "frames"))
    parser.add_argument("--frames", type=int, default=12, help="frames per gallop cycle")
    parser.add_argument("--cycle", type=float, default=0.5, help="seconds per gallop cycle")
    parser.add_argument("--speed", type=float, default=0.0, help="forward speed, m/s (0: in place)")
    args = parser.parse_args()
    if args.frames < 2 or args.cycle <= 0:
        parser.error("--frames must be at least 2 and --cycle positive")
    os.makedirs(args.out, exist_ok=True)
    for k in range(args.frames):
        t = k * args.cycle / args.frames
        write_frame(os.path.join(args.out, "horse_%04d.obj" % k), horse(k / args.frames, args.speed * t))
    print("wrote %d frames to %s (play at %g frames/s, looping)" % (args.frames, args.out, args.frames / args.cycle))


if __name__ == "__main__":
    main()
