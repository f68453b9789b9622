"""Build invariants, seen from Python through the node array."""

import numpy as np
import pytest

import bvhlab


def walk(nodes):
    """(index, parent) pairs of every node reachable from the root."""
    out, stack = [], [(0, -1)]
    while stack:
        i, parent = stack.pop()
        out.append((i, parent))
        if nodes["count"][i] == 0:
            stack += [(nodes["first"][i], i), (nodes["first"][i] + 1, i)]
    return out


@pytest.mark.parametrize("params", [{}, {"max_triangles_per_leaf": 2, "always_split": True},
                                    {"bins": 4, "max_leaf_size": 16}])
def test_invariants(bunny, params):
    bvh = bvhlab.build_bvh(bunny, **params)
    nodes, prims = bvh.nodes(), bvh.prim_ids()
    visited = walk(nodes)
    assert len(visited) == bvh.node_count
    leaves = [i for i, _ in visited if nodes["count"][i] > 0]
    assert len(leaves) == bvh.leaf_count
    # Every primitive in exactly one leaf.
    slots = np.concatenate([np.arange(nodes["first"][i], nodes["first"][i] + nodes["count"][i]) for i in leaves])
    assert np.array_equal(np.sort(slots), np.arange(bvh.triangle_count))
    assert np.array_equal(np.sort(prims), np.arange(bunny.triangle_count))
    # Child boxes inside parents; leaf boxes hold their triangles.
    for i, parent in visited:
        if parent >= 0:
            assert np.all(nodes["lo"][i] >= nodes["lo"][parent]) and np.all(nodes["hi"][i] <= nodes["hi"][parent])
    tri = bunny.vertices[bunny.faces[prims]]
    for i in leaves[::50]:
        f, c = nodes["first"][i], nodes["count"][i]
        assert np.all(tri[f:f + c].min(axis=(0, 1)) >= nodes["lo"][i])
        assert np.all(tri[f:f + c].max(axis=(0, 1)) <= nodes["hi"][i])
    assert bvh.depth <= 96


def test_same_tree_for_one_and_two_threads(bunny):
    a = bvhlab.build_bvh(bunny, threads=1, parallel_threshold=512)
    b = bvhlab.build_bvh(bunny, threads=2, parallel_threshold=512)
    assert a.nodes().tobytes() == b.nodes().tobytes()
    assert np.array_equal(a.prim_ids(), b.prim_ids())


def test_counts_and_cost(suzanne):
    bvh = bvhlab.build_bvh(suzanne)
    assert bvh.node_count == 2 * bvh.leaf_count - 1
    assert bvh.cost() > 0
    forced = bvhlab.build_bvh(suzanne, max_triangles_per_leaf=1, max_leaf_size=1)
    assert bvh.cost() <= forced.cost() * 1.0001
    assert bvhlab.build_bvh(suzanne, c_box=1.0, c_tri=1.0).cost() != bvh.cost()


def test_sah_cost_is_mean_all_hits_cost_of_isotropic_outside_rays(suzanne):
    # SAH is the expected all-hits cost of rays uniform over the lines that meet the root box
    # (Cauchy-Crofton): a check of the prediction against measured counters.
    bvh = bvhlab.build_bvh(suzanne)
    lo, hi = bvh.nodes()["lo"][0].astype(np.float64), bvh.nodes()["hi"][0].astype(np.float64)
    rng = np.random.default_rng(0)
    center, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2 * 1.01
    n = 200_000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # Uniform random lines through the bounding sphere: a direction, then a point of the disc.
    a = np.cross(d, [0.577, 0.577, 0.577])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(d, a)
    r, phi = radius * np.sqrt(rng.random(n)), 2 * np.pi * rng.random(n)
    origins = center + (r * np.cos(phi))[:, None] * a + (r * np.sin(phi))[:, None] * b - 2 * radius * d
    hits = bvh.intersect(bvhlab.rays.make_rays(origins, d), mode="all", stats=True)
    entered = hits.box_tests > 1
    measured = hits.cost[entered].mean()
    stderr = hits.cost[entered].std() / np.sqrt(entered.sum())
    assert abs(measured - bvh.cost()) < 4 * stderr + 1e-3 * bvh.cost(), (measured, bvh.cost())
