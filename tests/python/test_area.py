"""Influence areas: exact probabilities against Monte Carlo, closed forms, selection, errors."""

import numpy as np
import pytest

import bvhlab

N = 1_000_000


def segment_meets_boxes(rays, lo, hi):
    """(k,) share of the rays whose segment meets each box: an independent float64 slab test."""
    o, d = rays[:, 0:3].astype(np.float64), rays[:, 4:7].astype(np.float64)
    tmin, tmax = rays[:, 3].astype(np.float64), rays[:, 7].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
    shares = []
    for a, b in zip(lo, hi, strict=True):
        with np.errstate(invalid="ignore"):
            t0, t1 = (a - o) * inv, (b - o) * inv
            near = np.nanmax(np.minimum(t0, t1), axis=1)
            far = np.nanmin(np.maximum(t0, t1), axis=1)
        shares.append(np.mean(np.maximum(near, tmin) <= np.minimum(far, tmax)))
    return np.array(shares)


def random_boxes(area, rng, count=24):
    """Boxes inside, straddling and outside the volume, behind the start, around the eye."""
    corners = area.corners
    f = area.frame
    lo_v, hi_v = corners.min(axis=0), corners.max(axis=0)
    span = hi_v - lo_v
    boxes = []
    for i in range(count):
        kind = i % 4
        if kind == 0:  # around a point inside the volume
            w = rng.dirichlet(np.ones(8))
            c = w @ corners
            e = span * rng.uniform(0.01, 0.15, 3)
        elif kind == 1:  # straddling: around a corner or a face
            c = corners[rng.integers(0, 8)] + span * rng.normal(0, 0.05, 3)
            e = span * rng.uniform(0.05, 0.4, 3)
        elif kind == 2:  # behind the rectangle / the eye side, or outside
            back = f["forward"] * np.linalg.norm(span) * rng.uniform(0.02, 0.3)
            c = f["origin"] - back + span * rng.normal(0, 0.1, 3)
            e = span * rng.uniform(0.05, 0.3, 3)
        else:  # around the eye / the rectangle's centre, reaching into the volume
            c = f["origin"] + span * rng.normal(0, 0.1, 3)
            e = span * rng.uniform(0.05, 0.3, 3)
        boxes.append((c - e, c + e))
    lo, hi = np.array(boxes).transpose(1, 0, 2)
    return lo.astype(np.float32), hi.astype(np.float32)


def random_direction(rng):
    d = rng.normal(size=3)
    return d / np.linalg.norm(d)


AREAS = {
    "plane": lambda rng: bvhlab.PlaneArea(rng.normal(size=3), random_direction(rng), size=rng.uniform(1, 4, 2),
                                          depth=rng.uniform(3, 10)),
    "plane-axis": lambda rng: bvhlab.PlaneArea((0.5, 0.2, -3), (0, 0, 1), size=(3, 2), depth=8),
    "image": lambda rng: bvhlab.PointArea(rng.normal(size=3), random_direction(rng), fov=rng.uniform(20, 120, 2),
                                          near=rng.uniform(0.2, 1), far=rng.uniform(4, 8), distribution="image"),
    "solid_angle": lambda rng: bvhlab.PointArea(rng.normal(size=3), random_direction(rng), fov=rng.uniform(20, 120, 2),
                                                near=rng.uniform(0.2, 1), far=rng.uniform(4, 8),
                                                distribution="solid_angle"),
    "angles": lambda rng: bvhlab.PointArea(rng.normal(size=3), random_direction(rng), fov=rng.uniform(20, 120, 2),
                                           near=rng.uniform(0.2, 1), far=rng.uniform(4, 8), distribution="angles"),
}


@pytest.mark.parametrize("name", list(AREAS))
@pytest.mark.parametrize("seed", [1, 2])
def test_probability_matches_monte_carlo(name, seed):
    rng = np.random.default_rng(seed)
    area = AREAS[name](rng)
    rays = area.sample_rays(N, seed=seed)
    lo, hi = random_boxes(area, rng)
    exact = area.probability(lo, hi)
    measured = segment_meets_boxes(rays, lo, hi)
    sigma = np.sqrt(np.maximum(exact * (1 - exact), 1e-12) / N)
    bad = np.abs(measured - exact) > 4 * sigma + 1e-6
    assert not bad.any(), list(zip(exact[bad], measured[bad], strict=True))
    assert (exact > 0).sum() >= 8 and (exact == 0).sum() >= 1  # the boxes covered both cases


@pytest.mark.parametrize("name", list(AREAS))
def test_sampled_rays_stay_in_the_volume(name):
    area = AREAS[name](np.random.default_rng(5))
    rays = area.sample_rays(20000, seed=3)
    for s in (0.001, 0.5, 0.999):
        p = rays[:, 0:3] + rays[:, 4:7] * (rays[:, 7:8] * s)
        planes = area.planes
        margin = p.astype(np.float64) @ planes[:, :3].T - planes[:, 3]
        assert margin.max() < 1e-4 * (1 + np.abs(planes[:, 3]).max())
    np.testing.assert_allclose(np.linalg.norm(rays[:, 4:7], axis=1), 1, atol=1e-6)
    jittered = area.sample_rays(2000, seed=3, jitter_deg=5.0)
    cos = np.sum(jittered[:, 4:7] * area.direction_at(jittered[:, 0:3]), axis=1)
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert angle.max() <= 5.0 + 0.2 and angle.mean() > 1.0


def test_silhouette_closed_form_equals_polygon_area():
    rng = np.random.default_rng(7)
    for _ in range(20):
        area = bvhlab.PlaneArea(rng.normal(size=3), random_direction(rng), size=(40, 40), depth=40)
        c = area.frame["origin"] + area.frame["forward"] * 20 + rng.normal(size=3)
        e = rng.uniform(0.1, 2, 3)
        assert area.contains(np.array([c - e, c + e])).all()
        closed = area.probability(c - e, c + e)  # the fast path: the box is inside the volume
        polygon = area.measure(area.projected_polygon(c - e, c + e))
        assert closed == pytest.approx(polygon, rel=1e-9)
    for dist in ("image", "solid_angle"):
        point = bvhlab.PointArea((0, 0, 0), (0.2, 0.1, 1), fov=(90, 80), near=0.5, far=50, distribution=dist)
        for _ in range(20):
            c = point.frame["forward"] * rng.uniform(5, 20) + rng.normal(size=3)
            e = rng.uniform(0.1, 1, 3)
            if not point.contains(np.array([c - e, c + e, [c[0] - e[0], c[1] + e[1], c[2] - e[2]]])).all():
                continue
            assert point.probability(c - e, c + e) == pytest.approx(
                point.measure(point.projected_polygon(c - e, c + e)), rel=1e-9)


def test_silhouette_averages_to_a_quarter_of_the_surface_area():
    rng = np.random.default_rng(11)
    e = np.array([1.0, 2.0, 0.5])
    d = rng.normal(size=(200_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    silhouette = np.abs(d[:, 0]) * e[1] * e[2] + np.abs(d[:, 1]) * e[0] * e[2] + np.abs(d[:, 2]) * e[0] * e[1]
    surface = 2 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2])
    assert silhouette.mean() == pytest.approx(surface / 4, rel=0.01)
    # ... and the area's probability is that silhouette over the window's area.
    for k in range(20):
        area = bvhlab.PlaneArea((0, 0, 0), d[k], size=(30, 30), depth=30)
        c = area.frame["forward"] * 15
        p = area.probability(c - e / 2, c + e / 2)
        assert p * 900 == pytest.approx(silhouette[k], rel=1e-6)


@pytest.mark.parametrize("name", ["plane", "image", "angles"])
def test_triangle_selection_matches_dense_sampling(name):
    rng = np.random.default_rng(13)
    area = AREAS[name](rng)
    corners = area.corners
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    pad = (hi - lo) * 0.3
    a = rng.uniform(lo - pad, hi + pad, (400, 3))
    mesh = bvhlab.Mesh(np.concatenate([a, a + rng.normal(0, 0.4, (400, 3)) * (hi - lo) / 4,
                                       a + rng.normal(0, 0.4, (400, 3)) * (hi - lo) / 4]),
                       np.arange(1200).reshape(3, 400).T)
    selected = np.zeros(mesh.triangle_count, dtype=bool)
    selected[area.select_triangles(mesh)] = True
    tri = mesh.vertices[mesh.faces].astype(np.float64)
    w = rng.dirichlet(np.ones(3), 3000)
    samples = np.einsum("sk,tkj->tsj", w, tri)  # 3000 points per triangle
    planes = area.planes
    margin = samples @ planes[:, :3].T - planes[:, 3]  # (t, s, 6)
    inside = (margin <= 0).all(axis=2).any(axis=1)
    near = (margin <= 1e-2 * np.linalg.norm(hi - lo)).all(axis=2).any(axis=1)
    assert not (inside & ~selected).any(), "a triangle that meets the volume was left out"
    assert not (selected & ~near).any(), "a triangle that misses the volume was taken"
    assert inside.sum() > 20 and (~near).sum() > 20


def test_a_triangle_crossing_the_volume_with_no_vertex_inside_is_selected():
    area = bvhlab.PlaneArea((0, 0, 0), (0, 0, 1), size=(1, 1), depth=1)
    big = bvhlab.Mesh([[-5, -5, 0.5], [5, -5, 0.5], [0, 8, 0.5]], [[0, 1, 2]])
    assert not area.contains(big.vertices).any()
    assert list(area.select_triangles(big)) == [0]
    far = bvhlab.Mesh([[-5, -5, 3], [5, -5, 3], [0, 8, 3]], [[0, 1, 2]])
    assert len(area.select_triangles(far)) == 0


def test_bad_areas_are_named():
    with pytest.raises(ValueError, match="width must be positive"):
        bvhlab.PlaneArea((0, 0, 0), (0, 0, 1), size=(0, 1), depth=1)
    with pytest.raises(ValueError, match="depth must be positive"):
        bvhlab.PlaneArea((0, 0, 0), (0, 0, 1), size=(1, 1), depth=-1)
    with pytest.raises(ValueError, match="direction must be non-zero"):
        bvhlab.PlaneArea((0, 0, 0), (0, 0, 0), size=(1, 1), depth=1)
    with pytest.raises(ValueError, match="direction must be finite"):
        bvhlab.PointArea((0, 0, 0), (np.nan, 0, 1), fov=(30, 30), near=1, far=2)
    with pytest.raises(ValueError, match=r"horizontal field of view must be in \(0, 180\)"):
        bvhlab.PointArea((0, 0, 0), (0, 0, 1), fov=(180, 30), near=1, far=2)
    with pytest.raises(ValueError, match=r"near \(2\) must be less than far \(1\)"):
        bvhlab.PointArea((0, 0, 0), (0, 0, 1), fov=(30, 30), near=2, far=1)
    with pytest.raises(ValueError, match="unknown distribution 'cosine'"):
        bvhlab.PointArea((0, 0, 0), (0, 0, 1), fov=(30, 30), near=1, far=2, distribution="cosine")
    with pytest.raises(ValueError, match="box_min must not exceed box_max"):
        bvhlab.PlaneArea((0, 0, 0), (0, 0, 1), size=(1, 1), depth=1).probability((1, 1, 1), (0, 0, 0))
