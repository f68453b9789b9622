"""Every compiled core (one an instruction set, bvhlab/isa.py) gives the same trees and answers, to the bit.

Each core this CPU runs is loaded in its own process (BVHLAB_ISA), builds and traces the same
meshes, rays and scenes, and reports a digest of every tree and answer; the digests must agree
(for any-hit queries, whether each ray hits), and each core's closest hits must equal brute
force. The core loaded by default passes the rest of the suite, so every core does.
"""

import json
import os
import subprocess
import sys

import pytest

import bvhlab

DIGESTS = r"""
import hashlib, json
import numpy as np
import bvhlab
from bvhlab import rays as R

def digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()

def tree_digest(bvh):  # the binary tree, and the traced one through its counts and predicted cost
    shape = np.array([bvh.traced_node_count, bvh.traced_leaf_count, bvh.cost()], np.float64)
    return digest(bvh.nodes(), bvh.prim_ids(), shape)

def hits_digest(hits, mode="closest"):
    # An any-hit query stops at whichever hit it meets first, and a core without AVX traces
    # single rays where the others trace packets (src/packet_trace.cpp): only hit or miss is fixed.
    return digest(hits.prim >= 0) if mode == "any" else digest(*hits.arrays().values())

rng = np.random.default_rng(7)
n = 1500
a = rng.uniform(0, 10, (n, 3))
v = np.concatenate([a, a + rng.uniform(-1, 1, (n, 3)), a + rng.uniform(-1, 1, (n, 3))])
v[: n // 10, 2] = 5.0  # some triangles in one axis plane, met edge on by axis rays below
soup = bvhlab.Mesh(v, np.arange(3 * n).reshape(3, n).T)
bunny = bvhlab.load_mesh(bvhlab.scene_path("bunny"))
out = {"isa": bvhlab.ISA, "brute_force_differs": 0}
for name, mesh in [("soup", soup), ("bunny", bunny)]:
    b = mesh.bounds
    ray_sets = {
        "random": R.random_in_bounds(b, 3000, seed=1),
        "camera": R.camera_for(b, (48, 32)),
        "ortho": R.framed_orthographic(mesh.vertices, (0.3, -0.2, -1.0), (48, 32)),
        "axis": R.orthographic(b, (0.0, 0.0, -1.0), (40, 40)),
    }
    reference = {k: bvhlab.brute_force_intersect(mesh, r)[0] for k, r in ray_sets.items()} if name == "soup" else {}
    for width in (2, 4, 8):
        bvh = bvhlab.build_bvh(mesh, width=width, threads=2)
        out[f"{name}/w{width}/tree"] = tree_digest(bvh)
        for k, r in ray_sets.items():
            for mode in ("closest", "any", "all"):
                hits = bvh.intersect(r, mode=mode)
                out[f"{name}/w{width}/{k}/{mode}"] = hits_digest(hits, mode)
                if mode == "closest" and k in reference:
                    out["brute_force_differs"] += int(hits_digest(hits) != hits_digest(reference[k]))
            out[f"{name}/w{width}/{k}/coherent"] = hits_digest(bvh.intersect(r, order="coherent"))
            out[f"{name}/w{width}/{k}/coherent any"] = hits_digest(bvh.intersect(r, "any", order="coherent"), "any")
            out[f"{name}/w{width}/{k}/stats"] = hits_digest(bvh.intersect(r, mode="all", stats=True))
    c = b.mean(axis=0)
    extent = float(np.max(b[1] - b[0]))
    plane = bvhlab.PlaneArea(c + (0, 0, extent), (0.1, -0.05, -1.0), size=(extent, extent), depth=2 * extent)
    point = bvhlab.PointArea(c + (0.2 * extent, 0.1 * extent, 1.5 * extent), (-0.1, -0.05, -1.0), fov=(50, 40),
                             near=0.01 * extent, far=4 * extent)
    pah = bvhlab.build_bvh(mesh, "pah", area=plane, width=8)
    out[f"{name}/pah/tree"] = tree_digest(pah)
    scene = bvhlab.Scene(mesh, [plane, point], width=8)  # the default width depends on the instruction set
    for i, area in enumerate([plane, point]):
        r = np.concatenate([area.sample_rays(2000, seed=i), area.sample_rays(500, seed=9 + i, jitter_deg=3.0)])
        for mode in ("closest", "any", "all"):
            out[f"{name}/scene/{i}/{mode}"] = hits_digest(scene.trace(r, mode=mode), mode)
        out[f"{name}/scene/{i}/stats"] = hits_digest(scene.trace(r, stats=True))
print(json.dumps(out))
"""


def digests_with(isa: str) -> dict:
    env = dict(os.environ, BVHLAB_ISA=isa)
    done = subprocess.run([sys.executable, "-c", DIGESTS], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_every_core_gives_the_same_trees_and_answers():
    cores = bvhlab.isa.available()
    assert bvhlab.ISA == cores[0]  # the best one is loaded by default
    results = {isa: digests_with(isa) for isa in cores}
    for isa, result in results.items():
        assert result["isa"] == isa
        assert result["brute_force_differs"] == 0, isa
    reference = results[cores[0]]
    for isa, result in results.items():
        differ = sorted(k for k in reference if k != "isa" and result[k] != reference[k])
        assert not differ, f"the {isa} core differs from the {cores[0]} core in {differ}"


def test_an_unknown_or_unavailable_instruction_set_is_a_named_error():
    for wanted, says in [("pentium", "unknown instruction set"), ("x86-64-v9", "unknown instruction set")]:
        env = dict(os.environ, BVHLAB_ISA=wanted)
        done = subprocess.run([sys.executable, "-c", "import bvhlab"], env=env, capture_output=True, text=True)
        assert done.returncode != 0
        assert f"BVHLAB_ISA='{wanted}'" in done.stderr and says in done.stderr


def test_the_cpu_levels_are_ordered_and_include_the_loaded_core():
    levels = bvhlab.isa.available()
    assert levels == [isa for isa in bvhlab.isa.PREFERENCE if isa in levels]
    if sys.platform == "linux" and os.uname().machine == "x86_64":
        assert "x86-64" in levels


@pytest.mark.parametrize("isa", ["x86-64-v4", "x86-64-v3"])
def test_a_level_the_cpu_lacks_is_refused(isa):
    from bvhlab import _cpu

    if isa in _cpu.levels():
        pytest.skip(f"this CPU runs {isa}")
    env = dict(os.environ, BVHLAB_ISA=isa)
    done = subprocess.run([sys.executable, "-c", "import bvhlab"], env=env, capture_output=True, text=True)
    assert done.returncode != 0 and "not available on this CPU" in done.stderr
