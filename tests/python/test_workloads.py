"""The two bundled workloads: shadow rays from point lights (the picture is the same pixel for
pixel with and without the specialised scene) and a heliostat field (sun rays onto mirrors,
blocking checked from the receiver); fit_areas finds their lights, sun and receiver."""

import subprocess
import sys
from pathlib import Path

import numpy as np

import bvhlab
from bvhlab import workloads as W

ROOT = Path(__file__).resolve().parents[2]


def test_the_shadow_picture_is_the_same_with_a_specialised_scene(suzanne):
    lights = W.default_lights(suzanne)
    resolution = (96, 72)
    camera, hits, shadows = W.shadow_workload(suzanne, lights, resolution)
    glob = bvhlab.build_bvh(suzanne)
    fitted = bvhlab.fit_areas(shadows, bounds=suzanne.bounds)
    assert len(fitted) == 2 and all(a.kind == "point" for a in fitted.areas)
    size = float(np.linalg.norm(np.ptp(suzanne.bounds, axis=0)))
    for light in lights:
        assert min(np.linalg.norm(np.subtract(a.eye, light)) for a in fitted.areas) < 0.01 * size
    assert (fitted.assignment >= 0).mean() > 0.99
    scene = bvhlab.Scene(suzanne, fitted.areas)
    found = int(hits.hit.sum())
    pictures = []
    for blocked in (glob.intersect(shadows, "any").hit, scene.trace(shadows, "any").hit,
                    scene.trace(shadows, "any", order="caller").hit):
        pictures.append(W.shade(suzanne, camera, hits, lights, ~blocked.reshape(len(lights), found), resolution))
    assert np.array_equal(pictures[0], pictures[1]) and np.array_equal(pictures[0], pictures[2])
    assert pictures[0].std() > 10  # lit and shadowed parts
    assert (scene.trace(shadows, "any", stats=True).area >= 0).mean() > 0.99  # every shadow ray is a light's


def test_the_heliostat_field_and_its_areas():
    mesh, receiver, sun, mirrors = W.heliostat_field(rows=6, cols=6)
    normals = W.face_normals(mesh, np.arange(0, mirrors, 2))
    centres = mesh.vertices[:2 * mirrors].astype(np.float64).reshape(-1, 4, 3).mean(axis=1)  # 4 corners a mirror
    to_receiver = receiver - centres
    to_receiver /= np.linalg.norm(to_receiver, axis=1, keepdims=True)
    bisector = to_receiver - sun
    bisector /= np.linalg.norm(bisector, axis=1, keepdims=True)
    assert np.allclose(np.abs((normals * bisector).sum(axis=1)), 1, atol=1e-5)  # each mirror aims at the receiver
    sun_rays = W.sun_area(mesh, sun).sample_rays(50_000, seed=2)
    glob = bvhlab.build_bvh(mesh)
    hits = glob.intersect(sun_rays)
    assert (hits.hit & (hits.prim < mirrors)).mean() > 0.1
    block = W.blocking_rays(mesh, sun_rays, hits, receiver, mirrors)
    fitted = bvhlab.fit_areas(np.concatenate([sun_rays, block]), bounds=mesh.bounds)
    kinds = {a.kind: a for a in fitted.areas}
    assert set(kinds) == {"plane", "point"}
    angle = np.degrees(np.arccos(np.clip(np.dot(kinds["plane"].direction, sun), -1, 1)))
    assert angle < 0.5
    assert np.linalg.norm(np.subtract(kinds["point"].eye, receiver)) < 0.01 * np.linalg.norm(np.ptp(mesh.bounds, 0))
    scene = bvhlab.Scene(mesh, fitted.areas)
    assert np.array_equal(scene.trace(block, "any").hit, glob.intersect(block, "any").hit)
    assert np.array_equal(scene.trace(sun_rays).t, hits.t)


def test_the_examples_run(tmp_path):
    for script, args in (("shadows.py", ["--resolution", "64", "48", "--out", str(tmp_path / "shadows.png")]),
                         ("heliostat.py", ["--rows", "5", "--cols", "5", "--rays", "20000"])):
        result = subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], capture_output=True,
                                text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert "Mrays/s" in result.stdout and "identical" in result.stdout, result.stdout
    assert (tmp_path / "shadows.png").stat().st_size > 0
