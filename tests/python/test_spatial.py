"""Spatial splits: exact answers with duplicated references (all-hits counts a triangle once
per ray), the PAH identity, the budget, records, determinism, saved trees and bad values."""

import numpy as np
import pytest
from conftest import assert_brute_force_answers, mixed_mesh

import bvhlab
from bvhlab.errors import ParameterError

AREA = bvhlab.PlaneArea((5, 5, -3), (0.2, 0.1, 1), size=(8, 8), depth=20)


@pytest.mark.parametrize("width", [2, 4, 8])
@pytest.mark.parametrize("heuristic", ["sah", "pah"])
def test_spatial_trees_answer_as_brute_force(heuristic, width):
    mesh = mixed_mesh(seed=5)
    area = AREA if heuristic == "pah" else None
    bvh = bvhlab.build_bvh(mesh, heuristic=heuristic, area=area, width=width, spatial_splits=True, optimize=width % 3)
    assert bvh.reference_count > bvh.triangle_count
    rays = np.concatenate([bvhlab.rays.random_in_bounds(mesh.bounds, 1500, seed=6), AREA.sample_rays(1500, seed=7)])
    assert_brute_force_answers(bvh, mesh, rays)


@pytest.mark.parametrize("width", [2, 8])
def test_pah_identity_holds_with_duplicated_references(width):
    """Predicted all-hits cost (a duplicated triangle costs a test in each leaf it is in) equals
    the measured one (4 sigma)."""
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/Cottage"))
    area = bvhlab.PlaneArea((10, 5, -8), (-1, -0.3, 0.9), size=(14, 6.6), depth=35)
    tris = area.select_triangles(mesh)
    bvh = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=tris, width=width, spatial_splits=True)
    plain = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=tris, width=width)
    assert bvh.reference_count > bvh.triangle_count == plain.triangle_count
    assert bvh.cost(area=area, tree="binary") < plain.cost(area=area, tree="binary")
    cost = bvh.intersect(area.sample_rays(200_000, seed=2), mode="all", stats=True).cost
    predicted = bvh.cost(area=area)
    assert abs(cost.mean() - predicted) < 4 * cost.std() / np.sqrt(len(cost)) + 1e-9, (cost.mean(), predicted)


def test_budget_records_determinism_and_saving(tmp_path):
    mesh = mixed_mesh(seed=8)
    for budget in (0.0, 0.02, 1.0):
        bvh = bvhlab.build_bvh(mesh, spatial_splits=True, reference_budget=budget, threads=2, parallel_threshold=256)
        assert bvh.reference_count <= bvh.triangle_count * (1 + budget)
        df = bvh.construction()
        spatial = int((df.strategy == "spatial").sum())
        assert (spatial > 0) == (budget > 0) == (bvh.reference_count > bvh.triangle_count)
        assert df[df.leaf]["count"].sum() == bvh.reference_count == len(bvh.prim_ids())
        assert np.array_equal(np.unique(bvh.prim_ids()), np.arange(mesh.triangle_count))
        one = bvhlab.build_bvh(mesh, spatial_splits=True, reference_budget=budget, threads=1)
        assert np.array_equal(bvh.prim_ids(), one.prim_ids()) and bvh.nodes().tobytes() == one.nodes().tobytes()
    rays = bvhlab.rays.random_in_bounds(mesh.bounds, 2000, seed=9)
    path = bvh.save(tmp_path / "spatial.bvh")
    loaded = bvhlab.load_bvh(path)
    assert loaded.reference_count == bvh.reference_count
    a, b = bvh.intersect(rays, mode="all"), loaded.intersect(rays, mode="all")
    assert np.array_equal(a.hit_count, b.hit_count) and np.array_equal(a.t, b.t)


def test_bad_spatial_settings_are_named():
    mesh = mixed_mesh(small=50, large=2)
    with pytest.raises(ParameterError, match="reference_budget"):
        bvhlab.build_bvh(mesh, spatial_splits=True, reference_budget=-0.5)
    with pytest.raises(ParameterError, match="spatial_alpha"):
        bvhlab.build_bvh(mesh, spatial_splits=True, spatial_alpha=float("nan"))


def test_quality_presets():
    mesh = mixed_mesh(seed=10)
    fast = bvhlab.build_bvh(mesh, quality="fast")
    medium = bvhlab.build_bvh(mesh, quality="medium")
    high = bvhlab.build_bvh(mesh, quality="high")
    default = bvhlab.build_bvh(mesh)
    assert fast.params["bins"] == 8 and fast.params["max_triangles_per_leaf"] == 8
    assert medium.params == default.params
    assert high.params["spatial_splits"] and high.params["optimize"] == 3
    assert high.cost(tree="binary") < medium.cost(tree="binary")
    # Parameters given override the preset.
    assert bvhlab.build_bvh(mesh, quality="high", optimize=0).params["optimize"] == 0
    with pytest.raises(ParameterError, match="quality"):
        bvhlab.build_bvh(mesh, quality="ultra")
    scene = bvhlab.Scene(mesh, [AREA], local={"quality": "high"})
    rays = AREA.sample_rays(2000, seed=11)
    want, _ = bvhlab.brute_force_intersect(mesh, rays)
    got = scene.trace(rays)
    assert np.array_equal(got.prim, want.prim) and np.array_equal(got.t, want.t)
