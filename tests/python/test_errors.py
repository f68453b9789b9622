"""Bad input gets a clear exception naming the problem."""

import gzip

import numpy as np
import pytest
from conftest import quad_mesh

import bvhlab
from bvhlab.rays import make_rays


def good_rays(n=4):
    return make_rays(np.tile([0.25, 0.5, 1.0], (n, 1)), (0, 0, -1))


@pytest.mark.parametrize("bad, where", [(np.nan, "vertex 2 has a non-finite y"),
                                        (np.inf, "vertex 2 has a non-finite y"),
                                        (-np.inf, "vertex 2 has a non-finite y")])
def test_non_finite_vertices(bad, where):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    v[2, 1] = bad
    with pytest.raises(ValueError, match=where):
        bvhlab.build_bvh(bvhlab.Mesh(v, [[0, 1, 2]]))


def test_out_of_range_and_negative_indices():
    v = np.zeros((3, 3), dtype=np.float32)
    with pytest.raises(ValueError, match=r"face 1 corner 2 is vertex 3, out of range for 3 vertices"):
        bvhlab.build_bvh(bvhlab.Mesh(v, [[0, 1, 2], [0, 1, 3]]))
    with pytest.raises(ValueError, match="face 0 has a negative vertex index"):
        bvhlab.Mesh(v, [[0, -1, 2]])


def test_empty_mesh_and_wrong_shapes():
    with pytest.raises(ValueError, match="no faces"):
        bvhlab.build_bvh(bvhlab.Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)))
    with pytest.raises(ValueError, match=r"vertices must have shape \(n, 3\)"):
        bvhlab.Mesh(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="faces must be integers"):
        bvhlab.Mesh(np.zeros((3, 3)), [[0.0, 1.0, 2.0]])


def test_ray_values_are_checked():
    bvh = bvhlab.build_bvh(quad_mesh())
    rays = good_rays()
    rays[2, 4:7] = 0
    with pytest.raises(bvhlab.RayError, match="ray 2: direction is zero"):
        bvh.intersect(rays)
    rays = good_rays()
    rays[1, 3], rays[1, 7] = 2.0, 1.0
    with pytest.raises(bvhlab.RayError, match=r"ray 1: tmin \(2\) > tmax \(1\)"):
        bvh.intersect(rays)
    rays = good_rays()
    rays[3, 0] = np.nan
    with pytest.raises(bvhlab.RayError, match="ray 3: origin ox is nan"):
        bvh.intersect(rays)
    rays = good_rays()
    rays[0, 5] = np.inf
    with pytest.raises(bvhlab.RayError, match="ray 0: direction dy is inf"):
        bvh.intersect(rays)
    rays = good_rays()
    rays[0, 7] = np.nan
    with pytest.raises(bvhlab.RayError, match="ray 0: tmax is nan"):
        bvh.intersect(rays)
    # Components too far apart for float (the triangle test's shear would underflow), or too
    # large for a normal reciprocal; coherent batches check as they sort.
    for order in ("caller", "coherent"):
        rays = good_rays()
        rays[1, 4:7] = (1e-30, 1e10, 0)
        with pytest.raises(bvhlab.RayError, match="ray 1: direction dx is 1e-30, too small against the largest"):
            bvh.intersect(rays, order=order)
        rays[1, 4:7] = (1e38, 1, 0)
        with pytest.raises(bvhlab.RayError, match="ray 1: direction has a component of magnitude 1e\\+38"):
            bvh.intersect(rays, order=order)


def test_ray_layout_is_checked():
    bvh = bvhlab.build_bvh(quad_mesh())
    with pytest.raises(TypeError, match="float dtype .* got int64"):
        bvh.intersect(np.zeros((4, 8), dtype=np.int64))
    # float64 is converted once; a finite value beyond float32's range is refused by name.
    huge = good_rays().astype(np.float64)
    huge[2, 1] = 1e300
    with pytest.raises(bvhlab.RayError, match=r"ray 2: oy is 1e\+300, beyond the range of float32"):
        bvh.intersect(huge)
    with pytest.raises(ValueError, match=r"shape \(n, 8\)"):
        bvh.intersect(good_rays()[:, :7].copy())
    with pytest.raises(TypeError, match="numpy array"):
        bvh.intersect([[0] * 8])
    with pytest.raises(ValueError, match="unknown mode 'nearest'"):
        bvh.intersect(good_rays(), mode="nearest")
    with pytest.raises(ValueError, match="threads must be an integer"):
        bvh.intersect(good_rays(), threads=0)
    # A strided view is accepted (made contiguous), and an empty batch gives empty answers.
    wide = np.zeros((4, 16), dtype=np.float32)
    wide[:, ::2] = good_rays()
    assert bvh.intersect(wide[:, ::2]).hit.all()
    assert len(bvh.intersect(np.zeros((0, 8), dtype=np.float32))) == 0


def test_build_arguments_are_checked(suzanne):
    with pytest.raises(ValueError, match="unknown heuristic 'pah2'"):
        bvhlab.build_bvh(suzanne, heuristic="pah2")
    with pytest.raises(TypeError, match="unknown build parameter 'leaf_size'"):
        bvhlab.build_bvh(suzanne, leaf_size=4)
    with pytest.raises(ValueError, match="'bins' must be in"):
        bvhlab.build_bvh(suzanne, bins=1)
    with pytest.raises(ValueError, match=r"'max_leaf_size' must be in \[4, "):
        bvhlab.build_bvh(suzanne, max_triangles_per_leaf=4, max_leaf_size=2)
    with pytest.raises(TypeError, match="'bins' has the wrong type"):
        bvhlab.build_bvh(suzanne, bins="many")
    with pytest.raises(TypeError, match="bvhlab.Mesh"):
        bvhlab.build_bvh(np.zeros((3, 3)))


def test_degenerate_triangles_are_accepted_and_never_hit():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 2, 0], [1, 1, 0]], dtype=np.float32)
    faces = [[0, 0, 1], [0, 3, 4], [1, 1, 1], [0, 1, 2]]  # repeated, collinear, a point, a real one
    bvh = bvhlab.build_bvh(bvhlab.Mesh(v, faces))
    assert bvh.triangle_count == 1
    origins = np.array([[0.5, 0.0, 1], [1.5, 1.5, 1], [1, 0, 1], [0.25, 0.25, 1], [0, 0, 1]], dtype=np.float32)
    hits = bvh.intersect(make_rays(origins, (0, 0, -1)), mode="all")
    assert set(hits.prim[hits.hit].tolist()) <= {3}
    only_degenerate = bvhlab.build_bvh(bvhlab.Mesh(v, [[0, 0, 1], [0, 3, 4]]))
    assert not only_degenerate.intersect(make_rays(origins, (0, 0, -1))).hit.any()


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such mesh file"):
        bvhlab.load_mesh(tmp_path / "nothing.obj")
    with pytest.raises(bvhlab.MeshError, match=r"unknown mesh format '\.xyz'"):
        (tmp_path / "points.xyz").write_text("1 2 3\n")
        bvhlab.load_mesh(tmp_path / "points.xyz")
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nend_header\n\x00\x01")
    with pytest.raises(bvhlab.MeshError, match="broken.ply"):
        bvhlab.load_mesh(broken)
    bad_gz = tmp_path / "bad.obj.gz"
    bad_gz.write_bytes(b"not gzip at all")
    with pytest.raises(bvhlab.MeshError, match="bad.obj.gz: cannot read"):
        bvhlab.load_mesh(bad_gz)
    empty = tmp_path / "empty.obj.gz"
    empty.write_bytes(gzip.compress(b"# nothing\n"))
    with pytest.raises(bvhlab.MeshError, match="no triangles"):
        bvhlab.load_mesh(empty)
    with pytest.raises(bvhlab.MeshError, match="not a file"):
        bvhlab.load_mesh(tmp_path)
    with pytest.raises(FileNotFoundError, match="no bundled scene 'teapot'"):
        bvhlab.scene_path("teapot")
