"""Property tests: on random soups and rays the BVH answers exactly as brute force does."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import bvhlab
from bvhlab.rays import make_rays

coords = st.floats(-10, 10, allow_nan=False, width=32)


@st.composite
def soups(draw):
    n = draw(st.integers(1, 80))
    if draw(st.booleans()):
        vertices = draw(arrays(np.float32, (3 * n, 3), elements=coords))
    else:  # clustered, with shared vertices: meshes, not just soups
        base = draw(arrays(np.float32, (n + 2, 3), elements=st.floats(-2, 2, width=32)))
        vertices = np.concatenate([base, base * 0.5 + 1]).astype(np.float32)
    faces = draw(arrays(np.int64, (n, 3), elements=st.integers(0, len(vertices) - 1)))
    return bvhlab.Mesh(vertices, faces)


@st.composite
def ray_batches(draw, mesh):
    n = draw(st.integers(1, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    lo, hi = mesh.bounds.astype(np.float64)
    pad = (hi - lo) * 0.5 + 1
    origins = rng.uniform(lo - pad, hi + pad, (n, 3))
    # Half aimed at points of the triangles (hits likely), half in random directions.
    tri = mesh.vertices[mesh.faces[rng.integers(0, len(mesh.faces), n)]].astype(np.float64)
    w = rng.dirichlet([1, 1, 1], n)
    targets = np.einsum("ni,nij->nj", w, tri)
    dirs = np.where(rng.random((n, 1)) < 0.5, targets - origins, rng.normal(size=(n, 3)))
    dirs[np.all(dirs == 0, axis=1)] = [0, 0, 1]
    if draw(st.booleans()):  # axis-aligned directions: zero components in the slab test
        k = rng.integers(0, 3, n)
        dirs = np.eye(3)[k] * np.sign(rng.normal(size=(n, 1)))
    tmax = np.where(rng.random(n) < 0.3, rng.uniform(0, 3, n), np.inf)
    rays = make_rays(origins, dirs, tmin=0.0, tmax=np.inf)
    rays[:, 7] = tmax
    return rays


@settings(max_examples=300, deadline=None)
@given(data=st.data(), max_leaf=st.integers(1, 8), bins=st.integers(2, 40), width=st.sampled_from([2, 4, 8]),
       collapse_leaf=st.integers(1, 8), node_cost=st.floats(0, 16))
def test_every_mode_matches_brute_force(data, max_leaf, bins, width, collapse_leaf, node_cost):
    mesh = data.draw(soups())
    rays = data.draw(ray_batches(mesh))
    bvh = bvhlab.build_bvh(mesh, max_triangles_per_leaf=1, max_leaf_size=max_leaf, bins=bins, width=width,
                           collapse_leaf_size=collapse_leaf, collapse_node_cost=node_cost)
    assert bvh.width == width
    want, want_count = bvhlab.brute_force_intersect(mesh, rays, mode="all")
    closest = bvh.intersect(rays, mode="closest")
    np.testing.assert_array_equal(closest.t, want.t)
    np.testing.assert_array_equal(closest.prim, want.prim)  # ties go to the smaller index
    np.testing.assert_array_equal(closest.u, want.u)
    anyhit = bvh.intersect(rays, mode="any")
    np.testing.assert_array_equal(anyhit.hit, want.hit)
    assert np.all(anyhit.t[anyhit.hit] >= want.t[anyhit.hit])
    allhits = bvh.intersect(rays, mode="all", stats=True)
    np.testing.assert_array_equal(allhits.hit_count, want_count)
    np.testing.assert_array_equal(allhits.t, want.t)
    ref = bvhlab.brute_force_all_hits_stats(bvh, rays)
    np.testing.assert_array_equal(allhits.box_tests, ref[:, 0])
    np.testing.assert_array_equal(allhits.triangle_tests, ref[:, 1])
    np.testing.assert_array_equal(allhits.interior_visits, ref[:, 2])
    np.testing.assert_array_equal(allhits.leaf_visits, ref[:, 3])
    np.testing.assert_allclose(allhits.cost, bvh.c_box * ref[:, 0] + bvh.c_tri * ref[:, 1])


def moller_trumbore(mesh, rays, slack=0.0):
    """An independent float64 reference: nearest t per ray (inf on a miss). With slack > 0 the
    triangles and segments are widened by about that much, with slack < 0 shrunk."""
    tri = mesh.vertices[mesh.faces].astype(np.float64)
    o, d = rays[:, None, 0:3].astype(np.float64), rays[:, None, 4:7].astype(np.float64)
    e1, e2 = tri[None, :, 1] - tri[None, :, 0], tri[None, :, 2] - tri[None, :, 0]
    p = np.cross(d, e2)
    det = np.sum(e1 * p, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - tri[None, :, 0]
        u = np.sum(s * p, axis=-1) * inv
        q = np.cross(s, e1)
        v = np.sum(d * q, axis=-1) * inv
        t = np.sum(e2 * q, axis=-1) * inv
        margin = np.minimum(np.minimum(u, v), 1 - u - v)
        tmin, tmax = rays[:, None, 3], rays[:, None, 7]
        ok = (np.abs(det) > 1e-12) & (margin >= -slack) & (t >= tmin - slack * (1 + np.abs(tmin)))
        ok &= t <= tmax + slack * (1 + np.abs(np.where(np.isinf(tmax), 0, tmax)))
    return np.where(ok, t, np.inf).min(axis=1)


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_triangle_test_agrees_with_float64_reference(data):
    mesh = data.draw(soups())
    rays = data.draw(ray_batches(mesh))
    hits = bvhlab.build_bvh(mesh).intersect(rays)
    ref_t = moller_trumbore(mesh, rays)
    widened, shrunk = moller_trumbore(mesh, rays, 1e-4), moller_trumbore(mesh, rays, -1e-4)

    def near(a, b):
        return np.isclose(a, b, rtol=1e-3, atol=1e-4)

    # Where both hit, the same t; or the reference's nearest hit lies within rounding of an edge
    # (it goes when the triangles shrink: a ray through a vertex that no triangle of a closed
    # fan owns) and the hit found is no farther than the nearest that stays.
    both = hits.hit & np.isfinite(ref_t)
    edge = both & ~near(hits.t, ref_t)
    assert np.all(~near(shrunk[edge], ref_t[edge]) & (hits.t[edge] <= shrunk[edge] * (1 + 1e-3) + 1e-4))
    # Hit and miss may disagree only within rounding of an edge or of the segment's end.
    differ = hits.hit != np.isfinite(ref_t)
    assert np.all(np.isfinite(widened[differ & hits.hit]))
    assert not np.any(np.isfinite(shrunk[differ & ~hits.hit]))
