"""Reinsertion after the build (`optimize`): exact answers, a lower cost under the build's own
P, the PAH identity on the optimised tree, records, determinism and bad values."""

import numpy as np
import pytest
from conftest import assert_brute_force_answers, mixed_mesh

import bvhlab
from bvhlab.errors import ParameterError

AREA = bvhlab.PlaneArea((5, 5, -3), (0.2, 0.1, 1), size=(8, 8), depth=20)


@pytest.mark.parametrize("width", [2, 8])
@pytest.mark.parametrize("heuristic", ["sah", "pah"])
def test_optimised_trees_cost_less_and_answer_as_brute_force(heuristic, width):
    mesh = mixed_mesh()
    kw = dict(heuristic=heuristic, area=AREA if heuristic == "pah" else None, width=width)
    plain = bvhlab.build_bvh(mesh, **kw)
    bvh = bvhlab.build_bvh(mesh, optimize=3, **kw)
    area = AREA if heuristic == "pah" else None
    assert bvh.cost(area=area, tree="binary") < plain.cost(area=area, tree="binary")
    rays = np.concatenate([bvhlab.rays.random_in_bounds(mesh.bounds, 1500, seed=4), AREA.sample_rays(1500, seed=5)])
    assert_brute_force_answers(bvh, mesh, rays)


@pytest.mark.parametrize("width", [2, 8])
def test_pah_identity_holds_on_optimised_trees(width):
    """The mean all-hits cost of the area's rays equals the PAH estimate of the optimised tree
    (4 sigma): reinsertion keeps every box the union of what lies below it."""
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/Cottage"))
    area = bvhlab.PlaneArea((10, 5, -8), (-1, -0.3, 0.9), size=(14, 6.6), depth=35)
    tris = area.select_triangles(mesh)
    bvh = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=tris, width=width, optimize=4)
    plain = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=tris, width=width)
    assert bvh.cost(area=area, tree="binary") <= plain.cost(area=area, tree="binary")
    cost = bvh.intersect(area.sample_rays(200_000, seed=1), mode="all", stats=True).cost
    predicted = bvh.cost(area=area)
    assert abs(cost.mean() - predicted) < 4 * cost.std() / np.sqrt(len(cost)) + 1e-9, (cost.mean(), predicted)


def test_records_name_the_moved_subtrees_and_the_tree_is_the_same_for_any_thread_count():
    mesh = mixed_mesh()
    bvh = bvhlab.build_bvh(mesh, optimize=3, threads=2, parallel_threshold=256)
    one = bvhlab.build_bvh(mesh, optimize=3, threads=1)
    assert np.array_equal(bvh.prim_ids(), one.prim_ids())
    assert bvh.nodes().tobytes() == one.nodes().tobytes()
    df = bvh.construction()
    assert len(df) == bvh.node_count
    assert (df.strategy == "reinsertion").sum() > 0
    assert df[df.leaf]["count"].sum() == bvh.triangle_count == df["count"].iloc[0]
    nodes = bvh.nodes()  # the records describe the optimised tree's nodes
    assert np.array_equal(df["lo_x"].to_numpy(), nodes["lo"][df["index"].to_numpy(), 0].astype(np.float64))
    s = bvh.summary()
    assert s["sah_cost"] == pytest.approx(bvh.cost(tree="binary"))
    assert s["max_level"] == bvh.depth


def test_bad_optimize_values_are_named():
    mesh = mixed_mesh(small=50, large=2)
    with pytest.raises(ParameterError, match="optimize"):
        bvhlab.build_bvh(mesh, optimize=-1)
    with pytest.raises(TypeError, match="optimize"):
        bvhlab.build_bvh(mesh, optimize="3")
