"""Two workloads whose rays are partly predictable, as generators of scenes and rays:

- shadow rays: a camera's picture of a mesh lit by point lights, where every shaded point asks
  each light whether it is seen; a shadow ray is the segment from the light to the point (it
  starts at the light, so a light is a point area's eye), traced with any hit;
- a heliostat field: tilted mirrors around a tower that aim the sun at a receiver on top; sun
  rays (parallel: a plane area) find the mirrors, and each mirror point's segment to the
  receiver is checked for blocking by the other mirrors (traced from the receiver: a point area).

`examples/shadows.py` and `examples/heliostat.py` run them; `bench/vs_embree.py` times them
against Embree.
"""

from __future__ import annotations

import numpy as np

from . import rays as R
from .area import PlaneArea
from .mesh import Mesh

SHADOW_GAP = 1e-3  # a shadow segment stops this share short of its point, off the point's own surface


def shadow_rays(lights, points: np.ndarray) -> np.ndarray:
    """(len(lights) * n, 8) segments from each light (light-major) to each point."""
    lights = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    parts = [R.make_rays(np.broadcast_to(light, points.shape), points - light, 0.0, 1.0 - SHADOW_GAP)
             for light in lights]
    return np.concatenate(parts) if parts else np.zeros((0, 8), dtype=np.float32)


def face_normals(mesh: Mesh, prims: np.ndarray) -> np.ndarray:
    v = mesh.vertices.astype(np.float64)[mesh.faces[prims]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def shade(mesh: Mesh, camera: np.ndarray, hits, lights, lit: np.ndarray, resolution) -> np.ndarray:
    """A grey picture (height, width) uint8: ambient plus, per light that sees the point (`lit`:
    (lights, hit pixels) booleans), the cosine of its incidence on the two-sided surface."""
    width, height = resolution
    image = np.zeros(width * height)
    found = np.flatnonzero(hits.hit)
    p = camera[found, :3].astype(np.float64) + hits.t[found, None] * camera[found, 4:7].astype(np.float64)
    n = face_normals(mesh, hits.prim[found])
    value = np.full(len(found), 0.15)
    for k, light in enumerate(np.asarray(lights, dtype=np.float64).reshape(-1, 3)):
        to_light = light - p
        to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
        value += 0.85 / max(len(lit), 1) * np.abs((n * to_light).sum(axis=1)) * lit[k]
    image[found] = value
    return (np.clip(image, 0, 1) * 255).astype(np.uint8).reshape(height, width)


def shadow_workload(mesh: Mesh, lights, resolution=(320, 240)):
    """The camera's rays and closest hits (through `mesh`'s SAH BVH), the hit points and their
    shadow rays: (camera rays, hits, shadow rays)."""
    from .bvh import build_bvh

    camera = R.camera_for(mesh.bounds, resolution)
    hits = build_bvh(mesh).intersect(camera)
    found = np.flatnonzero(hits.hit)
    points = camera[found, :3].astype(np.float64) + hits.t[found, None] * camera[found, 4:7].astype(np.float64)
    return camera, hits, shadow_rays(lights, points)


def default_lights(mesh: Mesh) -> np.ndarray:
    """Two point lights above and beside the mesh."""
    lo, hi = mesh.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2
    return np.array([c + r * np.array([0.8, 1.6, 1.2]), c + r * np.array([-1.4, 1.1, 0.6])])


def _quad(centre, normal, size, up_hint=(0.0, 1.0, 0.0)):
    n = normal / np.linalg.norm(normal)
    u = np.cross(up_hint, n)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross((1.0, 0.0, 0.0), n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    w, h = size[0] / 2, size[1] / 2
    return [centre - w * u - h * v, centre + w * u - h * v, centre + w * u + h * v, centre - w * u + h * v]


def _box(lo, hi):
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    corners = [np.where([i & 1, i & 2, i & 4], hi, lo) for i in range(8)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return corners, quads


def heliostat_field(rows: int = 16, cols: int = 16, spacing: float = 3.0, mirror=(2.4, 1.8),
                    tower_height: float = 30.0, receiver_size: float = 3.0, sun=(-0.3, -0.8, -0.5)):
    """A field of rows x cols mirrors on a grid (y up) south of a tower, each tilted to reflect
    the sun (travelling along `sun`) onto the receiver, a cube on top of the tower. Returns
    (mesh, receiver centre, unit sun direction, number of mirror triangles: they come first)."""
    sun = np.asarray(sun, dtype=np.float64)
    sun /= np.linalg.norm(sun)
    receiver = np.array([0.0, tower_height, 0.0])
    vertices, faces = [], []

    def add(corners, quads):
        base = len(vertices)
        vertices.extend(corners)
        for a, b, c, d in quads:
            faces.extend([(base + a, base + b, base + c), (base + a, base + c, base + d)])

    for i in range(rows):
        for j in range(cols):
            centre = np.array([(j - (cols - 1) / 2) * spacing, 1.5, 6.0 + i * spacing])
            to_receiver = (receiver - centre) / np.linalg.norm(receiver - centre)
            normal = to_receiver - sun  # the bisector of the way to the sun and the way to the receiver
            add(_quad(centre, normal, mirror), [(0, 1, 2, 3)])
    mirrors = len(faces)
    add(*_box((-1.0, 0.0, -1.0), (1.0, tower_height - receiver_size / 2, 1.0)))
    half = receiver_size / 2
    add(*_box(receiver - half, receiver + half))
    return Mesh(np.array(vertices), np.array(faces), name="heliostat-field"), receiver, sun, mirrors


def sun_area(mesh: Mesh, sun) -> PlaneArea:
    """The plane area of the sun's rays over the mesh: a rectangle across the sun direction
    that covers the mesh's shadow, before it, as deep as the mesh."""
    sun = np.asarray(sun, dtype=np.float64) / np.linalg.norm(sun)
    up = (0.0, 1.0, 0.0) if abs(sun[1]) < 0.9 else (1.0, 0.0, 0.0)
    f = PlaneArea(center=(0, 0, 0), direction=sun, size=(1, 1), depth=1, up=up).frame
    lo, hi = mesh.bounds.astype(np.float64)
    corners = np.array(_box(lo, hi)[0])
    x, y, z = corners @ f["right"], corners @ f["up"], corners @ f["forward"]
    margin = 1e-3 * float(np.linalg.norm(hi - lo))
    centre = ((x.max() + x.min()) / 2 * f["right"] + (y.max() + y.min()) / 2 * f["up"]
              + (z.min() - margin) * f["forward"])
    return PlaneArea(center=centre, direction=sun, size=(np.ptp(x) + 2 * margin, np.ptp(y) + 2 * margin),
                     depth=np.ptp(z) + 2 * margin, up=up)


def blocking_rays(mesh: Mesh, sun_rays: np.ndarray, hits, receiver, mirrors: int) -> np.ndarray:
    """For each sun ray that lands on a mirror, the segment from the receiver's centre to the
    point (the reflected ray, traced backwards), from the receiver's surface to just short of
    the mirror: any hit on it means another mirror (or the tower) blocks the reflection."""
    on_mirror = np.flatnonzero(hits.hit & (hits.prim < mirrors))
    p = sun_rays[on_mirror, :3].astype(np.float64) + hits.t[on_mirror, None] * sun_rays[on_mirror, 4:7]
    receiver = np.asarray(receiver, dtype=np.float64)
    d = p - receiver
    length = np.linalg.norm(d, axis=1)
    half = np.abs(mesh.vertices[-8:] - receiver).max()  # the receiver cube's corners come last
    rays = R.make_rays(np.broadcast_to(receiver, d.shape), d, 0.0, 1.0 - SHADOW_GAP)
    rays[:, 3] = np.minimum(np.sqrt(3) * half / length * 1.001, 0.5)  # start past the receiver's faces
    return rays
