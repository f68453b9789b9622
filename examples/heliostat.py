"""A heliostat field: mirrors around a tower aim the sun at a receiver. Sun rays (parallel: a
plane area) find the mirrors; each mirror point's reflection toward the receiver is checked
for blocking by the other mirrors, traced from the receiver (a point area's eye). fit_areas
finds the sun and the receiver.

    .venv/bin/python examples/heliostat.py [--rows 16] [--cols 16] [--rays 262144]
"""

import argparse
import sys

from timing import compare

from bvhlab import build_bvh
from bvhlab import workloads as W


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=16)
    parser.add_argument("--cols", type=int, default=16)
    parser.add_argument("--rays", type=int, default=262_144)
    args = parser.parse_args()
    mesh, receiver, sun, mirrors = W.heliostat_field(rows=args.rows, cols=args.cols)
    sun_rays = W.sun_area(mesh, sun).sample_rays(args.rays, seed=1)
    hits = build_bvh(mesh).intersect(sun_rays)
    block = W.blocking_rays(mesh, sun_rays, hits, receiver, mirrors)
    print(f"{args.rows} x {args.cols} mirrors: {(hits.hit & (hits.prim < mirrors)).mean():.1%} of the sun rays land on "
          f"a mirror; {build_bvh(mesh).intersect(block, 'any').hit.mean():.1%} of their reflections are blocked")
    same = compare(mesh, sun_rays, "closest", "sun rays")
    same &= compare(mesh, block, "any", "blocking rays from the receiver")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
