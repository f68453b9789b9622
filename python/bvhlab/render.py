"""Pictures of what rays hit: shading by surface normal or by depth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bvh import Hits
from .mesh import Mesh

BACKGROUND = np.array([24, 26, 32], dtype=np.uint8)


def face_normals(mesh: Mesh, prims: np.ndarray) -> np.ndarray:
    """Unit geometric normals of the given faces."""
    tri = mesh.vertices[mesh.faces[prims]].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def shade(mesh: Mesh, rays: np.ndarray, hits: Hits, resolution: tuple[int, int], by: str = "normal") -> np.ndarray:
    """An (h, w, 3) uint8 image of a camera's hits, rays in row order from the top left."""
    w, h = resolution
    if len(hits) != w * h:
        raise ValueError(f"{len(hits)} hits do not fill a {w}x{h} image")
    image = np.tile(BACKGROUND, (w * h, 1)).astype(np.float64)
    hit = hits.hit
    if hit.any():
        if by == "normal":
            n = face_normals(mesh, hits.prim[hit])
            d = rays[hit, 4:7].astype(np.float64)
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            facing = np.abs(np.sum(n * d, axis=1, keepdims=True))
            n *= np.where(np.sum(n * d, axis=1, keepdims=True) > 0, -1.0, 1.0)  # towards the viewer
            image[hit] = (0.25 + 0.75 * facing) * (n * 0.5 + 0.5) * 255
        elif by == "depth":
            t = hits.t[hit].astype(np.float64)
            near, far = t.min(), t.max()
            g = 1.0 - (t - near) / max(far - near, 1e-30)
            image[hit] = (0.15 + 0.85 * g[:, None]) * np.array([255.0, 214.0, 160.0])
        else:
            raise ValueError(f"unknown shading '{by}' (expected 'normal' or 'depth')")
    return np.clip(image, 0, 255).astype(np.uint8).reshape(h, w, 3)


def write_png(image: np.ndarray, path: str | Path) -> Path:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path
