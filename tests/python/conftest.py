import numpy as np
import pytest

import bvhlab


@pytest.fixture(scope="session")
def suzanne():
    return bvhlab.load_mesh(bvhlab.scene_path("suzanne"))


@pytest.fixture(scope="session")
def bunny():
    return bvhlab.load_mesh(bvhlab.scene_path("bunny"))


def quad_mesh():
    """Two triangles sharing the diagonal of the unit square in z = 0."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    return bvhlab.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))


def mixed_mesh(seed=3, small=2500, large=40):
    """Many small triangles and a few large ones (as in an architectural scene): a binned
    build leaves room for moves."""
    rng = np.random.default_rng(seed)
    corners = rng.uniform(0, 10, (small + large, 1, 3))
    size = np.r_[np.full(small, 0.3), np.full(large, 6.0)][:, None, None]
    tris = corners + rng.uniform(-1, 1, (small + large, 3, 3)) * size
    return bvhlab.Mesh(tris.reshape(-1, 3), np.arange(3 * (small + large)).reshape(-1, 3), name="mixed")


def assert_brute_force_answers(bvh, mesh, rays):
    """Closest, any and all hits (with each ray's count of hit triangles) as brute force gives them."""
    for mode in ("closest", "any", "all"):
        want, count = bvhlab.brute_force_intersect(mesh, rays, mode="closest" if mode == "any" else mode)
        got = bvh.intersect(rays, mode=mode)
        assert np.array_equal(got.hit, want.hit), mode
        if mode != "any":
            assert np.array_equal(got.prim, want.prim) and np.array_equal(got.t, want.t), mode
        if mode == "all":
            assert np.array_equal(got.hit_count, count), "each triangle hit counts once"
