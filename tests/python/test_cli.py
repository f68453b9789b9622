"""The command line: info, trace and demo, and their errors."""

import numpy as np
from PIL import Image
from typer.testing import CliRunner

import bvhlab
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
    np.save(tmp_path / "wide.npy", np.zeros((3, 8), dtype=np.float64))
    result = runner.invoke(app, ["--quiet", "trace", str(bvhlab.scene_path("suzanne")), "--rays",
                                 str(tmp_path / "wide.npy"), "--out", str(tmp_path / "h.npz")])
    assert result.exit_code == 1 and "float32" in result.output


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
