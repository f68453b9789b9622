"""Wide trees (width 4 and 8): the cost model predicts their measured cost, the build is the
same for any thread count, and the width reaches every entry point."""

import numpy as np
import pytest

import bvhlab
from bvhlab.rays import make_rays


@pytest.fixture(scope="module")
def bunny():
    return bvhlab.load_mesh(bvhlab.scene_path("bunny"))


def random_lines_through(lo, hi, n, seed):
    """Isotropic uniform random lines that meet the box [lo, hi], as rays starting far outside
    it: the distribution under which SA(box) / SA(root) is the probability of meeting a box."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    out = []
    while sum(len(o) for o in out) < n:
        d = rng.normal(size=(4 * n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        # A uniform point on the disc of radius r through the centre, perpendicular to d.
        u = np.cross(d, rng.normal(size=(4 * n, 3)))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        p = c + u * (r * np.sqrt(rng.random((4 * n, 1))))
        o = p - 4 * r * d
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - o) / d, (hi - o) / d
        near = np.nanmax(np.minimum(t0, t1), axis=1)
        far = np.nanmin(np.maximum(t0, t1), axis=1)
        keep = near <= far  # the line meets the box
        out.append(make_rays(o[keep], d[keep]))
    return np.concatenate(out)[:n]


@pytest.mark.parametrize("width", [2, 4, 8])
def test_sah_predicts_the_all_hits_cost_of_random_lines(bunny, width):
    bvh = bvhlab.build_bvh(bunny, width=width)
    lo, hi = bunny.bounds
    rays = random_lines_through(lo, hi, 100_000, seed=width)
    cost = bvh.intersect(rays, mode="all", stats=True).cost
    assert abs(cost.mean() - bvh.cost()) < 4 * cost.std() / np.sqrt(len(cost)), (cost.mean(), bvh.cost())


@pytest.mark.parametrize("width", [4, 8])
def test_wide_cost_counts_children_of_the_traced_tree(bunny, width):
    bvh = bvhlab.build_bvh(bunny, width=width)
    assert bvh.width == width
    assert bvh.traced_node_count < bvh.node_count
    assert bvh.cost(tree="binary") == pytest.approx(bvhlab.build_bvh(bunny, width=2).cost())
    rays = bvhlab.rays.camera_for(bunny.bounds, (64, 64))
    hits = bvh.intersect(rays, mode="all", stats=True)
    np.testing.assert_array_equal(hits.box_tests, bvhlab.brute_force_all_hits_stats(bvh, rays)[:, 0])


@pytest.mark.parametrize("width", [4, 8])
def test_same_tree_for_any_thread_count(bunny, width):
    one = bvhlab.build_bvh(bunny, width=width, threads=1)
    two = bvhlab.build_bvh(bunny, width=width, threads=2)
    assert one.traced_node_count == two.traced_node_count
    rays = bvhlab.rays.random_in_bounds(bunny.bounds, 5000, seed=4)
    a, b = one.intersect(rays, mode="all", stats=True), two.intersect(rays, mode="all", stats=True)
    for field in ("t", "prim", "u", "v", "box_tests", "triangle_tests", "interior_visits", "leaf_visits"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_every_width_answers_alike(bunny):
    rays = np.concatenate([bvhlab.rays.camera_for(bunny.bounds, (48, 48)),
                           bvhlab.rays.random_in_bounds(bunny.bounds, 3000, seed=2)])
    want = bvhlab.build_bvh(bunny, width=2).intersect(rays)
    for width in (4, 8):
        got = bvhlab.build_bvh(bunny, width=width).intersect(rays, threads=2)
        for field in ("t", "prim", "u", "v"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))


def test_default_width_and_bad_widths(bunny):
    assert bvhlab.build_bvh(bunny).width == bvhlab.DEFAULT_WIDTH
    assert bvhlab.DEFAULT_WIDTH in (4, 8)
    for bad in (3, 16, 0, True, "8"):
        with pytest.raises((ValueError, TypeError), match="width"):
            bvhlab.build_bvh(bunny, width=bad)
    with pytest.raises(ValueError, match="collapse_node_cost"):
        bvhlab.build_bvh(bunny, collapse_node_cost=-1.0)
    with pytest.raises(ValueError, match="collapse_leaf_size"):
        bvhlab.build_bvh(bunny, collapse_leaf_size=0)


def test_scene_width_reaches_both_trees(bunny):
    lo, hi = bunny.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    area = bvhlab.PlaneArea(c + np.array([0, 0, 1.1 * r]), (0, 0, -1), size=(2 * r, 2 * r), depth=2.2 * r)
    rays = area.sample_rays(5000, seed=1)
    want = bvhlab.build_bvh(bunny, width=2).intersect(rays)
    for width in (2, 4, 8):
        scene = bvhlab.Scene(bunny, [area], width=width)
        assert scene.local_bvh(0).width == width and scene.global_bvh.width == width
        hits = scene.trace(rays)
        np.testing.assert_array_equal(hits.t, want.t)
        np.testing.assert_array_equal(hits.prim, want.prim)
    mixed = bvhlab.Scene(bunny, [area], width=8, local=dict(width=4))
    assert mixed.local_bvh(0).width == 4 and mixed.global_bvh.width == 8
