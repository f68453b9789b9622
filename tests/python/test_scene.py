"""The specialised scene: exactly the global BVH's answers, for every index kind and ray."""

import pickle

import numpy as np
import pytest

import bvhlab
from bvhlab.rays import make_rays

KINDS = ["list", "octree", "grid", "kdtree"]


def random_scene(seed):
    rng = np.random.default_rng(seed)
    n = 600
    a = rng.uniform(0, 10, (n, 3))
    v = np.concatenate([a, a + rng.uniform(-1, 1, (n, 3)), a + rng.uniform(-1, 1, (n, 3))])
    mesh = bvhlab.Mesh(v, np.arange(3 * n).reshape(3, n).T)

    def direction():
        d = rng.normal(size=3)
        return d / np.linalg.norm(d)

    areas = []
    for _ in range(2):  # overlapping plane and point areas around the middle of the soup
        areas.append(bvhlab.PlaneArea(rng.uniform(3, 7, 3), direction(), size=rng.uniform(2, 6, 2),
                                      depth=rng.uniform(3, 9)))
        areas.append(bvhlab.PointArea(rng.uniform(3, 7, 3), direction(), fov=rng.uniform(30, 100, 2),
                                      near=rng.uniform(0.1, 1), far=rng.uniform(4, 10),
                                      distribution=["image", "solid_angle", "angles"][rng.integers(3)]))
    return mesh, areas, rng


def ray_mix(areas, rng, affinity_deg):
    parts = []
    for i, a in enumerate(areas):
        parts.append(a.sample_rays(800, seed=i))                              # exactly affine
        parts.append(a.sample_rays(400, seed=10 + i, jitter_deg=0.9 * affinity_deg))  # within tolerance
        parts.append(a.sample_rays(400, seed=20 + i, jitter_deg=4 * affinity_deg))    # beyond it
        inside = a.sample_rays(400, seed=30 + i)  # starting deep inside, with a bounded or a negative tmin
        inside[:, 0:3] += inside[:, 4:7] * (inside[:, 7:8] * rng.uniform(0, 0.9, (400, 1)))
        inside[::2, 3] = -rng.uniform(0, 3, 200)
        inside[1::3, 7] = rng.uniform(0.1, 5, len(inside[1::3]))
        parts.append(inside)
    o = rng.uniform(-2, 12, (2000, 3))
    d = rng.normal(size=(2000, 3))
    parts.append(make_rays(o, d))  # random, most outside every volume
    return np.concatenate(parts).astype(np.float32)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
def test_scene_answers_exactly_as_the_global_bvh(kind, seed):
    mesh, areas, rng = random_scene(seed)
    scene = bvhlab.Scene(mesh, areas, top_level=kind, top_level_params=dict(max_depth=4, resolution=8),
                         affinity_deg=3.0)
    rays = ray_mix(areas, rng, 3.0)
    reference = bvhlab.build_bvh(mesh).intersect(rays)
    hits = scene.trace(rays, stats=True, compare_global=True)
    np.testing.assert_array_equal(hits.t, reference.t)
    np.testing.assert_array_equal(hits.prim, reference.prim)  # ties go to the smaller index everywhere
    anyhit = scene.trace(rays, mode="any")
    np.testing.assert_array_equal(anyhit.hit, reference.hit)
    # Without stats the batch runs in coherent order; ray by ray in the caller's
    # order on request: the same answers, in the caller's order, for any thread count.
    for order, threads in (("coherent", 1), ("coherent", 2), ("caller", 2)):
        fast = scene.trace(rays, threads=threads, order=order)
        np.testing.assert_array_equal(fast.t, reference.t)
        np.testing.assert_array_equal(fast.prim, reference.prim)
        np.testing.assert_array_equal(fast.u, reference.u)
        np.testing.assert_array_equal(scene.trace(rays, mode="any", order=order).hit, reference.hit)
    assert len(scene.ray_space_trees) == len(areas) and all(isinstance(k, bool) for k in scene.ray_space_trees)
    allhits = scene.trace(rays, mode="all", stats=True)
    np.testing.assert_array_equal(allhits.t, reference.t)
    assert np.all(allhits.local_box_tests >= hits.local_box_tests)
    affine = hits.area >= 0
    assert affine.mean() > 0.3 and hits.resolved_locally[affine].mean() > 0.3
    assert np.all(hits.fallback_box_tests[hits.resolved_locally] == 0)
    assert np.all(hits.local_box_tests[~affine] == 0)


def test_ray_space_trees_answer_as_the_global_bvh():
    # The bundled bunny under a point area that frames it: its ray-space grid costs two fifths
    # less than the local tree on the grid of its rays, so the scene keeps it; its own rays (from
    # the near plane and from the eye), tilted ones and others answer as the global BVH. A plane
    # area's ray-space structure is always a tree.
    mesh = bvhlab.load_mesh(bvhlab.scene_path("bunny"))
    lo, hi = mesh.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    d = np.array([-0.48, -0.6, -0.64])
    area = bvhlab.PointArea(c - d * 2.5 * r, d, fov=(50, 50), near=0.5 * r, far=5 * r)
    scene = bvhlab.Scene(mesh, [area])
    assert scene.ray_space_trees == [True] and scene.ray_space_layouts == ["grid"]
    plane = bvhlab.PlaneArea(c - d * r * 1.1, d, size=(2 * r, 2 * r), depth=2.2 * r)
    assert bvhlab.Scene(mesh, [plane], ray_space="always").ray_space_layouts == ["tree"]
    rays = area.sample_rays(6000, seed=4)
    rays[::3, 0:3] = area.eye                                        # from the eye
    rays[1::3, 4:7] += np.float32(0.01)                              # tilted: not own rays
    rays[2::6, 7] = np.inf
    reference = scene.global_bvh.intersect(rays)
    off = bvhlab.Scene(mesh, [area], ray_space="off")
    assert off.ray_space_trees == [False] and off.memory["ray_space"] == [0] < scene.memory["ray_space"]
    assert off.ray_space_layouts == [None]
    loaded = pickle.loads(pickle.dumps(off))  # what a scene was told is kept with it
    assert loaded.ray_space == "off" and loaded.ray_space_trees == [False]
    assert pickle.loads(pickle.dumps(scene)).ray_space_trees == [True]
    for s in (scene, off):
        for mode in ("closest", "any"):
            fast = s.trace(rays, mode=mode)
            np.testing.assert_array_equal(fast.hit, reference.hit)
            if mode == "closest":
                np.testing.assert_array_equal(fast.t, reference.t)
                np.testing.assert_array_equal(fast.prim, reference.prim)
                np.testing.assert_array_equal(fast.u, reference.u)
    with pytest.raises(bvhlab.ParameterError, match="unknown ray_space 'maybe'"):
        bvhlab.Scene(mesh, [area], ray_space="maybe")


def test_lookup_and_affinity_agree_with_brute_force():
    mesh, areas, rng = random_scene(4)
    inner = [a.sample_rays(500, seed=5) for a in areas]
    points = np.concatenate([rng.uniform(-2, 12, (3000, 3)), *(r[:, :3] + r[:, 4:7] * 0.5 for r in inner)])
    for kind in KINDS:
        scene = bvhlab.Scene(mesh, areas, top_level=kind, affinity_deg=4.0)
        brute = np.stack([a.contains(points, scene.tolerance) for a in areas], axis=1)
        found, cost = scene.lookup(points)
        for p in range(len(points)):
            assert list(found[p]) == list(np.flatnonzero(brute[p])), (kind, p)
        rays = ray_mix(areas, rng, 4.0)
        inside = np.stack([a.contains(rays[:, :3], scene.tolerance) for a in areas], axis=1)
        d = rays[:, 4:7] / np.linalg.norm(rays[:, 4:7], axis=1, keepdims=True)
        cos = np.stack([np.sum(d * a.direction_at(rays[:, :3]), axis=1) for a in areas], axis=1)
        ok = inside & (cos >= np.cos(np.radians(4.0)))
        want = np.where(ok.any(axis=1), ok.argmax(axis=1), -1)
        assert np.array_equal(scene.affine_area(rays), want), kind
        if kind == "list":
            assert np.all(cost[:, 1] == len(areas))
        stats = scene.index_stats
        assert stats["nodes"] >= 1 and stats["bytes"] > 0


def test_rays_that_stay_in_their_volume_never_reach_the_global_bvh():
    suzanne = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
    lo, hi = suzanne.bounds
    # The volume reaches past the scene's bounds along its direction.
    area = bvhlab.PlaneArea(((lo + hi) / 2)[:2].tolist() + [float(hi[2]) + 1], (0, 0, -1), size=(4, 3),
                            depth=float(hi[2] - lo[2]) + 10)
    scene = bvhlab.Scene(suzanne, [area])
    hits = scene.trace(area.sample_rays(20000, seed=3), stats=True)
    assert hits.resolved_locally.all() and (hits.fallback_box_tests == 0).all()
    assert 0.05 < hits.hit.mean() < 0.95  # hits and misses both resolved locally
    # Shorter volume: rays that miss inside it go on to the global BVH, and still agree.
    short = bvhlab.PlaneArea(area.center, area.direction, size=area.size, depth=1.8)
    scene = bvhlab.Scene(suzanne, [short])
    rays = short.sample_rays(20000, seed=3)
    rays[:, 7] = np.inf
    hits = scene.trace(rays, stats=True)
    assert (~hits.resolved_locally).any()
    np.testing.assert_array_equal(hits.t, bvhlab.build_bvh(suzanne).intersect(rays).t)


def test_paper_compat_answers_wrongly_where_the_exact_rule_does_not():
    # The volume is a 2 x 2 x 2 box along +z. Triangle 0, in the plane z = 10 + 20 (x - 0.45),
    # passes through the volume near x = -0.2 and crosses the ray's path at z = 10; triangle 1
    # lies outside the volume, at z = 5 on the ray's path. The nearest hit is triangle 1.
    v = np.array([[-1, -5, -19.0], [-1, 5, -19.0], [3, 0.45, 61.0],
                  [0.3, 0.3, 5.0], [0.7, 0.3, 5.0], [0.3, 0.7, 5.0]])
    mesh = bvhlab.Mesh(v, [[0, 1, 2], [3, 4, 5]])
    area = bvhlab.PlaneArea((0, 0, 0), (0, 0, 1), size=(2, 2), depth=2)
    assert list(area.select_triangles(mesh)) == [0]
    rays = make_rays([[0.45, 0.45, 0.0]], (0, 0, 1))
    truth = bvhlab.build_bvh(mesh).intersect(rays)
    assert truth.prim[0] == 1
    exact = bvhlab.Scene(mesh, [area]).trace(rays)
    paper = bvhlab.Scene(mesh, [area], compat="paper").trace(rays)
    assert exact.prim[0] == 1 and exact.t[0] == truth.t[0]
    assert paper.prim[0] == 0  # a local hit beyond the volume taken as final
    # The paper's affinity also takes the opposite direction.
    back = make_rays([[0.45, 0.45, 1.0]], (0, 0, -1))
    assert bvhlab.Scene(mesh, [area], compat="paper").affine_area(back)[0] == 0
    assert bvhlab.Scene(mesh, [area]).affine_area(back)[0] == -1


def test_break_even_and_memory():
    mesh = bvhlab.load_mesh(bvhlab.scene_path("upstream/WoodScene"))
    area = bvhlab.PlaneArea((2.5, 0.9, 0), (-1, 0, 0), size=(3, 1.8), depth=10)
    scene = bvhlab.Scene(mesh, [area])
    rays = area.sample_rays(20000, seed=1)
    for query in ("closest", "any", "all"):
        table = scene.break_even(rays, query=query, repeats=1)
        row = table.iloc[0]
        assert row.rays == 20000 and 0 <= row.h <= 1 and row.query == query
        assert row.specialised_cost == pytest.approx(row.lookup_cost + row.local_cost + (1 - row.h) * row.fallback_cost)
        assert row.verdict == ("specialise" if row.specialised_cost < row.global_cost else "global")
        assert row.speedup == pytest.approx(row.global_seconds_per_ray / row.specialised_seconds_per_ray)
        assert row.reading.startswith("specialise: " if row.verdict == "specialise" else "keep the global BVH: ")
        assert "ns a ray" in row.reading
    # Shadow rays stop at their first hit: cheaper than closest hits, locally and globally.
    closest, shadow = scene.break_even(rays, timing=False).iloc[0], scene.break_even(rays, "any", timing=False).iloc[0]
    assert shadow.global_cost <= closest.global_cost and "speedup" not in scene.break_even(rays, timing=False)
    with pytest.raises(bvhlab.ParameterError, match="unknown query 'nearest'"):
        scene.break_even(rays, query="nearest")
    mem = scene.memory
    assert mem["total"] == sum(mem["local"]) + sum(mem["ray_space"]) + mem["global"] + mem["index"]
    assert mem["local"][0] > 0 and len(mem["ray_space"]) == len(mem["local"])
    local = scene.local_bvh(0)  # the scene's own local tree, with its records
    assert len(local.construction()) == local.node_count and mem["local"][0] == local.memory_bytes
    own = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=area.select_triangles(mesh))
    assert local.cost(area=area) == pytest.approx(own.cost(area=area), rel=0.02)


def test_bad_scenes():
    mesh = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
    far = bvhlab.PlaneArea((100, 100, 100), (0, 0, 1), size=(1, 1), depth=1)
    with pytest.raises(ValueError, match="area 0 lies outside the scene's bounds"):
        bvhlab.Scene(mesh, [far])
    lo, hi = mesh.bounds
    empty = bvhlab.PlaneArea((float(lo[0]) + 0.01, float(lo[1]) + 0.01, float(lo[2]) + 0.01), (1, 0, 0),
                             size=(0.01, 0.01), depth=0.01)  # inside the bounds, meets no triangle
    scene = bvhlab.Scene(mesh, [empty])
    assert scene.local_bvh(0) is None
    rays = empty.sample_rays(100, seed=1)
    rays[:, 7] = np.inf
    got, want = scene.trace(rays), bvhlab.build_bvh(mesh).intersect(rays)
    np.testing.assert_array_equal(got.t, want.t)
    np.testing.assert_array_equal(got.prim, want.prim)
    with pytest.raises(ValueError, match="unknown top-level index 'bsp'"):
        bvhlab.Scene(mesh, [], top_level="bsp")
    with pytest.raises(TypeError, match="unknown top-level parameter 'depth'"):
        bvhlab.Scene(mesh, [], top_level_params=dict(depth=3))
    with pytest.raises(ValueError, match="'max_depth' must be in"):
        bvhlab.Scene(mesh, [], top_level_params=dict(max_depth=40))
    with pytest.raises(ValueError, match="cannot use PAH"):
        bvhlab.Scene(mesh, [], global_=dict(heuristic="pah"))
    with pytest.raises(ValueError, match="unknown compat 'strict'"):
        bvhlab.Scene(mesh, [], compat="strict")
    with pytest.raises(ValueError, match="unknown mode 'nearest'"):
        bvhlab.Scene(mesh, []).trace(rays, mode="nearest")
    with pytest.raises(TypeError, match="areas\\[0\\] must be a PlaneArea"):
        bvhlab.Scene(mesh, ["plane"])


def test_coherent_order_answers_as_the_callers_order():
    mesh, areas, rng = random_scene(7)
    rays = ray_mix(areas, rng, 3.0)
    for width in bvhlab.WIDTHS:
        bvh = bvhlab.build_bvh(mesh, width=width)
        want, got = bvh.intersect(rays), bvh.intersect(rays, order="coherent")
        np.testing.assert_array_equal(got.t, want.t)
        np.testing.assert_array_equal(got.prim, want.prim)
        np.testing.assert_array_equal(got.v, want.v)
        # Any hit will do: which one is found may differ, that one is found may not.
        np.testing.assert_array_equal(bvh.intersect(rays, mode="any", order="coherent").hit, want.hit)
    order = bvhlab.rays.morton_order(rays)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(rays)))  # a permutation
    with pytest.raises(ValueError, match="unknown order 'sorted'"):
        bvh.intersect(rays, order="sorted")
    with pytest.raises(ValueError, match="unknown order"):
        bvhlab.Scene(mesh, areas).trace(rays, order=None)


def test_break_even_readings_say_what_the_figures_mean():
    from bvhlab.break_even import reading

    base = dict(rays=100, lookup_cost=1.0, local_cost=7.0, fallback_cost=0.0, global_cost=2.0)
    # Every ray local, and still dearer than the global BVH: h* = inf is no contradiction.
    text = reading(base | dict(h=1.0, h_star=np.inf, specialised_cost=8.0, verdict="global"))
    assert text.startswith("keep the global BVH: every ray is answered locally (h = 1.00)") and "h* = inf" in text
    text = reading(base | dict(h=0.9, h_star=0.4, specialised_cost=1.5, global_cost=3.0, verdict="specialise",
                               speedup=0.8, specialised_seconds_per_ray=2e-7, global_seconds_per_ray=1.6e-7))
    assert text.startswith("specialise: 90% of the rays are answered locally, at least the 40%")
    assert "200 ns a ray against 160 ns (0.80x), so time disagrees with the cost model" in text
    assert "which no share reaches" in reading(base | dict(h=0.5, h_star=1.7, specialised_cost=9.0, verdict="global"))
    assert reading(dict(rays=0)).startswith("no ray of the batch is affine")
