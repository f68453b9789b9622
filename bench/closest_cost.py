"""The predicted closest-hit cost (docs/visibility.md) against the measured one: for the bundled
bunny and Sponza and the areas that frame them (as bench/vs_embree.py's scene table uses), the
binary and 8-wide trees' Bvh.cost(area, query="closest") from the area's visibility against the
mean closest-hit cost of the area's own rays, and the all-hits prediction beside them; then the
closest-hit cost of SAH, all-hits PAH and a build on P_reach (heuristic="custom",
probability=visibility) over the triangles the area's volume meets.

    python bench/closest_cost.py [--rays 200000] [--resolution 256]
"""

from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.table import Table
from vs_embree import framing_areas

import bvhlab


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rays", type=int, default=200_000)
    parser.add_argument("--resolution", type=int, default=256)
    args = parser.parse_args()
    console = Console()
    predicted = Table(title=f"Predicted against measured closest-hit cost ({args.rays} rays, resolution "
                            f"{args.resolution})")
    for col in ("mesh", "area", "width", "predicted", "measured", "predicted/measured", "all-hits predicted"):
        predicted.add_column(col, justify="left" if col in ("mesh", "area") else "right")
    builds = Table(title="Closest-hit cost of builds over the area's triangles (measured)")
    for col in ("mesh", "area", "width", "SAH", "PAH", "P_reach", "P_reach/SAH", "P_reach build s"):
        builds.add_column(col, justify="left" if col in ("mesh", "area") else "right")
    with console.status("closest-hit costs") as status:
        for name in ("bunny", "sponza"):
            mesh = bvhlab.load_mesh(bvhlab.scene_path(name))
            for kind, area in framing_areas(mesh).items():
                status.update(f"{name}: {kind} area")
                vis = area.visibility(mesh, resolution=args.resolution)
                rays = area.sample_rays(args.rays, seed=3)
                tris = area.select_triangles(mesh)
                for width in (2, 8):
                    bvh = bvhlab.build_bvh(mesh, width=width)
                    p = bvh.cost(area=area, query="closest", visibility=vis)
                    m = bvh.intersect(rays, mode="closest", stats=True).cost.mean()
                    predicted.add_row(name, kind, str(width), f"{p:.3f}", f"{m:.3f}", f"{p / m:.3f}",
                                      f"{bvh.cost(area=area):.3f}")
                    cost = {}
                    for label, kw in (("sah", {}), ("pah", dict(heuristic="pah", area=area)),
                                      ("reach", dict(heuristic="custom", probability=vis))):
                        start = time.perf_counter()
                        tree = bvhlab.build_bvh(mesh, width=width, triangles=tris, **kw)
                        seconds = time.perf_counter() - start
                        cost[label] = tree.intersect(rays, mode="closest", stats=True).cost.mean()
                    builds.add_row(name, kind, str(width), f"{cost['sah']:.3f}", f"{cost['pah']:.3f}",
                                   f"{cost['reach']:.3f}", f"{cost['reach'] / cost['sah']:.3f}", f"{seconds:.2f}")
    console.print(predicted)
    console.print(builds)


if __name__ == "__main__":
    main()
