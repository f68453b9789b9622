"""PAH and SPFH: the PAH identity on the bundled scenes, the SPFH decisions, the records."""

import numpy as np
import pytest

import bvhlab

PAIRS = [("pah", "facing"), ("pah", "longest"), ("sah", "facing"), ("sah", "longest"), ("pah", "all")]


def paper_areas():
    """Some of the paper's cases (experiments/paper.toml), as (scene, area)."""
    return [
        ("upstream/MonkeyModel", bvhlab.PlaneArea((0, 0, 2), (0, 0, -1), size=(1.8, 1.8), depth=10)),
        ("upstream/MonkeyModel", bvhlab.PointArea((2, -1.2, 4), (-0.45, 0.3, -1), fov=(30, 30), near=2, far=10)),
        ("upstream/Cottage", bvhlab.PlaneArea((10, 5, -8), (-1, -0.3, 0.9), size=(14, 6.6), depth=35)),
        ("upstream/WoodScene", bvhlab.PointArea((2.5, 0.8, -0.3), (-0.966, 0, 0.259), fov=(90, 60), near=1, far=10,
                                                distribution="solid_angle")),
        ("upstream/Cottage", bvhlab.PointArea((15, 2.7, -3), (-0.966, 0, 0.259), fov=(70, 35), near=1, far=35,
                                              distribution="angles")),
    ]


@pytest.mark.parametrize("width", [2, 4, 8])
@pytest.mark.parametrize("case", range(5))
@pytest.mark.parametrize("heuristic, orientation", PAIRS)
def test_pah_identity(case, heuristic, orientation, width):
    """The mean all-hits cost of the area's own rays equals the PAH estimate (4 sigma), for
    the binary tree and for the wide trees collapsed from it."""
    scene, area = paper_areas()[case]
    mesh = bvhlab.load_mesh(bvhlab.scene_path(scene))
    bvh = bvhlab.build_bvh(mesh, heuristic=heuristic, orientation=orientation, area=area,
                           triangles=area.select_triangles(mesh), width=width)
    rays = area.sample_rays(200_000, seed=case)
    cost = bvh.intersect(rays, mode="all", stats=True).cost
    predicted = bvh.cost(area=area)
    assert abs(cost.mean() - predicted) < 4 * cost.std() / np.sqrt(len(cost)) + 1e-9, (cost.mean(), predicted)
    closest = bvh.intersect(rays, mode="closest", stats=True).cost
    assert closest.mean() <= cost.mean()


def squares(cells, z=0.0):
    """One right triangle per (x0, x1, y0, y1): its box is that rectangle at height z."""
    v, f = [], []
    for x0, x1, y0, y1 in cells:
        base = len(v)
        v += [(x0, y0, z), (x1, y0, z), (x0, y1, z)]
        f.append((base, base + 1, base + 2))
    return bvhlab.Mesh(np.array(v), np.array(f))


def root(mesh, area, **params):
    bvh = bvhlab.build_bvh(mesh, heuristic="pah", orientation="facing", area=area, always_split=True,
                           max_triangles_per_leaf=1, **params)
    return bvh.construction().iloc[0]


AREA_Z = bvhlab.PlaneArea((1, 1.5, -5), (0, 0, 1), size=(20, 20), depth=20)


def test_spfh_accepts_an_excellent_first_orientation():
    # Two groups far apart along x: the first axis (x; x and y tie at quality 1) splits them
    # with children much smaller than the father.
    mesh = squares([(0, 1, 0, 1), (0, 1, 0.5, 1.5), (5, 6, 0, 1), (5, 6, 0.5, 1.5)])
    r = root(mesh, AREA_Z)
    assert (r.strategy, r.orientations_tried, r.axis) == ("heuristic", 1, 0)
    assert (r.p_left + r.p_right) / r.p_father <= 0.9


def test_spfh_tries_the_next_orientation_when_quality_allows():
    # x split: children overlap (ratio 1.25); y (quality 1 >= 0.4) separates them (0.67).
    mesh = squares([(0, 1, 0, 1), (0, 1, 2, 3), (0.6, 1.6, 0, 1), (0.6, 1.6, 2, 3)])
    r = root(mesh, AREA_Z)
    assert (r.strategy, r.orientations_tried, r.axis) == ("heuristic", 2, 1)


def test_spfh_accepts_an_acceptable_split_when_the_next_orientation_is_poor():
    mesh = squares([(0, 1, 0, 1), (0, 1, 2, 3), (0.6, 1.6, 0, 1), (0.6, 1.6, 2, 3)])
    r = root(mesh, AREA_Z, split_plane_quality_threshold=1.01)  # y's quality 1 is now too low
    assert (r.strategy, r.orientations_tried, r.axis) == ("heuristic", 1, 0)
    assert 0.9 < (r.p_left + r.p_right) / r.p_father <= 1.3


def test_spfh_falls_back_when_nothing_is_acceptable():
    # One group behind the other along the rays: only z separates them, and z planes face the
    # rays (quality 0): the children's projections coincide (ratio 2), so SAH on the longest axis.
    cells = [(0, 1, 0, 1)]
    m1, m2 = squares(cells, z=0), squares(cells, z=4)
    mesh = bvhlab.Mesh(np.concatenate([m1.vertices, m2.vertices]), np.concatenate([m1.faces, m2.faces + 3]))
    r = root(mesh, AREA_Z)
    assert (r.strategy, r.axis) == ("fallback", 2)
    assert (r.p_left + r.p_right) / r.p_father > 1.3


def test_spfh_orders_axes_by_quality():
    # Rays along (1, 0, 0.2): s = (0.83, 0, 0.17), quality y 1 > z 0.69 > x 0.03, so y first.
    area = bvhlab.PlaneArea((-10, 1.5, 1.5), (1, 0, 0.2), size=(30, 30), depth=40)
    v = []
    for y, z in [(0, 0), (0, 5), (5, 0), (5, 5)]:
        v += [(0, y, z), (0, y + 1, z), (0, y, z + 1)]
    mesh = bvhlab.Mesh(np.array(v), np.arange(12).reshape(4, 3))
    r = root(mesh, area)
    assert (r.orientations_tried, r.axis) == (1, 1)
    lsph = bvhlab.build_bvh(mesh, heuristic="pah", orientation="longest", area=area, always_split=True,
                            max_triangles_per_leaf=1).construction().iloc[0]
    assert lsph.axis in (1, 2) and lsph.orientations_tried >= 1


def test_past_max_non_fallback_levels_only_fallback_splits(suzanne):
    area = bvhlab.PlaneArea((-2.5, 1.2, 8), (0, 0, -1), size=(4, 3), depth=10)
    bvh = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, max_non_fallback_levels=3)
    df = bvh.construction()
    deep = df[(df.depth >= 3) & ~df.leaf]
    assert len(deep) and set(deep.strategy) <= {"fallback", "median"}
    assert (df[(df.depth < 3) & ~df.leaf].strategy == "heuristic").any()


def test_stop_criteria(suzanne):
    area = bvhlab.PlaneArea((-2.5, 1.2, 8), (0, 0, -1), size=(4, 3), depth=10)
    for params in [dict(max_levels=4), dict(max_leaf_hit_probability=0.05), dict(max_leaf_cost=2.0),
                   dict(max_leaf_area=0.5)]:
        bvh = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, max_leaf_size=10**6, always_split=True, **params)
        df = bvh.construction()
        interior = df[~df.leaf]
        if "max_levels" in params:
            assert df.depth.max() <= 4
        if "max_leaf_hit_probability" in params:
            assert (interior.p_father > 0.05).all()
        if "max_leaf_cost" in params:
            assert (1.2 * interior["count"] * interior.p_father > 2.0).all()
        if "max_leaf_area" in params:
            e = interior[["hi_x", "hi_y", "hi_z"]].to_numpy() - interior[["lo_x", "lo_y", "lo_z"]].to_numpy()
            assert (2 * (e[:, 0] * e[:, 1] + e[:, 1] * e[:, 2] + e[:, 0] * e[:, 2]) > 0.5 * (1 - 1e-6)).all()


def test_construction_records_and_summary(suzanne):
    area = bvhlab.PointArea((-2.5, 1.2, 9), (0, 0, -1), fov=(30, 30), near=2, far=10)
    bvh = bvhlab.build_bvh(suzanne, heuristic="pah", orientation="facing", area=area,
                           triangles=area.select_triangles(suzanne))
    df = bvh.construction()
    assert len(df) == bvh.node_count and df["index"].iloc[0] == 0
    assert df[df.leaf]["count"].sum() == bvh.triangle_count
    s = bvh.summary()
    assert s["node_count"] == bvh.node_count and s["leaf_count"] == bvh.leaf_count
    assert s["max_level"] == bvh.depth
    assert sum(k * v for k, v in s["leaf_size_histogram"].items()) == bvh.triangle_count
    assert s["pah_cost"] == pytest.approx(bvh.cost(area=area, tree="binary"))
    assert 0 <= s["fallback_share"] <= 1 and s["mean_orientations_tried"] >= 1
    phases = s["build_prepare_seconds"] + s["build_tree_seconds"] + s["build_reorder_seconds"]
    assert 0 < phases <= s["build_seconds"]
    for level in (1, 2, 3):
        assert 0 <= s[f"overlapping_pct_{level}"] <= 100
        assert 0 <= s[f"overlapping_pct_culled_{level}"] <= 100


def test_builds_over_a_subset_report_face_indices(suzanne):
    area = bvhlab.PlaneArea((-2.5, 1.2, 8), (0, 0, -1), size=(1, 1), depth=10)
    subset = area.select_triangles(suzanne)
    assert 0 < len(subset) < suzanne.triangle_count
    bvh = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, triangles=subset)
    assert set(bvh.prim_ids().tolist()) == set(subset.tolist())
    rays = area.sample_rays(5000, seed=2)
    local = bvh.intersect(rays)
    full = bvhlab.build_bvh(suzanne).intersect(rays)
    np.testing.assert_array_equal(local.prim, full.prim)  # every triangle the rays can meet is in the subset
    np.testing.assert_array_equal(local.t, full.t)


def test_bad_build_settings(suzanne):
    with pytest.raises(ValueError, match="needs an influence area"):
        bvhlab.build_bvh(suzanne, heuristic="pah")
    with pytest.raises(ValueError, match="needs an influence area"):
        bvhlab.build_bvh(suzanne, orientation="facing")
    with pytest.raises(ValueError, match="unknown orientation 'diagonal'"):
        bvhlab.build_bvh(suzanne, orientation="diagonal")
    with pytest.raises(ValueError, match="face index out of range"):
        bvhlab.build_bvh(suzanne, triangles=[0, 10**6])
    with pytest.raises(ValueError, match="'split_plane_quality_threshold' must be finite and >= 0"):
        bvhlab.build_bvh(suzanne, split_plane_quality_threshold=-1.0)
    with pytest.raises(ValueError, match=r"'max_levels' must be in \[1, 120\]"):
        bvhlab.build_bvh(suzanne, max_levels=500)


def test_sah_weight_blends_towards_sah(suzanne):
    area = bvhlab.PlaneArea((-2.5, 1.2, 8), (0, 0, -1), size=(4, 3), depth=10)
    pure = bvhlab.build_bvh(suzanne, heuristic="pah", area=area)
    full = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, sah_weight=1.0)
    sah = bvhlab.build_bvh(suzanne, heuristic="sah", orientation="all")
    assert full.nodes().tobytes() == sah.nodes().tobytes()  # w = 1 is SAH
    half = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, sah_weight=0.5)
    assert half.nodes().tobytes() not in (pure.nodes().tobytes(), sah.nodes().tobytes())
    with pytest.raises(ValueError, match="'sah_weight' must be in"):
        bvhlab.build_bvh(suzanne, heuristic="pah", area=area, sah_weight=2.0)
