"""What a checked spec describes, made: meshes (files, transformed, joined from parts),
generated scenes (the paper's random soups, a room) and each case's rays."""

from __future__ import annotations

import numpy as np

from .. import rays as casters
from ..errors import ParameterError
from ..mesh import Mesh, load_mesh
from ..paper import paper_random_triangles, paper_rays


def rotation_matrix(degrees) -> np.ndarray:
    """X, then Y, then Z rotation (degrees)."""
    rx, ry, rz = np.radians(degrees)
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return z @ y @ x


def make_mesh(spec: dict, name: str) -> Mesh:
    if "parts" in spec:
        parts = [generate(p, name) if "kind" in p else make_mesh(p, name) for p in spec["parts"]]
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
        return Mesh(np.concatenate([p.vertices for p in parts]),
                    np.concatenate([p.faces.astype(np.int64) + o for p, o in zip(parts, offsets, strict=True)]),
                    name=name)
    mesh = load_mesh(spec["path"])
    v = mesh.vertices.astype(np.float64) * np.asarray(spec["scale"])
    v = v @ rotation_matrix(spec["rotation"]).T + np.asarray(spec["translation"])
    return Mesh(v, mesh.faces, name=name)


def room(spec: dict, name: str) -> Mesh:
    """The floor and four walls of the box `region` (no ceiling), two triangles each."""
    (x0, y0, z0), (x1, y1, z1) = spec["region"]
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1],
                  [x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]])
    quads = [(0, 1, 2, 3), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    faces = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return Mesh(v, np.array(faces), name=name)


def generate(spec: dict, name: str, paper: bool = False) -> Mesh:
    """A generated scene; with `paper` (paper_random_scenes) a random soup is the original's,
    drawn from std::mt19937(paper_seed) after paper_skip triangles."""
    return room(spec, name) if spec["kind"] == "room" else random_triangles(spec, name, paper)


def random_triangles(spec: dict, name: str, paper: bool = False) -> Mesh:
    """The paper's Random100/Random1000 construction: v0 uniform in the region, v1 = v0 + U[-e, e]^3,
    v2 = v1 + U[-e, e]^3 (chained offsets), from numpy's generator, or with `paper` the
    original's std::mt19937 stream (bvhlab.paper.paper_random_triangles)."""
    n, e = spec["count"], spec["edge"]
    if paper:
        tris = paper_random_triangles(n, spec["paper_seed"], spec["paper_skip"], spec["region"], e)
        return Mesh(tris.reshape(-1, 3), np.arange(3 * n).reshape(n, 3), name=name)
    rng = np.random.default_rng(spec["seed"])
    v0 = rng.uniform(spec["region"][0], spec["region"][1], (n, 3))
    v1 = v0 + rng.uniform(-e, e, (n, 3))
    v2 = v1 + rng.uniform(-e, e, (n, 3))
    return Mesh(np.stack([v0, v1, v2], axis=1).reshape(-1, 3), np.arange(3 * n).reshape(n, 3), name=name)


def make_rays(spec: dict, area, mesh: Mesh, paper: bool = False) -> np.ndarray:
    """The rays of a case's caster; with `paper` (paper_rays) an area caster is the original's
    (bvhlab.paper.paper_rays, seeded with the case's seed; jitter is not the original's)."""
    if spec["kind"] == "area":
        if paper:
            if spec["jitter_deg"] > 0:
                raise ParameterError("paper_rays: the original's caster has no jitter (set jitter_deg = 0)")
            return paper_rays(area, spec["count"], spec["seed"])
        return area.sample_rays(spec["count"], seed=spec["seed"], jitter_deg=spec["jitter_deg"])
    if spec["kind"] == "file":
        return casters.load_rays(spec["file"])
    if spec["kind"] == "random":
        return casters.random_in_bounds(mesh.bounds, spec["count"], seed=spec["seed"])
    return casters.perspective(spec["eye"], spec["target"], spec["fov"], tuple(spec["resolution"]), up=spec["up"])
