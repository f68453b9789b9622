"""What saved trees save and what fitting areas costs: for the bundled meshes, loading a saved
BVH against building it (bvhlab's default build, and Embree 3's medium build of the same mesh
as the peer), with the file's size, and the same for a specialised scene (two areas framing the
mesh, PAH local trees); and fit_areas on mixtures of plane, point and random rays
(two plane areas, two point areas, shadow rays from a light, random rays) of 10^5 and 10^6 rays.

    python bench/files_and_fitting.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table
from vs_embree import build_executable, framing_areas, median_seconds, run_case

import bvhlab


def files_table(repeats: int) -> Table:
    table = Table(title=f"Saved BVHs: load against build (one process, all threads, median of {repeats})")
    for col in ("mesh", "what", "triangles", "build ms", "Embree build ms", "save ms", "load ms", "MiB",
                "build/load"):
        table.add_column(col, justify="left" if col in ("mesh", "what") else "right")
    for name in ("suzanne", "bunny", "sponza"):
        mesh = bvhlab.load_mesh(bvhlab.scene_path(name))
        embree = run_case(mesh, bvhlab.rays.random_in_bounds(mesh.bounds, 1024, seed=1), 0, repeats)["build_embree_s"]
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "tree.bvh"
            build = median_seconds(lambda: bvhlab.build_bvh(mesh), repeats)
            bvh = bvhlab.build_bvh(mesh)
            save = median_seconds(lambda: bvh.save(path), repeats)
            load = median_seconds(lambda: bvhlab.load_bvh(path), repeats)
            table.add_row(name, f"BVH, width {bvh.width}", f"{mesh.triangle_count:,}", f"{build * 1e3:.1f}",
                          f"{embree * 1e3:.1f}", f"{save * 1e3:.1f}", f"{load * 1e3:.1f}",
                          f"{path.stat().st_size / 2**20:.1f}", f"{build / load:.1f}x")
            areas = list(framing_areas(mesh).values())
            build = median_seconds(lambda: bvhlab.Scene(mesh, areas), max(1, repeats // 2))
            scene = bvhlab.Scene(mesh, areas)
            save = median_seconds(lambda: scene.save(path), repeats)
            load = median_seconds(lambda: bvhlab.load_scene(path), repeats)
            table.add_row(name, "scene, 2 PAH areas", f"{mesh.triangle_count:,}", f"{build * 1e3:.1f}", "",
                          f"{save * 1e3:.1f}", f"{load * 1e3:.1f}", f"{path.stat().st_size / 2**20:.1f}",
                          f"{build / load:.1f}x")
    return table


def mixture(count: int, seed: int = 3) -> np.ndarray:
    """count rays around the bunny: 20% each from two plane and two point areas, 10% shadow
    rays from a light, 10% random."""
    rng = np.random.default_rng(seed)
    mesh = bvhlab.load_mesh(bvhlab.scene_path("bunny"))
    lo, hi = mesh.bounds.astype(np.float64)
    c, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    share = count // 10
    parts = []
    for k in range(4):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        up = (0, 1, 0) if abs(d[1]) < 0.9 else (1, 0, 0)
        area = (bvhlab.PlaneArea(center=c - d * size, direction=d, size=(0.8 * size, 0.6 * size), depth=2 * size, up=up)
                if k < 2 else bvhlab.PointArea(eye=c - 1.5 * size * d, direction=d, fov=(40, 30), near=0.2 * size,
                                               far=3 * size, up=up))
        parts.append(area.sample_rays(2 * share, seed=k))
    light = c + np.array([0.3, 1.0, 0.2]) * size
    targets = rng.uniform(lo, hi, (share, 3))
    parts.append(bvhlab.rays.make_rays(np.broadcast_to(light, targets.shape), targets - light, 0, 1))
    parts.append(bvhlab.rays.random_in_bounds(mesh.bounds, count - 9 * share, seed=4))
    return np.concatenate(parts), mesh.bounds


def fitting_table(repeats: int) -> Table:
    table = Table(title=f"fit_areas (sample 100,000; median of {repeats})")
    for col in ("rays", "areas found", "covered", "seconds"):
        table.add_column(col, justify="right")
    for count in (100_000, 1_000_000):
        rays, bounds = mixture(count)
        fitted = bvhlab.fit_areas(rays, bounds=bounds)
        seconds = median_seconds(lambda rays=rays, bounds=bounds: bvhlab.fit_areas(rays, bounds=bounds), repeats)
        table.add_row(f"{count:,}", str(len(fitted)), f"{(fitted.assignment >= 0).mean():.1%}", f"{seconds:.2f}")
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    console = Console(width=160)
    build_executable()
    console.print(files_table(args.repeats))
    console.print(fitting_table(args.repeats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
