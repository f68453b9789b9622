"""An area's visibility and the predicted closest-hit cost (docs/visibility.md)."""

import numpy as np
import pytest

import bvhlab
from bvhlab.area import DISTRIBUTIONS
from bvhlab.fit import covers


def areas_for(mesh):
    """A plane area and a point area of each distribution, looking down at the mesh."""
    lo, hi = mesh.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    d = np.array([0.3, -0.5, -0.81])
    eye = dict(eye=c - d * 2.2 * r, direction=d, near=0.4 * r, far=4 * r)
    points = {kind: bvhlab.PointArea(fov=(55, 45), distribution=kind, **eye) for kind in DISTRIBUTIONS}
    return {"plane": bvhlab.PlaneArea(c - d * 1.2 * r, d, size=(1.8 * r, 1.6 * r), depth=2.4 * r), **points}


@pytest.fixture(scope="module")
def bunny():
    return bvhlab.load_mesh(bvhlab.scene_path("bunny"))


@pytest.mark.parametrize("kind", ["plane", "image", "solid_angle", "angles"])
def test_the_raster_is_the_areas_rays_and_their_first_hits(bunny, kind):
    area = areas_for(bunny)[kind]
    bvh = bvhlab.build_bvh(bunny)
    vis = area.visibility(bvh, resolution=64)
    assert vis.depth.shape == vis.weight.shape == (64, 64)
    assert vis.weight.sum() == pytest.approx(1.0, abs=1e-9)
    rays = vis.rays
    # As the area's own sampled rays do (a point area's direction at a float origin on the near
    # plane is off by a few hundredths of a degree).
    assert covers(area, rays, 0.1, 1e-4 * np.abs(bunny.vertices).max()).all()
    hits = bvh.intersect(rays)
    np.testing.assert_array_equal(vis.depth.ravel(), np.where(hits.hit, hits.t, rays[:, 7]))
    # Any tree of the mesh, or the mesh itself, gives the same depths.
    other = area.visibility(bunny, resolution=64)
    np.testing.assert_array_equal(other.depth, vis.depth)


def test_reach_is_zero_behind_a_wall_and_p_in_front_of_everything():
    # A wall at z = 0 facing rays along +z; one box behind it, one in front of it.
    wall = bvhlab.Mesh(np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], dtype=np.float32),
                       np.array([[0, 1, 2], [0, 2, 3]]))
    area = bvhlab.PlaneArea((0, 0, -5), (0, 0, 1), size=(8, 8), depth=10)
    vis = area.visibility(wall, resolution=128)
    assert vis.reach((-1, -1, 1), (1, 1, 2)) == 0.0
    front = ((-1, -1, -3), (1, 1, -2))
    assert vis.reach(*front) == pytest.approx(area.probability(*front), rel=0.05)
    # A box across the wall is reached by the rays that meet its front part.
    assert vis.reach((-1, -1, -1), (1, 1, 1)) == pytest.approx(area.probability((-1, -1, -1), (1, 1, 1)), rel=0.05)
    np.testing.assert_array_equal(vis.reach([[-1, -1, 1], [-1, -1, -3]], [[1, 1, 2], [1, 1, -2]]),
                                  [0.0, vis.reach(*front)])


@pytest.mark.parametrize("width", [2, 8])
@pytest.mark.parametrize("kind", ["plane", "image"])
def test_predicted_closest_and_any_hit_costs_are_the_measured(bunny, kind, width):
    """The closest- and any-hit cost of the area's own rays against the prediction that traces
    the visibility's cell rays (within 3%), and P_reach's sum for closest hits: it leaves out
    the nodes met past the first hit before it is found, so it is low, by a few percent."""
    area = areas_for(bunny)[kind]
    bvh = bvhlab.build_bvh(bunny, width=width)
    vis = area.visibility(bunny, resolution=256)
    rays = area.sample_rays(100_000, seed=4)
    for query in ("closest", "any"):
        predicted = bvh.cost(area=area, query=query, visibility=vis)
        measured = bvh.intersect(rays, mode=query, stats=True).cost.mean()
        assert 0.97 * measured <= predicted <= 1.03 * measured, (query, predicted, measured)
        # By definition: the cells' measured costs weighted by their shares.
        cells = bvh.intersect(vis.rays, mode=query, stats=True).cost
        assert predicted == pytest.approx(float(cells @ vis.weight.ravel()), rel=1e-12)
    reach = bvh.cost(area=area, query="closest", visibility=vis, model="reach")
    measured = bvh.intersect(rays, mode="closest", stats=True).cost.mean()
    assert 0.9 * measured <= reach <= 1.01 * measured, (reach, measured)
    assert reach < 0.7 * bvh.cost(area=area)  # closest hits stop early: far below all-hits
    assert bvh.cost(area=area, query="closest", resolution=256) == bvh.cost(area=area, query="closest", visibility=vis)


def test_bad_settings_are_named(bunny):
    area = areas_for(bunny)["plane"]
    bvh = bvhlab.build_bvh(bunny)
    with pytest.raises(bvhlab.ParameterError, match="resolution"):
        area.visibility(bvh, resolution=0)
    with pytest.raises(bvhlab.ParameterError, match="resolution"):
        area.visibility(bvh, resolution=2.5)
    with pytest.raises(bvhlab.ParameterError, match=r"\[1, 2048\], got 4096"):
        area.visibility(bvh, resolution=4096)
    with pytest.raises(bvhlab.ParameterError, match="threads"):
        area.visibility(bvh, resolution=8, threads=0)
    with pytest.raises(bvhlab.ParameterError, match="Bvh or a Mesh"):
        area.visibility("bunny")
    with pytest.raises(bvhlab.ParameterError, match="unknown query 'first'"):
        bvh.cost(area=area, query="first")
    with pytest.raises(bvhlab.ParameterError, match="unknown model 'exact'"):
        bvh.cost(area=area, query="closest", model="exact")
    with pytest.raises(bvhlab.ParameterError, match="model 'reach' predicts closest hits only"):
        bvh.cost(area=area, query="any", model="reach")
    with pytest.raises(bvhlab.ParameterError, match="a model is for query='closest' or 'any'"):
        bvh.cost(area=area, model="traced")
    with pytest.raises(bvhlab.ParameterError, match="not the binary one of a width 8 tree"):
        bvhlab.build_bvh(bunny, width=8).cost(area=area, query="any", tree="binary")
    with pytest.raises(bvhlab.ParameterError, match="needs an area"):
        bvh.cost(query="closest")
    other = areas_for(bunny)["image"]
    with pytest.raises(bvhlab.ParameterError, match="another area"):
        bvh.cost(area=other, query="closest", visibility=area.visibility(bvh, resolution=8))
    with pytest.raises(bvhlab.ParameterError, match="for query='closest' or 'any'"):
        bvh.cost(area=area, visibility=area.visibility(bvh, resolution=8))


def test_a_build_on_p_reach_in_the_core_is_the_one_a_python_function_makes():
    mesh = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
    vis = areas_for(mesh)["plane"].visibility(mesh, resolution=48)
    for width in (2, 8):
        core = bvhlab.build_bvh(mesh, heuristic="custom", probability=vis, width=width)
        python = bvhlab.build_bvh(mesh, heuristic="custom", probability=vis.reach, width=width)
        np.testing.assert_array_equal(core.nodes(), python.nodes())
        assert core.cost(area=vis.area, query="closest", visibility=vis) == python.cost(
            area=vis.area, query="closest", visibility=vis)


def same_nodes(a, b, reordered: bool) -> None:
    """The same nodes, in the same places, or (a tree ordered for any hits) as a multiset."""
    if reordered:
        a, b = np.sort(a, order=["lo", "hi"]), np.sort(b, order=["lo", "hi"])
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("query", ["closest", "any"])
def test_a_tree_built_for_a_query_is_its_cheapest_candidate(bunny, query):
    """build_bvh(query=...) builds on P_reach, the area's P and SA and keeps the tree the
    visibility predicts cheapest for the query: the same tree, costs and records as that
    candidate built on its own (for any hits, its children ordered: the same nodes, some
    siblings swapped, and costs no higher)."""
    area = areas_for(bunny)["plane"]
    tris = area.select_triangles(bunny)
    built = bvhlab.build_bvh(bunny, heuristic="pah", area=area, triangles=tris, query=query,
                             visibility_resolution=64, width=8)
    vis = area.visibility(bunny, resolution=64)
    candidates = {"reach": bvhlab.build_bvh(bunny, heuristic="custom", probability=vis, triangles=tris, width=8),
                  "pah": bvhlab.build_bvh(bunny, heuristic="pah", area=area, triangles=tris, width=8),
                  "sah": bvhlab.build_bvh(bunny, triangles=tris, width=8)}
    info = built.query_build
    assert info["query"] == query and set(info["predicted"]) == set(candidates)
    if query == "closest":
        for name, tree in candidates.items():
            assert info["predicted"][name] == pytest.approx(tree.cost(area=area, query=query, visibility=vis),
                                                            rel=1e-12)
    assert info["predicted"][info["kept"]] == min(info["predicted"].values())
    assert built.cost(area=area, query=query, visibility=vis) == pytest.approx(info["predicted"][info["kept"]],
                                                                                rel=1e-12)
    kept = candidates[info["kept"]]
    same_nodes(built.nodes(), kept.nodes(), query == "any")
    records = built.construction().drop(columns="seconds")
    if query == "any":  # records follow their nodes
        np.testing.assert_array_equal(records[["lo_x", "lo_y", "lo_z"]].to_numpy(),
                                      built.nodes()[records["index"].to_numpy()]["lo"])
        records = records.sort_values(["lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "depth"]).drop(columns="index")
        theirs = kept.construction().drop(columns="seconds")
        theirs = theirs.sort_values(["lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "depth"]).drop(columns="index")
        np.testing.assert_array_equal(records.to_numpy(), theirs.to_numpy())
    else:
        np.testing.assert_array_equal(records, kept.construction().drop(columns="seconds"))
    again = bvhlab.bvh.bvh_from_bytes(built.to_bytes())
    assert again.query_build == info


def test_a_binary_tree_built_for_any_hits_has_its_candidates_children_ordered(bunny):
    """Width 2: the kept candidate with some children swapped (order_for_any_hits), the same
    nodes otherwise, its records moved with its nodes, its any-hit cost no higher, its answers
    the same."""
    area = areas_for(bunny)["image"]
    tris = area.select_triangles(bunny)
    built = bvhlab.build_bvh(bunny, heuristic="pah", area=area, triangles=tris, query="any",
                             visibility_resolution=64, width=2)
    vis = area.visibility(bunny, resolution=64)
    kept = {"reach": dict(heuristic="custom", probability=vis), "pah": dict(heuristic="pah", area=area),
            "sah": {}}[built.query_build["kept"]]
    plain = bvhlab.build_bvh(bunny, triangles=tris, width=2, **kept)
    mine, theirs = built.nodes(), plain.nodes()
    assert not np.array_equal(mine, theirs)
    np.testing.assert_array_equal(np.sort(mine, order=["lo", "hi"]), np.sort(theirs, order=["lo", "hi"]))
    records = built.construction()
    at = mine[records["index"].to_numpy()]
    np.testing.assert_array_equal(records[["lo_x", "lo_y", "lo_z"]].to_numpy(), at["lo"])
    assert built.cost(area=area, query="any", visibility=vis) <= plain.cost(area=area, query="any", visibility=vis)
    rays = area.sample_rays(3000, seed=8)
    np.testing.assert_array_equal(built.intersect(rays, "any").hit, plain.intersect(rays, "any").hit)
    got, want = built.intersect(rays), plain.intersect(rays)
    np.testing.assert_array_equal(got.prim, want.prim)
    np.testing.assert_array_equal(got.t, want.t)


def test_bad_build_queries_are_named(bunny):
    area = areas_for(bunny)["plane"]
    with pytest.raises(bvhlab.ParameterError, match="unknown query 'first'"):
        bvhlab.build_bvh(bunny, heuristic="pah", area=area, query="first")
    with pytest.raises(bvhlab.ParameterError, match="needs heuristic 'pah', got 'sah'"):
        bvhlab.build_bvh(bunny, query="closest")
    with pytest.raises(bvhlab.ParameterError, match=r"visibility_resolution must be an integer in \[1, 2048\]"):
        bvhlab.build_bvh(bunny, heuristic="pah", area=area, query="closest", visibility_resolution=4096)


@pytest.mark.parametrize("query", ["closest", "any"])
def test_a_scene_with_local_trees_for_a_query_answers_as_the_global_bvh(bunny, tmp_path, query):
    areas = areas_for(bunny)
    chosen = [areas["plane"], areas["image"]]
    scene = bvhlab.Scene(bunny, chosen, local=dict(query=query, visibility_resolution=64), width=8)
    plain = bvhlab.Scene(bunny, chosen, width=8)
    rays = np.concatenate([a.sample_rays(3000, seed=i) for i, a in enumerate(chosen)]
                          + [bvhlab.rays.random_in_bounds(bunny.bounds, 2000, seed=5)])
    reference = bvhlab.build_bvh(bunny)
    for mode in ("closest", "any", "all"):
        got, want = scene.trace(rays, mode=mode), reference.intersect(rays, mode=mode)
        np.testing.assert_array_equal(got.prim >= 0, want.prim >= 0)
        if mode == "closest":
            np.testing.assert_array_equal(got.prim, want.prim)
            np.testing.assert_array_equal(got.t, want.t)
    # Over the same triangles as the all-hits PAH trees: the candidate built on P_reach, on P
    # or on SA that is cheapest for the query.
    for i, area in enumerate(chosen):
        mine, pah = scene.local_bvh(i), plain.local_bvh(i)
        assert mine.triangle_count == pah.triangle_count
        vis = area.visibility(scene.global_bvh, resolution=64)
        tris = area.select_triangles(bunny)
        candidates = [bvhlab.build_bvh(bunny, heuristic="custom", probability=vis, triangles=tris, width=8), pah,
                      bvhlab.build_bvh(bunny, triangles=tris, width=8)]
        info = mine.query_build
        assert info["query"] == query
        kept = ("reach", "pah", "sah").index(info["kept"])
        same_nodes(mine.nodes(), candidates[kept].nodes(), query == "any")
        assert mine.cost(area=area, query=query, visibility=vis) == pytest.approx(info["predicted"][info["kept"]],
                                                                                   rel=1e-12)
        if query == "closest":
            costs = [c.cost(area=area, query=query, visibility=vis) for c in candidates]
            assert kept == int(np.argmin(costs))
        assert plain.local_bvh(i).query_build is None
    path = scene.save(tmp_path / "closest.scene")
    again = bvhlab.load_scene(path)
    np.testing.assert_array_equal(again.trace(rays).t, scene.trace(rays).t)
    with pytest.raises(bvhlab.ParameterError, match="needs heuristic 'pah', got 'sah'"):
        bvhlab.Scene(bunny, chosen, local=dict(heuristic="sah", query=query))
