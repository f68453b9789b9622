"""The specialised scene: local BVHs for influence areas, a global BVH, a top-level index,
and the exact rule that keeps every answer the global BVH's."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import _core, saved
from .area import InfluenceArea, area_from_spec
from .bvh import (
    MODES,
    ORDERS,
    Bvh,
    _choices,
    _threads,
    answer_arrays,
    build_params_dict,
    check_build_query,
    check_order,
    make_build_params,
)
from .errors import MeshError, ParameterError, SavedFileError
from .mesh import Mesh
from .rays import check_rays

TOP_LEVELS = _core.INDEX_KINDS
# Which ray-space structures a scene keeps (docs/coherent.md, "Ray-space trees and grids").
RAY_SPACE = ("auto", "off", "always")
TOP_LEVEL_PARAMETERS = {"max_depth": 5, "resolution": 16}
TOP_LEVEL_RANGES = {"max_depth": (0, _core.INDEX_MAX_DEPTH), "resolution": (1, _core.INDEX_MAX_RESOLUTION)}


class SceneHits:
    """Answers for a batch: `t`, `prim`, `u`, `v` as Bvh.intersect gives them; with stats also
    per ray `area` (-1: no area affine), `resolved_locally`, `local_<counter>`,
    `fallback_<counter>` (counters: box_tests, triangle_tests, interior_visits, leaf_visits),
    `lookup_nodes`, `lookup_tests`, and the costs `local_cost`, `fallback_cost`, `lookup_cost`
    (C_box per node visited and per volume test) and `cost` (their sum); with compare_global
    also `global_box_tests`, `global_triangle_tests`, `global_interior_visits`,
    `global_leaf_visits` and `global_cost` (the global BVH alone)."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0

    def arrays(self) -> dict[str, np.ndarray]:
        return dict(vars(self))

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame(self.arrays())

    def __len__(self) -> int:
        return len(self.t)


class Scene:
    """A mesh with influence areas, traced exactly and faster where rays are predictable.

    >>> scene = Scene(mesh, areas=[area], local=dict(heuristic="pah", orientation="facing"),
    ...               global_=dict(heuristic="sah"), top_level="octree",
    ...               top_level_params=dict(max_depth=5), affinity_deg=5)   # doctest: +SKIP
    >>> hits = scene.trace(area.sample_rays(10000), stats=True)           # doctest: +SKIP

    `local` and `global_` take build_bvh's heuristic, orientation and parameters (local:
    PAH over every axis by default; global: SAH over every axis); `local` also its `query`:
    "closest" or "any" builds each local tree for that query, as build_bvh does, from the area's
    visibility through the global BVH at `visibility_resolution` (docs/visibility.md). `top_level` is "list", "octree",
    "grid" or "kdtree" (a BSP over the volumes' face planes); `top_level_params`: `max_depth`
    (octree, kdtree; 5) and `resolution` (grid cells per axis; 16). A ray is affine to an
    area when its origin is in the volume and its direction is within `affinity_deg` of the
    area's direction there; the first affine area (in list order) is used. `compat="paper"`
    is the paper's protocol (|cos| > 0.99, opposite directions too; any local hit final; the
    whole segment traced again globally on a miss): it can answer wrongly. `paper_octree=True`
    is the original's octree (bvhlab.paper): each local BVH holds the triangles with a vertex in
    an octree cell that lists the area, and a ray is in the areas its origin's cell lists
    (`top_level_params` max_depth levels). `width` (2, 4 or 8)
    is the local and global trees' (see build_bvh; default the fastest on this CPU), unless
    `local` or `global_` give their own. `ray_space`: "auto" builds each plane and point area's
    local triangles into a tree in the area's ray space too, and a point area's into a grid
    over its window, and keeps the cheaper where a grid of the area's rays costs less there
    (its own rays then go through it, with the same answers; `ray_space_trees` and
    `ray_space_layouts` say what was kept), "off" builds none, "always" keeps one for every area.

    Each local BVH holds the triangles that meet its area's volume, and those within 1e-5 of
    the scene's diagonal of it (so that rounding where a ray leaves the volume never decides an
    answer). An area whose volume misses the mesh's bounds is an error; one whose volume meets
    no triangle has no local BVH (its rays go on to the global BVH).
    """

    def __init__(self, mesh: Mesh, areas, local: dict | None = None, global_: dict | None = None,
                 top_level: str = "octree", top_level_params: dict | None = None, affinity_deg: float = 5.0,
                 compat: str | None = None, threads: int | None = None, width: int | None = None,
                 paper_octree: bool = False, ray_space: str = "auto"):
        self._configure(mesh, areas, local, global_, top_level, top_level_params, affinity_deg, compat, width,
                        paper_octree, ray_space)
        self._records = [_core.Construction() for _ in self.areas]
        tl = self.top_level_params
        try:
            self._core = _core.Scene(mesh.vertices, mesh.faces, [a._core for a in self.areas], self._local_params,
                                     self._global_params, top_level, int(tl["max_depth"]), int(tl["resolution"]),
                                     self.affinity_deg, compat == "paper", self.paper_octree,
                                     self._local_query[0], self._local_query[1], _threads(threads),
                                     self._records, self.ray_space)
        except MeshError as e:
            raise MeshError(f"{mesh.name}: {e}") from e

    def _configure(self, mesh, areas, local, global_, top_level, top_level_params, affinity_deg, compat, width,
                   paper_octree=False, ray_space="auto"):
        """Checks the arguments and sets everything but the core scene and its records."""
        if ray_space not in RAY_SPACE:
            raise ParameterError(f"unknown ray_space {ray_space!r} (expected {_choices(RAY_SPACE)})")
        self.ray_space = ray_space
        if not isinstance(mesh, Mesh):
            raise TypeError(f"mesh must be a bvhlab.Mesh, got {type(mesh).__name__}")
        self.areas = list(areas)
        for i, a in enumerate(self.areas):
            if not isinstance(a, InfluenceArea):
                raise TypeError(f"areas[{i}] must be a PlaneArea or PointArea, got {type(a).__name__}")
        if top_level not in TOP_LEVELS:
            raise ParameterError(f"unknown top-level index '{top_level}' (available: {', '.join(TOP_LEVELS)})")
        tl = dict(TOP_LEVEL_PARAMETERS)
        for key, value in (top_level_params or {}).items():
            if key not in TOP_LEVEL_PARAMETERS:
                raise TypeError(f"unknown top-level parameter '{key}' (known: {', '.join(TOP_LEVEL_PARAMETERS)})")
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"top-level parameter '{key}' must be an integer, got {value!r}")
            lo, hi = TOP_LEVEL_RANGES[key]
            if not lo <= value <= hi:
                raise ParameterError(f"top-level parameter '{key}' must be in [{lo}, {hi}], got {value!r}")
            tl[key] = int(value)
        if compat not in (None, "paper"):
            raise ParameterError(f"unknown compat '{compat}' (expected None or 'paper')")
        local = dict(local or {})
        global_ = dict(global_ or {})
        if width is not None:  # for both trees, unless their own parameters say otherwise
            local.setdefault("width", width)
            global_.setdefault("width", width)
        query, resolution = local.pop("query", "all"), local.pop("visibility_resolution", 256)
        self._local_params, local_heuristic, local_orientation = make_build_params(
            local.pop("heuristic", "pah"), local.pop("orientation", None), **local)
        check_build_query(query, local_heuristic, resolution)
        self._local_query = (query, int(resolution))
        self._global_params, *self._global_names = make_build_params(global_.pop("heuristic", "sah"),
                                                                  global_.pop("orientation", None), **global_)
        if self._global_params.heuristic == _core.Heuristic.pah or \
                self._global_params.orientation == _core.Orientation.facing:
            raise ParameterError("the global BVH serves every ray: it cannot use PAH or SPFH (no single area)")
        self.mesh, self.top_level, self.top_level_params = mesh, top_level, tl
        if not isinstance(paper_octree, bool):
            raise TypeError(f"paper_octree must be True or False, got {paper_octree!r}")
        self.affinity_deg, self.compat, self.paper_octree = float(affinity_deg), compat, paper_octree
        self._local_names = (local_heuristic, local_orientation)

    def save(self, path) -> Path:
        """Writes the scene (its trees, index parameters, areas, mesh and per-node records) to one
        file (a versioned, checksummed format); `bvhlab.load_scene(path)` reads it back without
        building."""
        return saved.write(path, self.to_bytes())

    def to_bytes(self) -> bytes:
        """What `save` writes (and what pickling a Scene stores)."""
        local = dict(zip(("heuristic", "orientation"), self._local_names, strict=True))
        local |= dict(zip(("query", "visibility_resolution"), self._local_query, strict=True))
        global_ = dict(zip(("heuristic", "orientation"), self._global_names, strict=True))
        header = dict(areas=[a.spec() for a in self.areas], top_level=self.top_level,
                      top_level_params=self.top_level_params, affinity_deg=self.affinity_deg, compat=self.compat,
                      paper_octree=self.paper_octree, ray_space=self.ray_space,
                      local=local | build_params_dict(self._local_params),
                      global_=global_ | build_params_dict(self._global_params))
        records = [saved.record_array(r) for r in self._records]
        return saved.encode("scene", header, self.mesh, records, self._core.save())

    def __reduce__(self):
        return scene_from_bytes, (self.to_bytes(),)

    @classmethod
    def from_rays(cls, mesh: Mesh, rays: np.ndarray, max_areas: int = 8, affinity_deg: float = 5.0,
                  min_share: float = 0.01, sample: int = 100_000, seed: int = 0, query: str = "closest",
                  threads: int | None = None, **scene_params) -> Scene:
        """A scene specialised to a batch of rays, in one call: areas fitted to a sample of them
        (`bvhlab.fit_areas`), each kept only if specialising pays for its rays of the sample
        traced as `query`, as measured: the scene's batch on them faster than the global BVH's
        (`speedup` above 1; the cost model's verdict, which counts box and triangle tests of the
        ray-by-ray path and is blind to ray-space structures, packets and the batch's first
        pass, is reported beside it). The scene's `fitted` attribute reports it:
        `areas` (a DataFrame: each area's kind, share of the rays, verdict, h, h*, measured
        speed-up, kept, reading, spec), `expected_speedup` (the sample's time in the global BVH
        alone, in its faster order, over its time in the scene), `assignment` (per ray of the
        batch, the kept area that covers it, or -1) and `fit` (what fit_areas found, kept or
        not). `scene_params` go to the constructor."""
        import pandas as pd

        from .break_even import best_seconds
        from .fit import fit_areas

        rays = check_rays(rays)
        fitted = fit_areas(rays, max_areas, affinity_deg, min_share, sample, seed, bounds=mesh.bounds)
        lo, hi = mesh.bounds
        inside = [a.meets_box(lo, hi) for a in fitted.areas]
        rng = np.random.default_rng(seed)
        probe = rays[np.sort(rng.choice(len(rays), size=sample, replace=False))] if len(rays) > sample else rays
        candidates = [a for a, ok in zip(fitted.areas, inside, strict=True) if ok]
        verdicts = iter([])
        if candidates:
            trial = cls(mesh, candidates, affinity_deg=affinity_deg, threads=threads, **scene_params)
            verdicts = iter(trial.break_even(probe, query, threads).to_dict("records"))
        rows, kept = [], []
        for i, (area, share, ok) in enumerate(zip(fitted.areas, fitted.shares, inside, strict=True)):
            row = next(verdicts) if ok else dict(verdict="outside the mesh's bounds",
                                                 reading="its volume misses the mesh: nothing to specialise")
            keep = bool(ok and np.isfinite(row.get("speedup", np.nan)) and row["speedup"] > 1)
            rows.append(dict(area=i, kind=area.kind, share=share, verdict=row["verdict"], h=row.get("h", np.nan),
                             h_star=row.get("h_star", np.nan), speedup=row.get("speedup", np.nan), kept=keep,
                             reading=row["reading"], spec=area.spec()))
            if keep:
                kept.append(area)
        # The trial scene is the answer when it kept every candidate.
        scene = trial if candidates and len(kept) == len(candidates) else \
            cls(mesh, kept, affinity_deg=affinity_deg, threads=threads, **scene_params)
        renumber = {i: k for k, i in enumerate(r["area"] for r in rows if r["kept"])}
        assignment = np.array([renumber.get(int(a), -1) for a in range(len(fitted.areas))] + [-1],
                              dtype=np.int32)[fitted.assignment]
        glob = scene.global_bvh
        mode = query if query != "all" else "closest"
        t_global = min(best_seconds(lambda order=order: glob.intersect(probe, mode, threads=threads, order=order), 3)
                       for order in ORDERS)
        t_scene = best_seconds(lambda: scene.trace(probe, mode, threads=threads), 3)
        scene.fitted = dict(areas=pd.DataFrame(rows), expected_speedup=t_global / t_scene if t_scene > 0 else np.nan,
                            assignment=assignment, fit=fitted)
        return scene

    def trace(self, rays: np.ndarray, mode: str = "closest", stats: bool = False, threads: int | None = None,
              compare_global: bool = False, order: str = "coherent") -> SceneHits:
        """Traces a (n, 8) float32 batch; the answers are the global BVH's, ray by ray. Mode
        "all" answers the nearest hit too, with the counters of traversals that never stop
        early (the paper's "real cost").

        Closest and any queries without stats or compare_global are traced in coherent order
        (the default): grouped by the area each ray is affine to, each group along a Morton
        curve of where its rays cross the area's window, each ray's local part through its
        area's local BVH. order="caller" traces ray by ray in the given order (as the counters
        always are)."""
        rays = check_rays(rays)
        if mode not in MODES:
            raise ParameterError(f"unknown mode '{mode}' (expected {_choices(MODES)})")
        check_order(order)
        n = len(rays)
        out = answer_arrays(n)
        counters = np.empty((n, len(_core.SCENE_COUNTER_COLUMNS)), dtype=np.int32) if stats else None
        glob = np.empty((n, 4), dtype=np.uint32) if compare_global else None
        self._core.trace(rays, mode, **out, stats=counters, global_stats=glob, threads=_threads(threads), order=order)
        lc, lt = self._local_params.c_box, self._local_params.c_tri
        gc, gt = self._global_params.c_box, self._global_params.c_tri
        if counters is not None:
            for k, name in enumerate(_core.SCENE_COUNTER_COLUMNS):
                out[name] = counters[:, k].copy()
            out["resolved_locally"] = out["resolved_locally"].astype(bool)
            out["local_cost"] = lc * out["local_box_tests"] + lt * out["local_triangle_tests"].astype(np.float64)
            out["fallback_cost"] = (gc * out["fallback_box_tests"]
                                    + gt * out["fallback_triangle_tests"].astype(np.float64))
            out["lookup_cost"] = gc * (out["lookup_nodes"] + out["lookup_tests"]).astype(np.float64)
            out["cost"] = out["local_cost"] + out["fallback_cost"] + out["lookup_cost"]
        if glob is not None:
            out["global_box_tests"], out["global_triangle_tests"] = glob[:, 0].copy(), glob[:, 1].copy()
            out["global_interior_visits"], out["global_leaf_visits"] = glob[:, 2].copy(), glob[:, 3].copy()
            out["global_cost"] = gc * out["global_box_tests"] + gt * out["global_triangle_tests"].astype(np.float64)
        return SceneHits(**out)

    @property
    def tolerance(self) -> float:
        """How near a volume a ray's origin counts as in it (rounding of origins sampled on a
        volume's boundary): 4e-7 of the scene's diagonal plus its largest coordinate."""
        return self._core.tolerance

    def affine_area(self, rays: np.ndarray) -> np.ndarray:
        """The area each ray is affine to (-1: none), as trace decides it."""
        rays = check_rays(rays)
        out = np.empty(len(rays), dtype=np.int32)
        self._core.affine_area(rays, out)
        return out

    def lookup(self, points) -> tuple[list[np.ndarray], np.ndarray]:
        """For each point, the areas whose volume contains it (from the top-level index), and
        the (n, 2) lookup cost: nodes visited, volume tests."""
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float32)))
        found, cost = self._core.lookup(p)
        return [np.asarray(f, dtype=np.int64) for f in found], np.asarray(cost, dtype=np.int64).reshape(-1, 2)

    def break_even(self, rays: np.ndarray, query: str = "closest", threads: int | None = None,
                   timing: bool = True, repeats: int = 3):
        """Whether specialising pays, per area, for the rays of the batch affine to it, traced
        as `query` ("closest", "any" for shadow rays, or "all"): a DataFrame with h (the share
        resolved locally), the lookup, local, fallback (of the rays that fell back) and
        global-only mean costs, the specialised cost L + C_loc + (1 - h) C_fb, the threshold
        h* = 1 - (C_glob - L - C_loc) / C_fb, the verdict ('specialise' when the specialised
        cost is below the global one); with `timing`, the measured seconds per ray of the
        scene and of the global BVH alone (its faster order; the best of `repeats` runs) and
        their ratio `speedup`; and `reading`, the verdict in words (python/bvhlab/break_even.py)."""
        from .break_even import break_even_table

        return break_even_table(self, rays, query, threads, timing, repeats)

    def local_bvh(self, area: int) -> Bvh | None:
        """The local BVH of an area (with its per-node records, see Bvh.construction, and for a
        tree built for a query, while the scene is not one read from a file, its query_build),
        or None when the area's volume meets no triangle. `area` indexes `areas` (IndexError outside it)."""
        if isinstance(area, bool) or not isinstance(area, (int, np.integer)):
            raise TypeError(f"area must be an integer index, got {area!r}")
        if not 0 <= area < len(self.areas):
            raise IndexError(f"area {area} out of range: the scene has {len(self.areas)} area(s)")
        core = self._core.local(int(area))
        if core is None:
            return None
        heuristic, orientation = self._local_names
        choice = self._core.local_query_build(int(area))
        return Bvh(core, self._local_params, self.mesh, sum(core.timings), heuristic, orientation, self.areas[area],
                   self._records[area], None if choice is None else dict(query=self._local_query[0], **choice))

    @property
    def ray_space_trees(self) -> list[bool]:
        """Per area, whether a coherent batch traces its own rays through a local structure built
        in the area's ray space, a tree or a grid (kept where a grid of the area's rays costs
        less there; docs/coherent.md, "Ray-space trees and grids"). The answers are the same
        either way."""
        return [b > 0 for b in self._core.ray_space_bytes()]

    @property
    def ray_space_layouts(self) -> list[str | None]:
        """Per area, the layout of its ray-space structure: "tree" (boxes in ray space), "grid"
        (cells of the window, each cell's triangles nearest first; point areas), or None where
        ray_space_trees is False."""
        return [layout or None for layout in self._core.ray_space_layouts()]

    @property
    def global_bvh(self) -> Bvh:
        """The global BVH (SAH unless `global_` says otherwise), over every triangle."""
        core = self._core.global_bvh()
        return Bvh(core, self._global_params, self.mesh, sum(core.timings), *self._global_names)

    def index_cells(self):
        """The top-level index's leaf cells as a DataFrame: lo_x .. hi_z (a box; for the kdtree
        the bounding box of the leaf's convex region), `listed` (areas the cell lists) and
        `certain` (of those, the ones that contain the whole cell: no volume test). A list index
        is one cell, the volumes' bounds."""
        import pandas as pd

        columns = list(_core.INDEX_CELL_COLUMNS)
        raw = np.asarray(self._core.index_cells(), dtype=np.float64).reshape(-1, len(columns))
        df = pd.DataFrame(raw, columns=columns)
        return df.astype({"listed": np.int64, "certain": np.int64})

    @property
    def memory(self) -> dict:
        """Bytes of the local BVHs (a list, per area), the ray-space trees (likewise, 0 where an
        area has none: ray_space_trees), the global BVH, the index, and in total."""
        local = [b.memory_bytes if (b := self.local_bvh(i)) else 0 for i in range(len(self.areas))]
        space = [int(b) for b in self._core.ray_space_bytes()]
        index = self._core.index_stats[2]
        return {"local": local, "ray_space": space, "global": self._core.global_memory_bytes, "index": index,
                "total": sum(local) + sum(space) + self._core.global_memory_bytes + index}

    @property
    def index_stats(self) -> dict:
        nodes, leaves, size = self._core.index_stats
        return {"kind": self.top_level, "nodes": nodes, "leaves": leaves, "bytes": size}


def scene_from_bytes(data: bytes, source: str = "bytes") -> Scene:
    """The Scene that `Scene.to_bytes` gave (SavedFileError naming `source` if it is not one)."""
    head, mesh, rows, core = saved.decode(data, "scene", source)
    areas = [area_from_spec(spec) for spec in head["areas"]]
    if len(rows) != len(areas):
        raise SavedFileError(f"{source}: corrupt file: {len(rows)} build records for {len(areas)} areas")
    scene = Scene.__new__(Scene)
    scene._configure(mesh, areas, head["local"], head["global_"], head["top_level"], head["top_level_params"],
                     head["affinity_deg"], head["compat"], None, head.get("paper_octree", False),
                     head.get("ray_space", "auto"))
    scene._records = [saved.restore_record(r) for r in rows]
    scene._core = _core.Scene.load(core, [a._core for a in areas], source, scene.ray_space)
    return scene


def load_scene(path) -> Scene:
    """The Scene that `Scene.save(path)` wrote: the same trees, areas, index and parameters, so
    it answers every query as the saved one did. A file that is not one, is corrupt, holds a
    BVH or comes from a newer format raises bvhlab.SavedFileError saying which."""
    return scene_from_bytes(saved.read(path), str(path))
