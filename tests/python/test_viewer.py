"""The viewer's data (exact P and costs per node, cells, ray segments, heat maps, the files
`bvhlab run` writes) and `bvhlab view`'s server. The page itself is tested in a browser by
viewer/tests (make test-viewer)."""

import json
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import trimesh

import bvhlab
from bvhlab.experiment import Experiment
from bvhlab.viewdata import (
    CELL_COLUMNS,
    NODE_COLUMNS,
    RAY_COLUMNS,
    heat_grid,
    node_table,
    ray_table,
    visibility_grid,
    window_corners,
)
from bvhlab.viewer import ViewerError, case_query, load_manifest, make_server

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "experiments" / "quickstart.toml"
COL = {c: i for i, c in enumerate(NODE_COLUMNS)}


def areas_around(mesh):
    lo, hi = mesh.bounds
    c, e = (lo + hi) / 2, hi - lo
    return [bvhlab.PlaneArea(center=[c[0], c[1], hi[2] + 0.01], direction=[0.1, 0, -1], size=[0.6 * e[0], 0.5 * e[1]],
                             depth=1.2 * e[2]),
            bvhlab.PointArea(eye=c + [0.2 * e[0], 0, 2 * e[2]], direction=[0, 0.1, -1], fov=[25, 20], near=e[2],
                             far=4 * e[2], distribution="angles")]


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("heuristic", ["sah", "pah"])
def test_node_table_is_the_tree_with_exact_probabilities_and_costs(bunny, which, heuristic):
    area = areas_around(bunny)[which]
    bvh = bvhlab.build_bvh(bunny, heuristic=heuristic, area=area if heuristic == "pah" else None)
    full, levels = node_table(bvh, area, max_depth=200)
    assert len(full) == bvh.node_count and levels[-1] == len(full) and len(levels) == bvh.depth + 2
    root = full[0]
    # P(root) (C_box + cost(root)) is the PAH estimate; the same under SA(n)/SA(root) is SAH's.
    pah, sah = bvh.cost(area=area, tree="binary"), bvh.cost(tree="binary")
    assert root[COL["p"]] * (bvh.c_box + root[COL["cost"]]) == pytest.approx(pah, rel=1e-5)
    assert root[COL["p_sa"]] * (bvh.c_box + root[COL["cost_sa"]]) == pytest.approx(sah, rel=1e-5)
    assert root[COL["triangles"]] == bvh.triangle_count
    np.testing.assert_allclose(full[:, COL["p"]], area.probability(full[:, 0:3], full[:, 3:6]), rtol=1e-6)
    inner = np.flatnonzero(full[:, COL["left"]] >= 0)
    left, right = full[inner, COL["left"]].astype(int), full[inner, COL["right"]].astype(int)
    assert len(inner) + (full[:, COL["left"]] == -1).sum() == len(full) and len(inner) == bvh.leaf_count - 1
    np.testing.assert_array_equal(full[left, COL["triangles"]] + full[right, COL["triangles"]],
                                  full[inner, COL["triangles"]])
    assert np.all(full[left, COL["depth"]] == full[inner, COL["depth"]] + 1)
    for child in (left, right):  # children inside their parent; levels are contiguous
        assert np.all(full[child, 0:3] >= full[inner, 0:3]) and np.all(full[child, 3:6] <= full[inner, 3:6])
    assert np.all(np.diff(full[:, COL["depth"]]) >= 0)
    # Cut at a depth: the same rows, children below it marked -2.
    cut, cut_levels = node_table(bvh, area, max_depth=4)
    assert cut_levels == levels[:6] and len(cut) == levels[5]
    np.testing.assert_array_equal(cut[:, :COL["left"]], full[:len(cut), :COL["left"]])
    below = (full[:len(cut), COL["left"]] >= len(cut))
    np.testing.assert_array_equal(cut[below, COL["left"]], -2)


def test_the_visibility_grid_is_the_first_hit_depth_of_the_cell_rays(bunny):
    bvh = bvhlab.build_bvh(bunny)
    for area in areas_around(bunny):
        grid = visibility_grid(area, bvh, bins=16)
        vis = area.visibility(bvh, resolution=16)
        hits = bvh.intersect(vis.rays)
        assert [d is not None for d in grid] == hits.hit.tolist()
        np.testing.assert_allclose([d for d in grid if d is not None], hits.t[hits.hit], rtol=1e-5)


def test_window_corners_are_the_near_face_and_heat_grid_averages(bunny):
    from bvhlab.experiment.metrics import window_coordinates

    for area in areas_around(bunny):
        corners = window_corners(area)
        near = area.corners[[0, 1, 3, 2]]  # bit 0 right, bit 1 up, far bit clear
        np.testing.assert_allclose(np.sort(corners, axis=0), np.sort(near, axis=0), atol=1e-5)
        rays = area.sample_rays(5000, seed=2)
        w = window_coordinates(area, rays)
        cost = np.arange(len(rays), dtype=float)
        grid = heat_grid(area, w, cost, bins=4)
        half = area.window[2]
        ix = np.clip(((w[:, 0] + half[0]) / (2 * half[0]) * 4).astype(int), 0, 3)
        iy = np.clip(((w[:, 1] + half[1]) / (2 * half[1]) * 4).astype(int), 0, 3)
        for cell in range(16):
            sel = (iy * 4 + ix) == cell
            assert grid[cell] == pytest.approx(cost[sel].mean(), abs=1e-3) if sel.any() else grid[cell] is None


def test_ray_segments_end_at_the_hits(bunny):
    area = areas_around(bunny)[0]
    scene = bvhlab.Scene(bunny, [area])
    rays = np.concatenate([area.sample_rays(3000, seed=1), bvhlab.rays.random_in_bounds(bunny.bounds, 500, seed=3)])
    closest = scene.trace(rays, stats=True)
    allhits = scene.trace(rays, mode="all", stats=True)
    table = ray_table(rays, closest, allhits, bunny.bounds, count=800, seed=4)
    assert table.shape == (800, len(RAY_COLUMNS))
    pick = np.sort(np.random.default_rng(4).choice(len(rays), size=800, replace=False))
    hit = closest.hit[pick]
    o, d = rays[pick, 0:3].astype(float), rays[pick, 4:7].astype(float)
    np.testing.assert_allclose(table[hit, 3:6], o[hit] + d[hit] * closest.t[pick][hit, None], rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(table[:, 8], hit)
    np.testing.assert_array_equal(table[:, 9], closest.resolved_locally[pick])
    np.testing.assert_allclose(table[:, 6], (closest.local_cost + closest.fallback_cost)[pick], rtol=1e-6)
    lo, hi = bunny.bounds
    pad = 0.05 * np.linalg.norm(hi - lo) + 1e-4
    assert np.all(np.isfinite(table[:, :6])) and np.all(table[:, 3:6] >= lo - pad) and np.all(table[:, 3:6] <= hi + pad)


@pytest.mark.parametrize("kind", ["list", "octree", "grid", "kdtree"])
def test_index_cells_and_global_bvh(bunny, kind):
    areas = areas_around(bunny)
    scene = bvhlab.Scene(bunny, areas, top_level=kind, top_level_params=dict(max_depth=3, resolution=5))
    cells = scene.index_cells()
    assert list(cells.columns) == CELL_COLUMNS and len(cells) == scene.index_stats["leaves"]
    assert (cells.certain <= cells.listed).all() and (cells.listed <= len(areas)).all()
    # A point's areas never outnumber what the cell containing it lists.
    rng = np.random.default_rng(1)
    lo, hi = cells[["lo_x", "lo_y", "lo_z"]].min().to_numpy(), cells[["hi_x", "hi_y", "hi_z"]].max().to_numpy()
    points = lo + rng.random((300, 3)) * (hi - lo)
    found, _ = scene.lookup(points)
    boxes_lo, boxes_hi = cells[["lo_x", "lo_y", "lo_z"]].to_numpy(), cells[["hi_x", "hi_y", "hi_z"]].to_numpy()
    for p, f in zip(points, found, strict=True):
        inside = np.all((boxes_lo <= p + 1e-5) & (p - 1e-5 <= boxes_hi), axis=1)
        assert inside.any() and len(f) <= cells.listed[inside].max()
    g = scene.global_bvh
    assert g.triangle_count == bunny.triangle_count and g.heuristic == "sah"
    assert g.cost() == pytest.approx(bvhlab.build_bvh(bunny).cost(), rel=1e-9)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    Experiment.from_toml(QUICKSTART, {"cases.rays.count": 3000}).run(progress=False).write(out, plots=False)
    return out


def test_run_writes_viewer_data(run_dir):
    manifest = load_manifest(run_dir)
    root = run_dir / "viewer"
    assert manifest["columns"] == {"bvh": NODE_COLUMNS, "cells": CELL_COLUMNS, "rays": RAY_COLUMNS}
    assert len(manifest["cases"]) == 12 and set(manifest["scenes"]) == {"suzanne", "random100"}
    for name, s in manifest["scenes"].items():
        mesh = trimesh.load(root / s["mesh"], force="mesh", process=False)
        assert len(mesh.faces) == s["triangles"], name
    for c in manifest["cases"]:
        assert c["id"] == f"{c['name']}/{c['build']}"
        assert [b["name"] for b in c["bvhs"]] == ["local", "global"]
        for b in c["bvhs"]:
            table = np.fromfile(root / b["file"], dtype="<f4").reshape(-1, len(NODE_COLUMNS))
            assert len(table) == b["rows"] == b["levels"][-1]
            assert table[0, COL["p"]] * (1 + table[0, COL["cost"]]) == pytest.approx(b["pah_cost"], rel=1e-5)
        assert np.fromfile(root / c["rays"]["file"], dtype="<f4").size == c["rays"]["rows"] * len(RAY_COLUMNS)
        assert np.fromfile(root / c["top_level"]["file"], dtype="<f4").size == \
            c["top_level"]["rows"] * len(CELL_COLUMNS)
        assert len(c["heat"]["closest"]) == c["heat"]["bins"] ** 2
        depth = c["visibility"]["depth"]
        assert len(depth) == c["visibility"]["bins"] ** 2
        assert any(d is not None for d in depth), "the area's rays meet the mesh"
    # The global BVH is the same tree in every build of a case: written once.
    suzanne = [c for c in manifest["cases"] if c["name"] == "suzanne-plane-parallel"]
    assert len({c["bvhs"][1]["file"] for c in suzanne}) == 1


def test_view_depth_is_checked_and_used(tmp_path):
    exp = Experiment.from_toml(QUICKSTART, {"cases.rays.count": 500, "experiment.view_depth": 3})
    result = exp.run(progress=False)
    assert all(len(b["levels"]) <= 5 for v in result.views for b in v["bvhs"])
    with pytest.raises(ValueError, match=r"experiment\.view_depth: must be in \[0, 64\], got 99"):
        Experiment.from_toml(QUICKSTART, {"experiment.view_depth": 99})


def _get(url):
    with urllib.request.urlopen(url, timeout=10) as response:
        return response.status, response.read()


def test_server_serves_the_page_and_the_data(run_dir):
    server = make_server(run_dir, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{server.server_address[1]}"
    try:
        status, page = _get(base + "/?case=suzanne-plane-parallel")
        # The built page (its script bundled under assets/), not the source one.
        assert status == 200 and b"src/main" not in page and b"./assets/" in page
        script = page.split(b'src="./assets/')[1].split(b'"')[0].decode()
        assert _get(f"{base}/assets/{script}")[0] == 200
        status, body = _get(base + "/data/manifest.json")
        assert json.loads(body)["name"] == "quickstart"
        c = json.loads(body)["cases"][0]
        assert len(_get(f"{base}/data/{c['bvhs'][0]['file']}")[1]) == 4 * c["bvhs"][0]["rows"] * len(NODE_COLUMNS)
        with pytest.raises(urllib.error.HTTPError, match="404"):
            _get(base + "/data/../../results.csv")
        with pytest.raises(urllib.error.HTTPError, match="404"):
            _get(base + "/data/%2e%2e/results.csv")
    finally:
        server.shutdown()
        server.server_close()


def test_view_errors_name_the_problem(run_dir, tmp_path):
    import shutil

    from typer.testing import CliRunner

    from bvhlab.cli import app

    with pytest.raises(ViewerError, match="no such run directory"):
        load_manifest(tmp_path / "none")
    with pytest.raises(ViewerError, match=r"run\.json: missing, so .* is not a complete run"):
        load_manifest(tmp_path)
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    (copy / "viewer" / "manifest.json").write_text("{")  # cut short, as by a kill
    with pytest.raises(ViewerError, match=r"viewer/manifest\.json: missing or not as the run wrote it"):
        load_manifest(copy)
    manifest = load_manifest(run_dir)
    assert case_query(manifest, "suzanne-plane-parallel") == "?case=suzanne-plane-parallel"
    assert case_query(manifest, "suzanne-plane-parallel/sah_lsph") == "?case=suzanne-plane-parallel/sah_lsph"
    with pytest.raises(ViewerError, match="no case 'teapot'.*random100-plane-parallel"):
        case_query(manifest, "teapot")
    result = CliRunner().invoke(app, ["view", str(run_dir), "--case", "teapot", "--no-browser"])
    assert result.exit_code == 1 and "no case 'teapot'" in result.output
    result = CliRunner().invoke(app, ["view", str(tmp_path / "none"), "--no-browser"])
    assert result.exit_code == 1 and "no such run directory" in result.output


def test_a_busy_port_is_a_clear_error(run_dir):
    first = make_server(run_dir, port=0)
    try:
        with pytest.raises(ViewerError, match=f"cannot listen on 127.0.0.1:{first.server_address[1]}"):
            make_server(run_dir, port=first.server_address[1])
    finally:
        first.server_close()


def test_no_viewer_writes_no_viewer_data(tmp_path):
    exp = Experiment.from_toml(QUICKSTART, {"cases.rays.count": 500})
    result = exp.run(progress=False, viewer=False)
    assert result.views == [] and len(result.results) == 12
    written = result.write(tmp_path, plots=False)
    assert not (tmp_path / "viewer").exists() and all(p.relative_to(tmp_path).parts[0] != "viewer" for p in written)


def test_server_decodes_names_lists_no_directories_and_times_out(run_dir, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    (copy / "viewer" / "my scene.bin").write_bytes(b"12345678")  # a name with a space
    server = make_server(copy, port=0)
    assert server.RequestHandlerClass.func.timeout > 0  # idle connections are closed
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{server.server_address[1]}"
    try:
        assert _get(base + "/data/my%20scene.bin") == (200, b"12345678")
        for listing in ("/data/", "/data/meshes/", "/assets/"):
            with pytest.raises(urllib.error.HTTPError, match="404"):
                _get(base + listing)
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize("text", ["[]", '{"format": 1, "cases": "all"}', '{"format": 1, "cases": [3]}', "null"])
def test_a_malformed_viewer_manifest_is_a_clear_error(tmp_path, text):
    import hashlib

    (tmp_path / "viewer").mkdir()
    (tmp_path / "viewer" / "manifest.json").write_text(text)
    data = text.encode()
    (tmp_path / "run.json").write_text(json.dumps({"format": 1, "status": "complete", "files": {
        "viewer/manifest.json": {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}}}))
    with pytest.raises(ViewerError, match="not a bvhlab viewer manifest"):
        load_manifest(tmp_path)


def test_a_table_cut_short_is_written_again(tmp_path):
    from bvhlab.viewdata import _save

    table = np.arange(24, dtype=np.float32).reshape(6, 4)
    name = _save(tmp_path, "bvh", table)
    (tmp_path / name).write_bytes((tmp_path / name).read_bytes()[:10])  # as a kill would leave it
    assert _save(tmp_path, "bvh", table) == name
    assert (tmp_path / name).read_bytes() == table.astype("<f4").tobytes()
