"""Saved BVHs and scenes: save/load and pickle give objects that answer exactly as the saved
ones, for every width and index kind; damaged, foreign and newer files are refused by name."""

import json
import pickle

import numpy as np
import pytest

import bvhlab
from bvhlab import _core

MODES = ("closest", "any", "all")


def same_hits(a, b):
    for name, value in a.arrays().items():
        assert np.array_equal(value, getattr(b, name)), name


@pytest.fixture(scope="module")
def area(suzanne):
    centre = suzanne.bounds.mean(axis=0)
    return bvhlab.PlaneArea(center=centre + (0, 0, 3), direction=(0.1, -0.05, -1), size=(2.5, 2), depth=9)


@pytest.fixture(scope="module")
def rays(suzanne, area):
    camera = bvhlab.rays.camera_for(suzanne.bounds, (48, 36))
    random = bvhlab.rays.random_in_bounds(suzanne.bounds, 2000, seed=3)
    return np.concatenate([camera, random, area.sample_rays(3000, seed=2, jitter_deg=2)])


@pytest.mark.parametrize("width", bvhlab.WIDTHS)
@pytest.mark.parametrize("heuristic", ["sah", "pah"])
def test_a_loaded_or_unpickled_bvh_answers_as_the_saved_one(tmp_path, suzanne, area, rays, width, heuristic):
    built = bvhlab.build_bvh(suzanne, heuristic, area=area if heuristic == "pah" else None, width=width,
                             max_leaf_size=6, bins=16)
    loaded = bvhlab.load_bvh(built.save(tmp_path / "tree.bvh"))
    unpickled = pickle.loads(pickle.dumps(built))
    for copy in (loaded, unpickled):
        assert (copy.width, copy.heuristic, copy.node_count, copy.triangle_count) == \
            (built.width, heuristic, built.node_count, built.triangle_count)
        assert copy.cost() == built.cost() and copy.cost(area=area) == built.cost(area=area)
        assert copy.mesh == built.mesh and copy.mesh.name == built.mesh.name
        assert copy.construction().equals(built.construction())
        assert np.array_equal(copy.nodes(), built.nodes())
        for mode in MODES:
            same_hits(built.intersect(rays, mode, stats=True), copy.intersect(rays, mode, stats=True))
        same_hits(built.intersect(rays, order="coherent"), copy.intersect(rays, order="coherent"))
        assert copy.to_bytes() == built.to_bytes()
    if heuristic == "pah":
        assert loaded.area.spec() == area.spec()


@pytest.mark.parametrize("top_level", ["list", "octree", "grid", "kdtree"])
def test_a_loaded_or_unpickled_scene_answers_as_the_saved_one(tmp_path, suzanne, area, rays, top_level):
    point = bvhlab.PointArea(eye=suzanne.bounds.mean(axis=0) + (0.3, 0.1, 4), direction=(0, 0, -1), fov=(40, 30),
                             near=0.5, far=8, distribution="angles")
    built = bvhlab.Scene(suzanne, [area, point], top_level=top_level, affinity_deg=3, width=4,
                         local=dict(orientation="facing"))
    loaded = bvhlab.load_scene(built.save(tmp_path / "scene.bin"))
    for copy in (loaded, pickle.loads(pickle.dumps(built))):
        assert [a.spec() for a in copy.areas] == [a.spec() for a in built.areas]
        assert (copy.top_level, copy.affinity_deg, copy.index_stats) == (top_level, 3.0, built.index_stats)
        assert copy.local_bvh(1).construction().equals(built.local_bvh(1).construction())
        assert copy.local_bvh(0).orientation == "facing" and copy.global_bvh.width == 4
        for mode in MODES:
            same_hits(built.trace(rays, mode, stats=True, compare_global=True),
                      copy.trace(rays, mode, stats=True, compare_global=True))
        same_hits(built.trace(rays), copy.trace(rays))
        assert copy.to_bytes() == built.to_bytes()


def test_damaged_foreign_and_newer_files_are_refused_by_name(tmp_path, suzanne):
    path = bvhlab.build_bvh(suzanne).save(tmp_path / "tree.bvh")
    good = path.read_bytes()

    def refused(data, match, loader=bvhlab.load_bvh):
        bad = tmp_path / "bad.bvh"
        bad.write_bytes(data)
        with pytest.raises(bvhlab.SavedFileError, match=match):
            loader(bad)

    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 1
    refused(bytes(flipped), "bad.bvh: corrupt saved file: the checksum does not match")
    refused(good[:-100], r"present \(truncated or appended to\)")
    refused(good + b"\0", r"present \(truncated or appended to\)")
    refused(bvhlab.scene_path("suzanne").read_bytes(), "not a bvhlab saved file: it does not start with")
    refused(b"", "not a bvhlab saved file")
    refused(good, "it holds a saved bvh, not a scene", bvhlab.load_scene)
    newer = bytearray(good)
    newer[8] = bvhlab._core.FILE_FORMAT_VERSION + 1
    refused(bytes(newer), "written in format version 2 by a newer bvhlab")
    # A header from a newer Python package, or one that is not JSON, inside a sound container.
    header, spans = _core.read_file(good, "x")
    parts = [good[offset:offset + size] for offset, size in spans]
    assert all(offset % 8 == 0 for offset, _ in spans)  # read in place as arrays
    refused(_core.write_file(json.dumps(json.loads(header) | {"header_version": 7}), parts),
            "header version 7 was written by a newer bvhlab")
    refused(_core.write_file("{", parts), "corrupt file: its header cannot be read")
    refused(_core.write_file(header, parts[:-2] + parts[-1:]), "its parts do not match its header")
    with pytest.raises(bvhlab.SavedFileError, match="is a directory"):
        bvhlab.load_bvh(tmp_path)


def test_float64_rays_give_the_answers_of_their_float32_rounding(suzanne, area):
    rng = np.random.default_rng(4)
    lo, hi = suzanne.bounds
    origins = rng.uniform(lo - 1, hi + 1, (5000, 3))
    directions = rng.normal(size=(5000, 3))
    rays64 = np.concatenate([origins, np.zeros((5000, 1)), directions, np.full((5000, 1), np.inf)], axis=1)
    rays32 = rays64.astype(np.float32)
    bvh = bvhlab.build_bvh(suzanne)
    scene = bvhlab.Scene(suzanne, [area])
    for mode in MODES:
        same_hits(bvh.intersect(rays32, mode, stats=True), bvh.intersect(rays64, mode, stats=True))
        same_hits(scene.trace(rays32, mode), scene.trace(rays64, mode))
    rays16 = rays32.astype(np.float16)  # exact in float32
    same_hits(bvh.intersect(rays16.astype(np.float32)), bvh.intersect(rays16))
    # Each ray's answer is the float32 batch's, and a Fortran-ordered float64 batch is taken too.
    same_hits(bvh.intersect(rays32), bvh.intersect(np.asfortranarray(rays64)))


def test_hits_as_data_frames(suzanne, area):
    bvh = bvhlab.build_bvh(suzanne)
    rays = area.sample_rays(500, seed=1)
    frame = bvh.intersect(rays, "all", stats=True).to_frame()
    assert list(frame.columns) == ["t", "prim", "u", "v", "box_tests", "triangle_tests", "interior_visits",
                                   "leaf_visits", "cost", "hit_count", "hit"]
    assert len(frame) == 500 and frame["hit"].equals(frame["prim"] >= 0)
    scene_frame = bvhlab.Scene(suzanne, [area]).trace(rays, stats=True).to_frame()
    assert {"t", "prim", "area", "resolved_locally", "cost"} <= set(scene_frame.columns)
