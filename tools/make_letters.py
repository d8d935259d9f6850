"""Write the letter strokes "R" and "S" (planar polylines in the x–z plane, metres) used as
drawn-curve targets; scaled to the 4-segment robot (4 m of backbone).

Run:  python tools/make_letters.py --write     # regenerate rodocp/models/letters/*.csv
"""

import argparse
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent.parent / "rodocp" / "models" / "letters"


def arc(center, radius, a0, a1, n=40):
    a = np.linspace(a0, a1, n)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)


def line(p0, p1, n=20):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(p0, float) + t * np.asarray(p1, float)


def letter_r():
    """Stem up from the base, the bowl clockwise back to mid-height, the leg down-right."""
    h, r = 1.6, 0.4
    stem = line((0, 0), (0, h))
    bowl_top = line((0, h), (0.1, h), 5)
    bowl = arc((0.1, h - r), r, np.pi / 2, -np.pi / 2)
    bowl_back = line((0.1, h - 2 * r), (0, h - 2 * r), 5)
    leg = line((0, h - 2 * r), (0.6, 0))
    return np.concatenate([stem, bowl_top[1:], bowl[1:], bowl_back[1:], leg[1:]])


def letter_s():
    """From the right side of the lower bowl (leaving the base upwards), over the middle to the
    left, around the upper bowl and over its top to the upper right (the lower-left tail of
    the S is left out: the robot's base tangent points up)."""
    r = 0.5
    lower = arc((-r, 0.0), r, 0.0, np.pi / 2, 30)  # up, then heading left at the middle
    upper = arc((-r, 2 * r), r, -np.pi / 2, -np.pi / 2 - 1.25 * np.pi, 90)  # clockwise
    return np.concatenate([lower, upper[1:]])


def scaled(points, length):
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return points * (length / seg.sum())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write", action="store_true",
                        help="write the letters (without it: print what would be written)")
    parser.add_argument("--out", type=Path, default=OUT, help=f"folder (default {OUT.name})")
    args = parser.parse_args(argv)
    for name, pts in (("R", letter_r()), ("S", letter_s())):
        pts = scaled(pts, 4.0)
        if args.write:
            args.out.mkdir(parents=True, exist_ok=True)
            np.savetxt(args.out / f"{name}.csv", pts, delimiter=",", fmt="%.6f",
                       header="x,z  (m; planar stroke in the robot's x-z plane, starting at "
                              "the base)")
        print(name, pts.shape, "length", np.linalg.norm(np.diff(pts, axis=0), axis=1).sum(),
              f"written to {args.out / f'{name}.csv'}" if args.write else "(not written)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
