"""Paper mode: the original's random draws, caster and switches, and the reproduction of its
published figures on the scenes that are its own (docs/reproduction.md)."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import bvhlab
from bvhlab.cli import app
from bvhlab.experiment import Experiment, ExperimentError
from bvhlab.paper import SWITCHES, mt19937_uniform, paper_random_triangles, paper_rays
from bvhlab.reproduction import HELD, compare, published

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "experiments" / "paper.toml"


def test_uniform_draws_are_std_mt19937s():
    # std::mt19937(1)'s first words are 1791095845, 4282876139, 3093770124, 4005303368, and
    # std::uniform_real_distribution<double> makes (low + high 2^32) / 2^64 of each pair.
    u = mt19937_uniform(1, 2)
    assert u[0] == (1791095845 + 4282876139 * 2.0**32) / 2.0**64
    assert u[1] == (3093770124 + 4005303368 * 2.0**32) / 2.0**64


def test_random_soups_are_one_stream():
    both = paper_random_triangles(7, 1, 0, ([0, 0, 0], [10, 10, 10]), 1.0)
    tail = paper_random_triangles(4, 1, 3, ([0, 0, 0], [10, 10, 10]), 1.0)
    np.testing.assert_array_equal(both[3:], tail)
    assert both.dtype == np.float32 and both.shape == (7, 3, 3)
    assert (both[:, 0] >= 0).all() and (both[:, 0] <= 10).all()
    assert (np.abs(both[:, 1] - both[:, 0]) <= 1 + 1e-6).all() and (np.abs(both[:, 2] - both[:, 1]) <= 1 + 1e-6).all()


def test_paper_rays_start_on_the_rectangle_and_the_near_plane():
    plane = bvhlab.PlaneArea((1, 2, 3), (-0.45, 0.3, -1), size=(4, 3), depth=10)
    rays = paper_rays(plane, 500, seed=4)
    n = np.asarray(plane.direction) / np.linalg.norm(plane.direction)
    o = rays[:, :3] - np.asarray(plane.center)
    np.testing.assert_allclose(o @ n, 0, atol=1e-5)
    np.testing.assert_allclose(rays[:, 4:7], np.tile(n, (500, 1)), atol=1e-6)
    assert np.isinf(rays[:, 7]).all() and (np.linalg.norm(o, axis=1) <= np.hypot(2, 1.5) + 1e-4).all()
    point = bvhlab.PointArea((2, -1.2, 4), (-0.45, 0.3, -1), fov=(30, 20), near=2, far=10)
    rays = paper_rays(point, 500, seed=4)
    f = np.asarray(point.direction) / np.linalg.norm(point.direction)
    d = rays[:, 4:7] / np.linalg.norm(rays[:, 4:7], axis=1)[:, None]
    np.testing.assert_allclose((rays[:, :3] - np.asarray(point.eye)) @ f, 2, atol=1e-5)
    # Yaw and pitch within half the fields of view: the angle to the axis at most their hypotenuse.
    assert (np.degrees(np.arccos(np.clip(d @ f, -1, 1))) <= np.hypot(15, 10) + 1e-3).all()
    assert np.isinf(rays[:, 7]).all()


def test_compat_paper_turns_on_every_switch_and_each_can_be_turned_off():
    on = Experiment.from_toml(PAPER, ['builds.*.compat="paper"', "builds.*.paper_rays=false"]).specs[0]
    build = on.builds["pah_spfh"]
    assert build["paper"] == {name: name != "paper_rays" for name in SWITCHES}
    assert build["compat"] == "paper"
    assert build["local"]["paper_splits"] and build["local"]["paper_probability"]
    assert build["local"]["always_split"] and build["local"]["max_triangles_per_leaf"] == 1
    assert build["global"]["paper_splits"] and "paper_probability" not in build["global"]
    off = Experiment.from_toml(PAPER).specs[0].builds["pah_spfh"]
    assert not any(off["paper"].values()) and off["compat"] is None
    with pytest.raises(ExperimentError, match=r"builds\.pah_spfh\.paper_octree: expected true or false, got 3"):
        Experiment.from_toml(PAPER, ["builds.pah_spfh.paper_octree=3"])


def test_paper_estimate_leaves_out_the_root_test(suzanne):
    bvh = bvhlab.build_bvh(suzanne, width=2)
    assert bvh.cost(compat="paper") == pytest.approx(bvh.cost() - bvh.params["c_box"])
    area = bvhlab.PlaneArea((0, 0, 2), (0, 0, -1), size=(1.8, 1.8), depth=10)
    pah = bvhlab.build_bvh(suzanne, heuristic="pah", area=area, width=2)
    exact = pah.paper_cost(area, probability=False, root_test=True)
    assert exact == pytest.approx(pah.cost(area=area, tree="binary"))
    assert pah.cost(area=area, compat="paper") == pah.paper_cost(area)
    with pytest.raises(bvhlab.ParameterError, match="unknown compat 'papers'"):
        bvh.cost(compat="papers")


def test_scene_with_the_paper_octree_saves_and_loads(tmp_path):
    suzanne = bvhlab.load_mesh(bvhlab.scene_path("upstream/MonkeyModel"))
    area = bvhlab.PlaneArea((0, 0, 2), (0, 0, -1), size=(1.8, 1.8), depth=10)
    scene = bvhlab.Scene(suzanne, [area], compat="paper", paper_octree=True)
    rays = paper_rays(area, 2000, seed=1)
    hits = scene.trace(rays, mode="closest", stats=True)
    back = bvhlab.load_scene(scene.save(tmp_path / "s.bvhscene"))
    assert back.paper_octree
    again = back.trace(rays, mode="closest", stats=True)
    np.testing.assert_array_equal(hits.prim, again.prim)
    np.testing.assert_array_equal(hits.local_box_tests, again.local_box_tests)
    with pytest.raises(TypeError, match="paper_octree must be True or False"):
        bvhlab.Scene(suzanne, [area], paper_octree=1)


def test_published_tables_are_read_and_matched():
    p = published()
    assert len(p) == 256 and p.test.is_unique
    assert set(p.scene) == {"random100", "random1000", "suzanne", "cottage", "cottage_walls", "wood", "crowd", "sponza"}
    assert (p[(p.variant == "Longest") & (p.kind == "point")].build == "point_longest_as_run").all()
    assert (p.case_name == "suzanne-plane-oblique-longest").sum() == 1


def test_paper_mode_reproduces_the_published_figures_on_the_originals_scenes(tmp_path):
    """Suzanne and Random100, every heuristic pair, in paper mode: the estimates the published
    ones to 1%, the measured all-hits costs to 10% (the published ones are means of 1000 rays)."""
    exp = Experiment.from_toml(PAPER, ['builds.*.compat="paper"', "cases.rays.count=4000"])
    result = exp.restricted(["suzanne", "random100"]).run(progress=False, viewer=False).results
    m = compare(result)
    assert len(m) == 2 * 8 * 4 and m.held.all() and set(m.scene) <= set(HELD)
    np.testing.assert_allclose(m.estimated_pah_cost_ratio, 1, atol=0.01)
    np.testing.assert_allclose(m.estimated_sah_cost_ratio, 1, atol=0.01)
    np.testing.assert_allclose(m.real_cost_without_fallback_ratio, 1, atol=0.1)
    assert abs(np.median(m.real_cost_without_fallback_ratio) - 1) < 0.03
    # And the command compares a run it is given.
    result.to_csv(tmp_path / "results.csv", index=False)
    out = tmp_path / "rep"
    r = CliRunner().invoke(app, ["--quiet", "reproduce", str(PAPER), "--out", str(out), "--results",
                                 str(tmp_path / "results.csv")])
    assert r.exit_code == 0, r.output
    assert "pah+spfh" in (out / "reproduction.md").read_text() and (out / "comparison.csv").is_file()
    assert (out / "reproduction.png").stat().st_size > 10_000
