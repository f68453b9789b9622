"""The predicted closest- and any-hit cost (docs/visibility.md) against the measured one: for
the bundled bunny and Sponza and the areas that frame them (as bench/vs_embree.py's scene table
uses), the binary and 8-wide trees' Bvh.cost(area, query=...) from the area's visibility
(the traced model, and P_reach's sum for closest hits) against the mean cost of the area's own
rays; then the closest- and any-hit cost of SAH, the all-hits PAH and the trees built for each
query (build_bvh(query=...): the candidate the visibility predicts cheapest) over the triangles
the area's volume meets.

    python bench/closest_cost.py [--rays 200000] [--resolution 256]
"""

from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.table import Table
from vs_embree import framing_areas

import bvhlab

QUERIES = ("closest", "any")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rays", type=int, default=200_000)
    parser.add_argument("--resolution", type=int, default=256)
    args = parser.parse_args()
    console = Console(width=160)
    predicted = Table(title=f"Predicted over measured cost ({args.rays} rays, resolution {args.resolution})")
    for col in ("mesh", "area", "width", "closest measured", "traced", "reach", "any measured", "traced "):
        predicted.add_column(col, justify="left" if col in ("mesh", "area") else "right")
    builds = Table(title="Measured cost of builds over the area's triangles, over SAH's")
    for col in ("mesh", "area", "width", "query", "SAH", "all-hits PAH", "built for query", "kept", "build s"):
        builds.add_column(col, justify="left" if col in ("mesh", "area", "query", "kept") else "right")
    with console.status("closest- and any-hit costs") as status:
        for name in ("bunny", "sponza"):
            mesh = bvhlab.load_mesh(bvhlab.scene_path(name))
            for kind, area in framing_areas(mesh).items():
                status.update(f"{name}: {kind} area")
                vis = area.visibility(mesh, resolution=args.resolution)
                rays = area.sample_rays(args.rays, seed=3)
                tris = area.select_triangles(mesh)
                for width in (2, 8):
                    bvh = bvhlab.build_bvh(mesh, width=width)
                    cells = []
                    for query in QUERIES:
                        m = bvh.intersect(rays, mode=query, stats=True).cost.mean()
                        cells += [f"{m:.3f}", f"{bvh.cost(area=area, query=query, visibility=vis) / m:.3f}"]
                        if query == "closest":
                            cells.append(f"{bvh.cost(area=area, query=query, visibility=vis, model='reach') / m:.3f}")
                    predicted.add_row(name, kind, str(width), *cells)
                    sah = bvhlab.build_bvh(mesh, width=width, triangles=tris)
                    pah = bvhlab.build_bvh(mesh, width=width, triangles=tris, heuristic="pah", area=area)
                    for query in QUERIES:
                        start = time.perf_counter()
                        built = bvhlab.build_bvh(mesh, width=width, triangles=tris, heuristic="pah", area=area,
                                                 query=query, visibility_resolution=args.resolution)
                        seconds = time.perf_counter() - start
                        cost = {label: tree.intersect(rays, mode=query, stats=True).cost.mean()
                                for label, tree in (("sah", sah), ("pah", pah), ("built", built))}
                        builds.add_row(name, kind, str(width), query, f"{cost['sah']:.3f}",
                                       f"{cost['pah'] / cost['sah']:.3f}", f"{cost['built'] / cost['sah']:.3f}",
                                       built.query_build["kept"], f"{seconds:.2f}")
    console.print(predicted)
    console.print(builds)


if __name__ == "__main__":
    main()
