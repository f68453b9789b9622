"""Experiments: schema checks that name the file and key, measurement, sweeps, Dask, plots."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import bvhlab
from bvhlab.experiment import Experiment, ExperimentError, expand_sweep

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "experiments" / "quickstart.toml"

SMALL = """
[experiment]
name = "small"
seed = 3
per_ray = true

[meshes.monkey]
path = "bundled:upstream/MonkeyModel"
scale = 1.0

[areas.front]
kind = "plane"
center = [0, 0, 2]
direction = [0, 0, -1]
size = [1.8, 1.8]
depth = 10

[areas.eye]
kind = "point"
eye = [2, -1.2, 4]
direction = [-0.45, 0.3, -1]
fov = [30, 30]
near = 2
far = 10
distribution = "solid_angle"

[builds.pah]
local = { heuristic = "pah", orientation = "all" }
top_level = "list"

[builds.sah]
local = { heuristic = "sah", orientation = "longest" }

[[cases]]
name = "front"
scene = "monkey"
area = "front"
rays = { count = 40000 }

[[cases]]
name = "eye"
scene = "monkey"
area = "eye"
rays = { count = 40000, seed = 7 }
"""


def write(tmp_path, text, name="exp.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_small_experiment_measures_what_it_predicts(tmp_path):
    assert bvhlab.Experiment is Experiment
    result = bvhlab.Experiment.from_toml(write(tmp_path, SMALL)).run(progress=False)
    r = result.results
    assert len(r) == 4 and set(r.heuristics) == {"pah+all", "sah+lsph"}
    for col in ("scene", "kind", "case", "heuristics", "estimated_pah_cost", "estimated_sah_cost",
                "real_cost_with_fallback", "intersections_with_fallback", "real_cost_without_fallback",
                "intersections_without_fallback", "only_fallback_cost", "fallback_bvh_cost", "hit_percentage",
                "overlapping_pct_1", "overlapping_pct_culled_1", "max_level", "closest_cost_with_fallback",
                "lookup_cost", "h", "h_star", "verdict", "node_count", "leaf_count", "memory_local_bytes",
                "estimated_closest_cost", "closest_estimate_error", "estimated_closest_reach_cost",
                "closest_reach_estimate_error", "any_cost_without_fallback", "any_cost_with_fallback",
                "estimated_any_cost", "any_estimate_error", "local_query_kept"):
        assert col in r.columns, col
    # The closest- and any-hit predictions trace the visibility's cell rays: close to the measured
    # costs; P_reach's sum is a little below the closest-hit cost (docs/visibility.md).
    for estimate, measured in (("estimated_closest_cost", "closest_cost_without_fallback"),
                               ("estimated_any_cost", "any_cost_without_fallback")):
        ratio = r[estimate] / r[measured]
        assert ((ratio > 0.93) & (ratio < 1.07)).all(), (estimate, ratio.tolist())
    ratio = r.estimated_closest_reach_cost / r.closest_cost_without_fallback
    assert ((ratio > 0.8) & (ratio < 1.05)).all(), ratio.tolist()
    assert (r.estimated_closest_reach_cost <= r.estimated_closest_cost * 1.02).all()
    # The PAH estimate is the expected all-hits cost of the area's rays (4 sigma).
    rays = result.rays
    for (_, row), (_, g) in zip(r.iterrows(), rays.groupby(["name", "build"], sort=False), strict=True):
        sigma = g.all_hits_cost.std() / np.sqrt(len(g))
        assert abs(row.estimated_pah_cost - row.real_cost_without_fallback) < 4 * sigma + 1e-9
    # Answers equal the global BVH's.
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/MonkeyModel"))
    spec, case = Experiment.from_toml(write(tmp_path, SMALL)).cases[0]
    area = bvhlab.area.area_from_spec(spec.areas[case.area])
    sampled = area.sample_rays(case.rays["count"], seed=case.rays["seed"])
    want = bvhlab.build_bvh(mesh).intersect(sampled)
    got = rays[(rays.name == case.name) & (rays.build == case.build)]
    np.testing.assert_array_equal(got.t.to_numpy(), want.t)
    np.testing.assert_array_equal(got.prim.to_numpy(), want.prim)
    # Deterministic for a given seed.
    again = Experiment.from_toml(write(tmp_path, SMALL)).run(progress=False).results
    np.testing.assert_array_equal(again.real_cost_with_fallback, r.real_cost_with_fallback)


def test_every_file_is_written_and_no_plot_is_blank(tmp_path):
    result = Experiment.from_toml(QUICKSTART, {"cases.rays.count": 3000}).run(progress=False)
    written = result.write(tmp_path / "out")
    names = {p.name for p in written}
    assert {"results.csv", "construction.parquet", "rays.parquet", "report.md", "predicted_vs_measured.png",
            "cost_per_configuration.png", "overlap_per_level.png", "h_vs_h_star.png", "comparison.png"} <= names
    assert sum(n.startswith("heatmap_") for n in names) == result.results.name.nunique()  # one per case
    for p in written:
        assert p.exists() and p.stat().st_size > 0
        if p.suffix == ".png":
            pixels = np.asarray(Image.open(p).convert("L"))
            assert pixels.std() > 5, p.name  # not a blank image
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## pah_spfh against sah_spfh" in report and "Mean cost per heuristic pair" in report and "![" in report


def test_overrides_and_sweeps(tmp_path):
    exp = Experiment.from_toml(QUICKSTART, ["cases.rays.count=1234", "builds.pah_spfh.local.bins=16"])
    assert {c.rays["count"] for _, c in exp.cases} == {1234}
    assert exp.specs[0].builds["pah_spfh"]["local"]["bins"] == 16
    text = SMALL + '\n[sweep]\n"builds.pah.local.bins" = [8, 16, 40]\n"cases.rays.jitter_deg" = [0.0, 2.0]\n'
    exp = Experiment.from_toml(write(tmp_path, text))
    assert len(exp.specs) == 6 and len(exp.cases) == 6 * 4
    points = {(s.builds["pah"]["local"]["bins"], s.cases[0].rays["jitter_deg"]) for s in exp.specs}
    assert points == {(b, j) for b in (8, 16, 40) for j in (0.0, 2.0)}
    docs = expand_sweep({"a": {"b": 1}, "sweep": {"a.b": [1, 2]}}, "x")
    assert [d["a"]["b"] for d, _ in docs] == [1, 2]
    result = Experiment.from_toml(write(tmp_path, text), {"cases.rays.count": 500}).run(progress=False)
    assert {"sweep_builds.pah.local.bins", "sweep_cases.rays.jitter_deg"} <= set(result.results.columns)


@pytest.mark.parametrize("edit, where", [
    (("[builds.sah]", "[builds.sah]\nlocal_ = 3"), r"exp\.toml: builds\.sah\.local_: unknown key"),
    (('path = "bundled:upstream/MonkeyModel"', 'path = "missing.obj"'),
     r"exp\.toml: meshes\.monkey\.path: no such file"),
    (("count = 40000 }", "count = -4 }"), r"exp\.toml: cases\[0\]\.rays\.count: must be >= 1, got -4"),
    (("depth = 10", "depth = nan"), r"exp\.toml: areas\.front\.depth: must be finite"),
    (("scale = 1.0", 'scale = "big"'), r"exp\.toml: meshes\.monkey\.scale: expected a number"),
    (("far = 10", "far = 1"), r"exp\.toml: areas\.eye: near \(2\) must be less than far \(1\)"),
    (('distribution = "solid_angle"', 'distribution = "cosine"'), r"areas\.eye\.distribution: unknown value 'cosine'"),
    (('orientation = "all"', 'orientation = "diagonal"'), r"builds\.pah\.local\.orientation: unknown value"),
    (('top_level = "list"', 'top_level = "bsp"'), r"builds\.pah\.top_level: unknown value 'bsp'"),
    (('area = "front"', 'area = "back"'), r"cases\[0\]\.area: unknown value 'back'"),
    (("[experiment]", "[experimnt]\n[experiment]"), r"exp\.toml: experimnt: unknown key"),
    (('local = { heuristic = "pah", orientation = "all" }', 'local = { heuristic = "pah", bins = 1 }'),
     r"builds\.pah\.local: build parameter 'bins' must be in \[2, 256\]"),
    (('local = { heuristic = "pah", orientation = "all" }', 'local = { heuristic = "pah", quality = "best" }'),
     r"builds\.pah\.local\.quality: unknown value 'best'"),
    (('local = { heuristic = "pah", orientation = "all" }', 'local = { heuristic = "pah", reference_budget = 20.0 }'),
     r"builds\.pah\.local: build parameter 'reference_budget' must be in \[0, 16\]"),
    (('local = { heuristic = "pah", orientation = "all" }', 'local = { heuristic = "pah", query = "first" }'),
     r"builds\.pah\.local\.query: unknown value 'first'"),
    (('local = { heuristic = "pah", orientation = "all" }', 'local = { heuristic = "sah", query = "closest" }'),
     r"builds\.pah\.local: query 'closest' builds on the area's P and P_reach: it needs heuristic 'pah'"),
    (('local = { heuristic = "pah", orientation = "all" }',
      'local = { heuristic = "pah", query = "closest", visibility_resolution = 0 }'),
     r"builds\.pah\.local\.visibility_resolution: must be in \[1, 2048\], got 0"),
])
def test_schema_errors_name_the_file_and_key(tmp_path, edit, where):
    old, new = edit
    assert old in SMALL
    with pytest.raises(ExperimentError, match=where):
        Experiment.from_toml(write(tmp_path, SMALL.replace(old, new, 1)))


def test_a_build_takes_local_trees_for_closest_hits(tmp_path):
    text = SMALL.replace('local = { heuristic = "pah", orientation = "all" }',
                         'local = { heuristic = "pah", orientation = "all", query = "closest", '
                         'visibility_resolution = 64 }')
    r = Experiment.from_toml(write(tmp_path, text), {"cases.rays.count": 2000}).run(progress=False)
    assert len(r.results) > 0 and (r.results["heuristics"] == "pah+all/closest").any()
    with pytest.raises(ExperimentError, match=r"builds\.sah\.global\.query: unknown key"):
        text = SMALL.replace("[builds.sah]", '[builds.sah]\nglobal = { query = "closest" }')
        Experiment.from_toml(write(tmp_path, text))


def test_builds_take_a_quality_preset_and_the_modern_builder_parameters(tmp_path):
    text = SMALL.replace('local = { heuristic = "pah", orientation = "all" }',
                         'local = { heuristic = "pah", orientation = "all", quality = "high", optimize = 1 }')
    r = Experiment.from_toml(write(tmp_path, text), {"cases.rays.count": 2000}).run(progress=False)
    assert len(r.results) > 0
    spec = Experiment.from_toml(write(tmp_path, text)).specs[0]
    assert spec.builds["pah"]["local"]["quality"] == "high" and spec.builds["pah"]["local"]["optimize"] == 1


def test_camera_and_random_ray_casters(tmp_path):
    camera = 'rays = { kind = "camera", eye = [0, 0, 5], target = [0, 0, 0], fov = 30, resolution = [40, 30] }'
    text = SMALL.replace("rays = { count = 40000, seed = 7 }", camera)
    text = text.replace("rays = { count = 40000 }", 'rays = { kind = "random", count = 3000, seed = 2 }')
    r = Experiment.from_toml(write(tmp_path, text)).run(progress=False)
    rays = r.rays
    assert set(rays.groupby("name").size()) == {2 * 1200, 2 * 3000}
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/MonkeyModel"))
    cam = bvhlab.rays.perspective([0, 0, 5], [0, 0, 0], 30, (40, 30))
    got = rays[(rays.name == "eye") & (rays.build == "pah")]
    np.testing.assert_array_equal(got.t.to_numpy(), bvhlab.build_bvh(mesh).intersect(cam).t)
    with pytest.raises(ExperimentError, match=r"cases\[1\]\.rays\.kind: unknown value 'lidar'"):
        Experiment.from_toml(write(tmp_path, SMALL.replace("rays = { count = 40000, seed = 7 }",
                                                           'rays = { kind = "lidar" }')))


def test_rays_from_files(tmp_path):
    import pandas as pd

    area = bvhlab.PlaneArea(center=(0, 0, 2), direction=(0, 0, -1), size=(1.8, 1.8), depth=10)
    front = area.sample_rays(2000, seed=4)
    camera = bvhlab.rays.perspective([0, 0, 5], [0, 0, 0], 30, (40, 30)).astype(np.float64)
    (tmp_path / "rays").mkdir()
    pd.DataFrame(front, columns=bvhlab.rays.COLUMNS).to_parquet(tmp_path / "rays" / "front.parquet")
    np.save(tmp_path / "rays" / "camera.npy", camera)
    text = SMALL.replace("rays = { count = 40000 }", 'rays = { file = "rays/front.parquet" }')
    text = text.replace("rays = { count = 40000, seed = 7 }", 'rays = { kind = "file", file = "rays/camera.npy" }')
    r = Experiment.from_toml(write(tmp_path, text)).run(progress=False)
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/MonkeyModel"))
    for name, rays in (("front", front), ("eye", camera)):
        got = r.rays[(r.rays.name == name) & (r.rays.build == "pah")]
        np.testing.assert_array_equal(got.t.to_numpy(), bvhlab.build_bvh(mesh).intersect(rays).t)
    with pytest.raises(ExperimentError, match=r"cases\[0\]\.rays\.file: no such file 'rays/none.npy'"):
        Experiment.from_toml(write(tmp_path, text.replace("rays/front.parquet", "rays/none.npy")))
    with pytest.raises(ExperimentError, match=r"cases\[0\]\.rays\.file: expected a .npy or .parquet file"):
        Experiment.from_toml(write(tmp_path, text.replace("rays/front.parquet", "rays/front.csv")))
    with pytest.raises(ExperimentError, match=r"cases\[0\]\.rays\.count: unknown key"):
        Experiment.from_toml(write(tmp_path, text.replace('{ file = "rays/front.parquet" }',
                                                          '{ file = "rays/front.parquet", count = 3 }')))


def test_bad_files_and_overrides(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such experiment file"):
        Experiment.from_toml(tmp_path / "none.toml")
    with pytest.raises(ExperimentError, match="not valid TOML"):
        Experiment.from_toml(write(tmp_path, "[experiment\nname = 1"))
    with pytest.raises(ExperimentError, match="expected KEY=VALUE"):
        Experiment.from_toml(QUICKSTART, ["cases.rays.count"])
    with pytest.raises(ExperimentError, match="sweep.cases.rays.count: expected a non-empty list"):
        Experiment.from_toml(write(tmp_path, SMALL + "\n[sweep]\n\"cases.rays.count\" = 5\n"))


def test_dask_run_equals_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    exp = Experiment.from_toml(QUICKSTART, {"cases.rays.count": 2000, "experiment.per_ray": False})
    local = exp.run(progress=False).results
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        remote = exp.run(progress=False, dask=client).results
    timing = [c for c in local.columns if "seconds" in c]
    assert local.drop(columns=timing).equals(remote.drop(columns=timing))


def test_cli_run(tmp_path):
    from typer.testing import CliRunner

    from bvhlab.cli import app

    result = CliRunner().invoke(app, ["--quiet", "run", str(QUICKSTART), "--out", str(tmp_path / "o"),
                                      "--set", "cases.rays.count=1000", "--no-plots"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "o" / "results.csv").exists()
    bad = CliRunner().invoke(app, ["run", str(QUICKSTART), "--out", str(tmp_path / "o"), "--set",
                                   "cases.rays.count=0"])
    assert bad.exit_code == 1 and "cases[0].rays.count" in bad.output
