"""Rays aimed exactly at the vertices and along the shared edges of a closed mesh never miss."""

import numpy as np
import pytest
import trimesh

import bvhlab
from bvhlab.rays import make_rays


@pytest.fixture(scope="module")
def sphere():
    ico = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    return bvhlab.Mesh(ico.vertices, ico.faces)


def edge_points(mesh, fractions):
    edges = np.unique(np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    a, b = mesh.vertices[edges[:, 0]].astype(np.float64), mesh.vertices[edges[:, 1]].astype(np.float64)
    return np.concatenate([a + f * (b - a) for f in fractions])


WIDTHS = [2, 4, 8]


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (0.1, -0.05, 0.02)])
def test_rays_from_inside_through_vertices_and_edges(sphere, origin, width):
    bvh = bvhlab.build_bvh(sphere, width=width)
    targets = np.concatenate([sphere.vertices, edge_points(sphere, [0.5, 0.25, 0.125, 1 / 3])])
    rays = make_rays(np.asarray(origin, dtype=np.float32), targets - np.asarray(origin))
    hits = bvh.intersect(rays)
    assert hits.hit.all(), f"{(~hits.hit).sum()} of {len(rays)} rays slipped through"


@pytest.mark.parametrize("width", WIDTHS)
def test_rays_from_outside_through_vertices_and_edges(sphere, width):
    bvh = bvhlab.build_bvh(sphere, width=width)
    rng = np.random.default_rng(3)
    targets = np.concatenate([sphere.vertices, edge_points(sphere, [0.5, 0.3])]).astype(np.float64)
    # From far away towards each target: the segment crosses the sphere at least at the target.
    dirs = rng.normal(size=targets.shape)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs -= (np.abs(np.sum(dirs * targets, axis=1, keepdims=True)) + 0.5) * targets  # crossing inwards
    rays = make_rays(targets - 5 * dirs, dirs)
    hits = bvh.intersect(rays, mode="any")
    assert hits.hit.all(), f"{(~hits.hit).sum()} of {len(rays)} rays slipped through"


@pytest.mark.parametrize("width", WIDTHS)
def test_axis_aligned_rays_through_a_grid_of_shared_edges(width):
    # A 16 x 16 grid of unit squares, two triangles each: rays along -z through every grid line
    # and every vertex exactly.
    n = 16
    xs, ys = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
    v = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    mesh = bvhlab.Mesh(v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))
    g = np.linspace(0, n, 4 * n + 1)[1:-1]
    px, py = np.meshgrid(g, g)
    rays = make_rays(np.stack([px.ravel(), py.ravel(), np.ones(px.size)], 1), (0, 0, -1))
    assert bvhlab.build_bvh(mesh, width=width).intersect(rays).hit.all()
