"""The command line: info, trace and demo, and their errors."""

from pathlib import Path

import numpy as np
from PIL import Image
from typer.testing import CliRunner

import bvhlab
import bvhlab.experiment
from bvhlab.cli import app

runner = CliRunner()


def test_info():
    result = runner.invoke(app, ["--quiet", "info", str(bvhlab.scene_path("suzanne"))])
    assert result.exit_code == 0, result.output
    for word in ("triangles", "968", "bounds", "build time", "SAH cost", "depth", "memory"):
        assert word in result.output


def test_trace_writes_hits(tmp_path, suzanne):
    rays = bvhlab.rays.camera_for(suzanne.bounds, (40, 30))
    np.save(tmp_path / "rays.npy", rays)
    out = tmp_path / "hits.npz"
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                 str(tmp_path / "rays.npy"), "--out", str(out), "--stats"])
    assert result.exit_code == 0, result.output
    saved = np.load(out)
    want = bvhlab.build_bvh(suzanne).intersect(rays)
    np.testing.assert_array_equal(saved["t"], want.t)
    np.testing.assert_array_equal(saved["prim"], want.prim)
    assert "cost" in saved and "box_tests" in saved


def test_trace_reports_bad_rays(tmp_path):
    np.save(tmp_path / "rays.npy", np.zeros((3, 8), dtype=np.float32))
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                 str(tmp_path / "rays.npy"), "--out", str(tmp_path / "h.npz")])
    assert result.exit_code == 1
    assert "ray 0: direction is zero" in result.output
    np.save(tmp_path / "ints.npy", np.zeros((3, 8), dtype=np.int32))
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                 str(tmp_path / "ints.npy"), "--out", str(tmp_path / "h.npz")])
    assert result.exit_code == 1 and "ints.npy: rays must have a float dtype" in result.output
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--out", "h.npz"])
    assert result.exit_code == 1 and "give the rays: --rays FILE" in result.output


def test_trace_takes_rays_of_any_float_dtype_from_npy_and_parquet(tmp_path):
    import pandas as pd

    mesh = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
    rays = bvhlab.rays.camera_for(mesh.bounds, (40, 30))
    expected = bvhlab.build_bvh(mesh).intersect(rays)
    np.save(tmp_path / "rays64.npy", rays.astype(np.float64))
    # Parquet columns by name, in any order, other columns ignored.
    frame = pd.DataFrame(rays, columns=bvhlab.rays.COLUMNS)[list(reversed(bvhlab.rays.COLUMNS))]
    frame.assign(pixel=np.arange(len(rays))).to_parquet(tmp_path / "rays.parquet")
    for source, out in (("rays64.npy", "h.npz"), ("rays.parquet", "h.parquet")):
        result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                     str(tmp_path / source), "--out", str(tmp_path / out)])
        assert result.exit_code == 0, result.output
    assert np.array_equal(np.load(tmp_path / "h.npz")["t"], expected.t)
    hits = pd.read_parquet(tmp_path / "h.parquet")
    assert np.array_equal(hits["prim"].to_numpy(), expected.prim) and hits["hit"].sum() == expected.hit.sum()
    pd.DataFrame({"ox": [0.0]}).to_parquet(tmp_path / "bad.parquet")
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                 str(tmp_path / "bad.parquet"), "--out", str(tmp_path / "h.npz")])
    assert result.exit_code == 1 and "bad.parquet: columns oy, oz, tmin" in result.output


def test_trace_traces_an_areas_own_rays(tmp_path):
    experiment = Path(__file__).parents[2] / "experiments" / "quickstart.toml"
    mesh_path = bvhlab.scene_path("upstream/MonkeyModel")
    out = tmp_path / "area.npz"
    result = runner.invoke(app, ["--quiet", "trace", str(mesh_path), "--area", f"{experiment}:suzanne_oblique",
                                 "--count", "5000", "--seed", "3", "--stats", "--out", str(out)])
    assert result.exit_code == 0, result.output
    spec = bvhlab.experiment.read_area(experiment, "suzanne_oblique")
    rays = bvhlab.area.area_from_spec(spec).sample_rays(5000, seed=3)
    expected = bvhlab.build_bvh(bvhlab.load_mesh(mesh_path)).intersect(rays)
    written = np.load(out)
    assert np.array_equal(written["t"], expected.t) and "resolved_locally" in written
    result = runner.invoke(app, ["--quiet", "trace", str(mesh_path), "--area", f"{experiment}:nowhere",
                                 "--out", str(out)])
    assert result.exit_code == 1 and "areas.nowhere: no such area (the file has: random_parallel" in result.output


def test_info_reports_missing_file(tmp_path):
    result = runner.invoke(app, ["info", str(tmp_path / "none.obj")])
    assert result.exit_code == 1 and "no such mesh file" in result.output


def test_demo_writes_a_picture(tmp_path):
    out = tmp_path / "demo.png"
    result = runner.invoke(app, ["--quiet", "demo", "--scene", "suzanne", "--out", str(out),
                                 "--width", "160", "--height", "120"])
    assert result.exit_code == 0, result.output
    assert str(out) in result.output.replace("\n", "")
    image = np.asarray(Image.open(out))
    assert image.shape == (120, 160, 3)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # shaded, not blank
