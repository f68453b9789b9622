"""fit_areas recovers the areas that generated a batch (plane and point areas, random ones,
with random rays mixed in), assigns no ray to an area it does not fit, and the scene of the
areas it finds answers as the global BVH does."""

import numpy as np
import pytest

import bvhlab
from bvhlab.fit import covers


def unit(v):
    return np.asarray(v, dtype=np.float64) / np.linalg.norm(v)


def angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(unit(a) @ unit(b), -1, 1))))


def mixture(mesh, seed):
    """Two plane and two point areas of random directions around the mesh (one point area's
    rays from its eye, one's from its near plane), and random rays."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds.astype(np.float64)
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    areas, parts = [], []
    for k in range(4):
        d = unit(rng.normal(size=3))
        up = (0, 1, 0) if abs(d[1]) < 0.9 else (1, 0, 0)
        if k < 2:
            area = bvhlab.PlaneArea(center=centre - d * size + rng.uniform(-0.1, 0.1, 3) * size, direction=d,
                                    size=tuple(rng.uniform(0.3, 0.8, 2) * size), depth=2 * size, up=up)
            rays = area.sample_rays(20_000, seed=seed * 10 + k)
        else:
            eye = centre - d * size * rng.uniform(1.0, 2.0)
            area = bvhlab.PointArea(eye=eye, direction=d, fov=tuple(rng.uniform(20, 60, 2)), near=0.1 * size,
                                    far=3 * size, up=up, distribution=["image", "angles"][k - 2])
            rays = area.sample_rays(20_000, seed=seed * 10 + k)
            if k == 3:  # from the eye itself, as a light's shadow rays
                rays[:, 7] += rays[:, 3] + area.near / (rays[:, 4:7] @ area.frame["forward"])
                rays[:, 0:3], rays[:, 3] = eye, 0
        areas.append(area)
        parts.append(rays)
    parts.append(bvhlab.rays.random_in_bounds(mesh.bounds, 10_000, seed=seed))
    label = np.concatenate([np.full(len(p), i) for i, p in enumerate(parts)])
    return areas, np.concatenate(parts), label, size


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_generating_areas_are_recovered(bunny, seed):
    truth, rays, label, size = mixture(bunny, seed)
    fitted = bvhlab.fit_areas(rays, bounds=bunny.bounds, seed=seed)
    assert len(fitted) == 4
    found = set()
    for k, area in enumerate(truth):
        rays_k = np.flatnonzero(label == k)
        owner = np.bincount(fitted.assignment[rays_k] + 1, minlength=len(fitted) + 1)[1:]
        best = int(np.argmax(owner))
        assert owner[best] >= 0.95 * len(rays_k), (k, owner)
        assert fitted.areas[best].kind == area.kind
        assert angle_deg(fitted.areas[best].direction, area.direction) < (0.5 if area.kind == "plane" else 5)
        if area.kind == "point":
            assert np.linalg.norm(np.subtract(fitted.areas[best].eye, area.eye)) < 0.01 * size
            assert fitted.areas[best].distribution == area.distribution
        found.add(best)
    assert found == set(range(4))
    # Every assignment holds: origin in the volume and direction within the affinity (or from
    # a point area's eye into its frustum); the random rays included.
    for i, area in enumerate(fitted.areas):
        mine = fitted.assignment == i
        assert covers(area, rays[mine], 5.0, 4e-7 * 4 * size).all()
    # The assignment's rule, in parallel in the core: each ray to the first area that covers it.
    covered = np.stack([covers(area, rays, 5.0, 4e-7 * 4 * size) for area in fitted.areas])
    first = np.empty(len(rays), dtype=np.int32)
    bvhlab._core.first_covering([a._core for a in fitted.areas], rays, float(np.cos(np.radians(5.0))),
                                4e-7 * 4 * size, first)
    assert np.array_equal(first, np.where(covered.any(axis=0), covered.argmax(axis=0), -1))
    scene = bvhlab.Scene(bunny, fitted.areas)
    reference = scene.global_bvh.intersect(rays)
    for order in ("caller", "coherent"):
        hits = scene.trace(rays, order=order)
        assert np.array_equal(hits.t, reference.t) and np.array_equal(hits.prim, reference.prim)
    traced = scene.trace(rays, stats=True)
    own = label < 4
    assert (traced.area[own] >= 0).mean() > 0.95  # the scene finds them affine too


def test_determinism_and_rays_that_fit_nothing(bunny):
    _, rays, _, _ = mixture(bunny, 5)
    a = bvhlab.fit_areas(rays, seed=7, sample=30_000)
    b = bvhlab.fit_areas(rays, seed=7, sample=30_000)
    assert [x.spec() for x in a.areas] == [x.spec() for x in b.areas] and np.array_equal(a.assignment, b.assignment)
    random = bvhlab.rays.random_in_bounds(bunny.bounds, 20_000, seed=1)
    nothing = bvhlab.fit_areas(random)
    assert len(nothing) == 0 and (nothing.assignment == -1).all()
    table = a.table()
    assert list(table.columns) == ["area", "kind", "share", "rays", "spec"] and table.share.sum() <= 1


def test_bad_input_is_refused_by_name():
    with pytest.raises(bvhlab.RayError, match="no rays to fit"):
        bvhlab.fit_areas(np.zeros((0, 8), dtype=np.float32))
    rays = bvhlab.rays.make_rays([[0, 0, 0]] * 3, [[0, 0, 1]] * 3)
    rays[1, 2] = np.nan
    with pytest.raises(bvhlab.RayError, match="ray 1: not finite"):
        bvhlab.fit_areas(rays)
    rays[1, 2] = 0
    rays[2, 4:7] = 0
    with pytest.raises(bvhlab.RayError, match="ray 2: direction is zero"):
        bvhlab.fit_areas(rays)
    with pytest.raises(bvhlab.ParameterError, match="max_areas must be an integer >= 1, got 0"):
        bvhlab.fit_areas(rays[:2], max_areas=0)
    with pytest.raises(bvhlab.ParameterError, match="affinity_deg"):
        bvhlab.fit_areas(rays[:2], affinity_deg=0)


def test_a_scene_from_rays_reports_what_it_kept(bunny):
    _, rays, label, _ = mixture(bunny, 4)
    scene = bvhlab.Scene.from_rays(bunny, rays, sample=40_000, query="any")
    table = scene.fitted["areas"]
    assert len(table) == 4 and set(table.columns) >= {"kind", "share", "verdict", "h", "h_star", "speedup", "kept",
                                                       "reading", "spec"}
    # Kept where the scene's batch measured faster on the area's rays than the global BVH's.
    assert list(table.kept) == list(table.speedup > 1) and len(scene.areas) == int(table.kept.sum())
    assert np.isfinite(scene.fitted["expected_speedup"]) and scene.fitted["expected_speedup"] > 0
    kept = np.flatnonzero(table.kept)
    assert set(np.unique(scene.fitted["assignment"])) <= set(range(len(kept))) | {-1}
    reference = scene.global_bvh.intersect(rays, "any")
    assert np.array_equal(scene.trace(rays, "any").hit, reference.hit)


def test_specialise_writes_an_experiment_that_runs(tmp_path, bunny):
    from typer.testing import CliRunner

    from bvhlab.cli import app
    from bvhlab.experiment import Experiment

    _, rays, _, _ = mixture(bunny, 6)
    np.save(tmp_path / "rays.npy", rays[::4])
    result = CliRunner().invoke(app, ["--quiet", "specialise", str(bvhlab.scene_path("bunny")),
                                      str(tmp_path / "rays.npy"), "--out", str(tmp_path / "spec"), "--sample", "20000"])
    assert result.exit_code == 0, result.output
    assert "areas kept; expected speed-up" in result.output
    path = tmp_path / "spec" / "specialised.toml"
    text = path.read_text()
    assert "[meshes.stanford-bunny]" in text and 'rays = { file = "rays-area' in text
    run = Experiment.from_toml(path, {"experiment.per_ray": False}).run(progress=False, viewer=False)
    assert len(run.results) >= 2 and set(run.results.build) == {"pah", "sah"}
