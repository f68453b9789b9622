"""bvhlab against Embree 3 (Debian's libembree-dev): build time and single-ray closest-hit
throughput on the same meshes and the same rays, with one thread and with all threads; and
bvhlab's PAH builds against its SAH builds of the same triangles.

    python bench/vs_embree.py [MESH ...] [--rays 262144] [--repeats 5]

With no meshes it uses the bundled Suzanne, Stanford bunny and Crytek Sponza. Prints a table
of medians and the bvhlab/Embree ratios (build: lower is better; Mrays/s: higher is better),
the number of rays whose hits differ from Embree's (hit/miss, or t beyond 1e-4 relative), and
how many of those bvhlab answers wrongly, settled by brute force over every triangle.

The second table times PAH + SPFH builds against SAH builds over the same triangles (those that
meet a plane and a point area framing each mesh), and gives both trees' predicted cost under
the area (the expected all-hits cost of its rays).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import bvhlab
from bvhlab import rays as R

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build" / "bench"
EXE = BUILD / "bench" / "bvhlab_vs_embree"


def build_executable() -> None:
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(BUILD), "-G", "Ninja", "-DBVHLAB_BUILD_BENCH=ON",
                    "-DBVHLAB_BUILD_TESTS=OFF", "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(BUILD), "--target", "bvhlab_vs_embree"], check=True,
                   stdout=subprocess.DEVNULL)


def ray_sets(mesh: bvhlab.Mesh, count: int) -> dict[str, np.ndarray]:
    side = int(round(np.sqrt(count)))
    bounds = mesh.bounds
    return {
        "ortho axis": R.orthographic(bounds, (0.0, 0.0, -1.0), (side, side)),
        "ortho oblique": R.orthographic(bounds, (-0.48, -0.6, -0.64), (side, side)),
        "perspective": R.camera_for(bounds, (side, side)),
        "random": R.random_in_bounds(bounds, side * side, seed=1),
    }


def run_case(mesh: bvhlab.Mesh, rays: np.ndarray, threads: int, repeats: int) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".bin", delete=False) as f:
        np.array([len(mesh.vertices), len(mesh.faces), len(rays)], dtype=np.uint64).tofile(f)
        mesh.vertices.tofile(f)
        mesh.faces.tofile(f)
        rays.tofile(f)
        path = f.name
    try:
        out = subprocess.run([str(EXE), path, str(threads), str(repeats)], check=True, capture_output=True, text=True)
    finally:
        os.unlink(path)
    result = json.loads(out.stdout)
    result["details"] = out.stderr.strip()
    return result


def framing_areas(mesh: bvhlab.Mesh) -> dict[str, bvhlab.InfluenceArea]:
    lo, hi = mesh.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    d = np.array([-0.48, -0.6, -0.64])
    return {
        "plane": bvhlab.PlaneArea(c - d * r * 1.1, d, size=(2 * r, 2 * r), depth=2.2 * r),
        "point": bvhlab.PointArea(c - d * 2.5 * r, d, fov=(50, 50), near=0.5 * r, far=5 * r),
    }


def pah_table(paths: list[Path], repeats: int, console: Console) -> Table:
    table = Table(title=f"PAH + SPFH against SAH builds of the same triangles (median of {repeats})")
    for col in ("mesh", "area", "tris", "threads", "SAH ms", "PAH ms", "PAH/SAH", "SAH tree cost", "PAH tree cost"):
        table.add_column(col, justify="left" if col in ("mesh", "area") else "right")
    with console.status("PAH builds") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            for name, area in framing_areas(mesh).items():
                tris = area.select_triangles(mesh)
                for threads in (1, os.cpu_count() or 1):
                    status.update(f"{path.name}: {name} area, {threads} thread(s)")
                    times = {}
                    for h in ("sah", "pah"):
                        runs = [bvhlab.build_bvh(mesh, heuristic=h, orientation="facing" if h == "pah" else "all",
                                                 area=area, triangles=tris, threads=threads) for _ in range(repeats)]
                        times[h] = (float(np.median([b.build_seconds for b in runs])), runs[0])
                    (ts, sah), (tp, pah) = times["sah"], times["pah"]
                    table.add_row(path.name, name, str(len(tris)), str(threads), f"{ts * 1e3:.1f}", f"{tp * 1e3:.1f}",
                                  f"{tp / ts:.2f}x", f"{sah.cost(area=area):.2f}", f"{pah.cost(area=area):.2f}")
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("meshes", nargs="*", help="mesh files (default: bundled suzanne, bunny, sponza)")
    parser.add_argument("--rays", type=int, default=262144, help="rays per set (a square grid)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement (the median is shown)")
    args = parser.parse_args()
    paths = [Path(p) for p in args.meshes] or [bvhlab.scene_path(n) for n in ("suzanne", "bunny", "sponza")]
    console = Console(width=200)
    if not EXE.exists():
        console.print("building the benchmark executable ...")
        build_executable()

    table = Table(title=f"bvhlab vs Embree 3 ({args.rays} rays per set, median of {args.repeats})")
    for col in ("mesh", "tris", "rays", "threads", "build ms bvhlab", "build ms Embree", "build ratio",
                "Mrays/s bvhlab", "Mrays/s Embree", "Mrays/s ratio", "hit %", "differ", "bvhlab wrong"):
        table.add_column(col, justify="right" if col not in ("mesh", "rays") else "left")
    worst = 0
    notes = []
    with console.status("running") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            for name, rays in ray_sets(mesh, args.rays).items():
                for threads in (1, os.cpu_count() or 1):
                    status.update(f"{path.name}: {name}, {threads} thread(s)")
                    r = run_case(mesh, rays, threads, args.repeats)
                    ours, theirs = r["rays"] / r["trace_bvhlab_s"] / 1e6, r["rays"] / r["trace_embree_s"] / 1e6
                    worst = max(worst, r["wrong"])
                    if r["details"] and threads == 1:
                        notes += [f"{path.name}, {name}: {line}" for line in r["details"].splitlines()]
                    table.add_row(
                        path.name, str(mesh.triangle_count), name, str(threads),
                        f"{r['build_bvhlab_s'] * 1e3:.1f}", f"{r['build_embree_s'] * 1e3:.1f}",
                        f"{r['build_bvhlab_s'] / r['build_embree_s']:.2f}x",
                        f"{ours:.2f}", f"{theirs:.2f}", f"{ours / theirs:.2f}x",
                        f"{100 * r['hits'] / r['rays']:.1f}", str(r["differ"]), str(r["wrong"]),
                    )
    console.print(table)
    for line in notes:
        console.print(line, soft_wrap=True)
    console.print("build ratio: bvhlab time / Embree time (lower is better); Mrays/s ratio: bvhlab / Embree.")
    console.print(pah_table(paths, args.repeats, console))
    return 1 if worst else 0


if __name__ == "__main__":
    sys.exit(main())
