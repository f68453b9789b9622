"""Loading meshes in every supported format, compressed or not."""

import gzip

import numpy as np
import pytest
import trimesh

import bvhlab


def test_bundled_scenes_load_with_their_triangle_counts():
    assert bvhlab.load_mesh(bvhlab.scene_path("suzanne")).triangle_count == 968  # quads fan-split
    assert bvhlab.load_mesh(bvhlab.scene_path("bunny")).triangle_count == 69451  # .obj.gz
    for name, count in [("MonkeyModel", 967), ("Cottage", 4281), ("CottageWalls", 5817), ("WoodScene", 7058)]:
        assert bvhlab.load_mesh(bvhlab.scene_path(f"upstream/{name}")).triangle_count == count


@pytest.mark.parametrize("suffix", ["obj", "ply", "stl", "glb", "off", "ply.gz", "stl.gz"])
def test_round_trip_through_each_format(tmp_path, suzanne, suffix):
    kind = suffix.split(".")[0]
    data = trimesh.Trimesh(suzanne.vertices, suzanne.faces, process=False).export(file_type=kind)
    data = data.encode() if isinstance(data, str) else data
    path = tmp_path / f"mesh.{suffix}"
    path.write_bytes(gzip.compress(data) if suffix.endswith(".gz") else data)
    loaded = bvhlab.load_mesh(path)
    assert loaded.triangle_count == suzanne.triangle_count
    np.testing.assert_allclose(np.sort(loaded.bounds, axis=0), np.sort(suzanne.bounds, axis=0), atol=1e-5)
    assert loaded.vertices.dtype == np.float32 and loaded.faces.dtype == np.uint32


def test_polygons_are_triangulated(tmp_path):
    path = tmp_path / "poly.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\nf 1 2 3 5 4\n")
    assert bvhlab.load_mesh(path).triangle_count == 3
