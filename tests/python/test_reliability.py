"""Defects found by trying bad inputs as a user would: each test here failed before its fix
(a crash, a silent wrong answer, or an error that did not name the problem)."""

import numpy as np
import pytest
from typer.testing import CliRunner

import bvhlab
from bvhlab.cli import app


@pytest.fixture(scope="module")
def scene(suzanne):
    lo, hi = suzanne.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    area = bvhlab.PlaneArea(c + np.array([0, 0, 1.1 * r]), (0, 0, -1), size=(2 * r, 2 * r), depth=2.2 * r)
    return bvhlab.Scene(suzanne, [area])


@pytest.mark.parametrize("index", [1, 7, -1, 2**40])
def test_local_bvh_index_out_of_range_is_an_index_error(scene, index):
    with pytest.raises(IndexError, match="out of range"):
        scene.local_bvh(index)


@pytest.mark.parametrize("index", [True, 0.0, "0", None])
def test_local_bvh_index_must_be_an_integer(scene, index):
    with pytest.raises(TypeError, match="integer index"):
        scene.local_bvh(index)


def test_local_bvh_core_checks_its_index_too(scene):
    with pytest.raises(IndexError, match="out of range"):
        scene._core.local(5)


@pytest.mark.parametrize("threads", [65537, 100_000, 2**31 - 1])
def test_absurd_thread_counts_are_refused_not_crashed(suzanne, threads):
    with pytest.raises(ValueError, match="threads must be an integer in"):
        bvhlab.build_bvh(suzanne, threads=threads)
    with pytest.raises(ValueError, match="threads must be an integer in"):
        bvhlab.Scene(suzanne, [], threads=threads)
    rays = bvhlab.rays.camera_for(suzanne.bounds, (4, 4))
    with pytest.raises(ValueError, match="at most 4096"):  # the core's own check
        bvhlab.build_bvh(suzanne)._core.intersect(rays, "closest", np.empty((16, 4), np.float32), None, None,
                                                   threads)


def test_run_refuses_absurd_threads_before_anything_runs(tmp_path):
    experiment = bvhlab.Experiment.from_toml("experiments/quickstart.toml")
    with pytest.raises(ValueError, match="threads must be an integer in"):
        experiment.run(progress=False, threads=1_000_000)


@pytest.mark.parametrize("selection", [[], np.array([], dtype=np.int64), np.array([], dtype=np.uint32)])
def test_an_empty_selection_is_an_empty_tree(suzanne, selection):
    for width in (2, 4, 8):
        bvh = bvhlab.build_bvh(suzanne, triangles=selection, width=width)
        assert bvh.triangle_count == 0 and bvh.node_count == 0
        hits = bvh.intersect(bvhlab.rays.camera_for(suzanne.bounds, (16, 16)))
        assert not hits.hit.any()


def test_obj_face_index_zero_names_the_line(tmp_path):
    path = tmp_path / "zero.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 0 1 2\n")
    with pytest.raises(bvhlab.MeshError, match=r"zero\.obj: line 6: face index 0 \(OBJ indices start at 1\)"):
        bvhlab.load_mesh(path)
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1 2/1/1 0/1/1\n")
    with pytest.raises(bvhlab.MeshError, match="line 4: face index 0"):
        bvhlab.load_mesh(path)


def test_obj_face_index_beyond_the_vertices_names_the_line(tmp_path):
    path = tmp_path / "far.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")
    with pytest.raises(bvhlab.MeshError, match="line 5: face index 9 refers to no vertex"):
        bvhlab.load_mesh(path)


def test_obj_indices_that_only_look_like_zero_still_load(tmp_path):
    path = tmp_path / "ten.obj"
    path.write_text("".join(f"v {i} {i % 3} {i % 5}\n" for i in range(12)) + "f 10 11 12\nf -1 -2 -3\n")
    assert bvhlab.load_mesh(path).triangle_count == 2


def test_ply_face_index_out_of_range_is_refused_at_load(tmp_path):
    path = tmp_path / "bad.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 7\n")
    with pytest.raises(bvhlab.MeshError, match=r"bad\.ply: face 1 has vertex indices \[0, 1, 7\], out of range"):
        bvhlab.load_mesh(path)


def test_obj_with_bytes_that_are_not_utf8_in_a_comment_loads(tmp_path):
    path = tmp_path / "latin1.obj"
    path.write_bytes(b"# made by \xe9diteur \xff\xfe\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert bvhlab.load_mesh(path).triangle_count == 1


def test_cli_errors_print_user_text_verbatim(tmp_path):
    missing = tmp_path / "[bold]scan[/bold].obj"
    result = CliRunner().invoke(app, ["--quiet", "info", str(missing)])
    assert result.exit_code == 1
    assert "[bold]scan[/bold].obj" in result.output
    assert "MarkupError" not in result.output
