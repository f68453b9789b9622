"""Defects found by trying bad inputs as a user would: each test here failed before its fix
(a crash, a silent wrong answer, or an error that did not name the problem)."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import bvhlab
import bvhlab.rundir
from bvhlab.cli import app

QUICKSTART = Path(__file__).resolve().parents[2] / "experiments" / "quickstart.toml"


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
        bvhlab.build_bvh(suzanne)._core.intersect(rays, "closest", **bvhlab.bvh.answer_arrays(16), stats=None,
                                                   counts=None, threads=threads)


def test_run_refuses_absurd_threads_before_anything_runs(tmp_path):
    experiment = bvhlab.Experiment.from_toml(QUICKSTART)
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


@pytest.mark.parametrize("size", [1e20, 1e12, 1.0, 1e-12])
@pytest.mark.parametrize("window", [1e-20, 1e-6, 2.0, 1e6])
def test_probability_is_a_probability_at_extreme_size_ratios(size, window):
    lo, hi = np.full(3, -size, np.float32), np.full(3, size, np.float32)
    for area in (bvhlab.PlaneArea((0, 0, 5), (0, 0, -1), size=(window, window), depth=10),
                 bvhlab.PointArea((0, 0, 5), (0, 0, -1), fov=(50, 50), near=1e-3, far=10)):
        p = float(np.asarray(area.probability(lo, hi)).ravel()[0])
        assert 0.0 <= p <= 1.0, (type(area).__name__, size, window, p)
        if size >= 1e12:  # the box holds the whole volume: every ray meets it
            assert p == 1.0
    tiny = bvhlab.PlaneArea((0, 0, 5), (0, 0, -1), size=(1e-20, 1e-20), depth=10)
    assert float(np.asarray(tiny.probability(np.full(3, -1, np.float32), np.ones(3, np.float32))).ravel()[0]) == 1.0


@pytest.mark.parametrize("scale", [1e19, 3e20, 1e30])
def test_coordinates_whose_areas_overflow_are_refused(scale):
    mesh = bvhlab.Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64) * scale, [[0, 1, 2]])
    with pytest.raises(bvhlab.MeshError, match="beyond"):
        bvhlab.build_bvh(mesh)


def test_large_but_representable_coordinates_build_a_sane_tree():
    rng = np.random.default_rng(1)
    mesh = bvhlab.Mesh(rng.random((3000, 3)) * 1e17, np.arange(3000).reshape(-1, 3))
    bvh = bvhlab.build_bvh(mesh)
    assert np.isfinite(bvh.cost()) and bvh.depth < 40


@pytest.mark.parametrize("jitter", [-1.0, float("nan"), 181.0, 91.0, float("inf"), "5", True])
def test_bad_jitter_is_refused(jitter):
    area = bvhlab.PlaneArea((0, 0, 5), (0, 0, -1), size=(2, 2), depth=10)
    point = bvhlab.PointArea((0, 0, 5), (0, 0, -1), fov=(50, 50), near=1, far=10)
    for a in (area, point):
        with pytest.raises((ValueError, TypeError), match="jitter_deg"):
            a.sample_rays(10, jitter_deg=jitter)


@pytest.mark.parametrize("params", [dict(resolution=2.5), dict(resolution="8"), dict(max_depth=13),
                                    dict(max_depth=-1), dict(resolution=True), dict(resolution=0)])
def test_bad_top_level_parameters_are_refused(suzanne, params):
    lo, hi = suzanne.bounds.astype(np.float64)
    area = bvhlab.PlaneArea((lo + hi) / 2 + np.array([0, 0, 3.0]), (0, 0, -1), size=(3, 3), depth=6)
    with pytest.raises((ValueError, TypeError), match="top-level parameter"):
        bvhlab.Scene(suzanne, [area], top_level="grid", top_level_params=params)


def test_the_experiment_checker_uses_the_cores_ranges():
    with pytest.raises(bvhlab.ExperimentError, match="max_depth"):
        bvhlab.Experiment.from_toml(QUICKSTART, ["builds.*.top_level_params.max_depth=13"])


def test_an_octree_too_deep_for_memory_is_refused_not_allocated(suzanne):
    lo, hi = suzanne.bounds.astype(np.float64)
    # Oblique volumes: their faces cut many octree cells at every level.
    areas = [bvhlab.PointArea((lo + hi) / 2 + np.array([3.0, 2.0, 4.0]), (-3, -2, -4), fov=(40, 30), near=0.5, far=9),
             bvhlab.PlaneArea((lo + hi) / 2 + np.array([-3.0, 1.0, 2.0]), (3, -1, -2), size=(2, 2), depth=7)]
    with pytest.raises(ValueError, match="smaller max_depth"):
        bvhlab.Scene(suzanne, areas, top_level="octree", top_level_params=dict(max_depth=12))


@pytest.fixture(scope="module")
def small_run():
    return bvhlab.Experiment.from_toml(QUICKSTART, {"cases.rays.count": 300}).run(progress=False, viewer=False)


def test_names_that_are_not_plain_identifiers_are_refused(tmp_path):
    text = open(QUICKSTART).read().replace("[meshes.suzanne]", '[meshes."../../../escaped"]', 1)
    assert "escaped" in text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(bvhlab.ExperimentError, match=r"meshes\.\.\./\.\./\.\./escaped.*names must be"):
        bvhlab.Experiment.from_toml(path)


def test_a_run_replaces_its_directory_as_a_whole(small_run, tmp_path):
    out = tmp_path / "out"
    small_run.write(out, plots=False)
    (out / "stale.png").write_text("from an earlier run")
    small_run.write(out, plots=False)
    assert not (out / "stale.png").exists()
    manifest = bvhlab.rundir.check_run_directory(out)
    assert manifest["status"] == "complete" and "results.csv" in manifest["files"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_a_directory_of_other_files_is_refused_without_force(small_run, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(FileExistsError, match="not a bvhlab run"):
        small_run.write(out, plots=False)
    assert (out / "thesis.tex").exists()
    small_run.write(out, plots=False, force=True)
    assert not (out / "thesis.tex").exists() and (out / "run.json").exists()


def test_a_file_cut_short_is_found(small_run, tmp_path):
    out = tmp_path / "out"
    small_run.write(out, plots=False)
    with open(out / "results.csv", "r+") as f:
        f.truncate(10)
    with pytest.raises(ValueError, match="results.csv: missing or not as the run wrote it"):
        bvhlab.rundir.check_run_directory(out)


def test_an_interrupted_write_leaves_the_directory_as_it_was(small_run, tmp_path, monkeypatch):
    out = tmp_path / "out"
    small_run.write(out, plots=False)
    before = sorted(p.name for p in out.iterdir())

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("bvhlab.report.write_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        small_run.write(out, plots=False)
    assert sorted(p.name for p in out.iterdir()) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_run_with_out_a_file_fails_before_computing(tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("x")
    result = CliRunner().invoke(app, ["run", str(QUICKSTART), "--out", str(target), "--no-plots"])
    assert result.exit_code == 1
    assert "exists and is not a directory" in result.output and "rows in" not in result.output
