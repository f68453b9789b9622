"""Building a BVH over a mesh and tracing rays through it."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core, saved
from .area import area_from_spec
from .errors import MeshError, ParameterError, SavedFileError
from .mesh import Mesh
from .rays import check_rays
from .threads import check_threads as _threads

# The choices and names the core knows, read from it (each is listed once, in C++).
MODES = _core.MODES
HEURISTICS = _core.HEURISTICS
ORIENTATIONS = _core.ORIENTATIONS
BUILD_PARAMETERS = _core.BUILD_PARAMETERS
WIDTHS = (2, 4, 8)
# The width build_bvh and Scene use when none is given: the fastest on this build's CPU.
DEFAULT_WIDTH = _core.BuildParams.default_width
# The paper's values in bvhlab's terms, for builds that reproduce it (with paper_splits, its builder too).
PAPER_PARAMETERS = dict(
    # The original's maxTrianglesPerLeaf 2 made a leaf of a node with fewer than 2 triangles, and
    # it never weighed a split against a leaf: in bvhlab's terms, leaves of 1 and always_split.
    max_triangles_per_leaf=1, always_split=True, max_levels=100, bins=40, max_non_fallback_levels=100,
    split_plane_quality_threshold=0.4, acceptable_children_father_hit_probability_ratio=1.3,
    excellent_children_father_hit_probability_ratio=0.9, max_leaf_cost=0.0, max_leaf_area=0.0,
    max_leaf_hit_probability=0.0,
)
STRATEGIES = _core.STRATEGIES
# Build presets, as Embree's build qualities (include/bvhlab/build.h).
QUALITIES = _core.QUALITIES
# The binary node as the core lays it out (include/bvhlab/bvh.h).
NODE_DTYPE = np.dtype({"names": [f[0] for f in _core.NODE_FIELDS], "formats": [f[1] for f in _core.NODE_FIELDS],
                       "offsets": [f[2] for f in _core.NODE_FIELDS], "itemsize": _core.NODE_SIZE})


def answer_arrays(n: int) -> dict[str, np.ndarray]:
    """Room for a batch's answers, t, prim, u and v, one array each: the core writes into them."""
    return dict(t=np.empty(n, np.float32), prim=np.empty(n, np.int32), u=np.empty(n, np.float32),
                v=np.empty(n, np.float32))


ORDERS = _core.ORDERS


def _choices(names) -> str:
    return ", ".join(map(repr, names[:-1])) + f" or {names[-1]!r}"


def check_order(order: object) -> None:
    if order not in ORDERS:
        raise ParameterError(f"unknown order {order!r} (expected {_choices(ORDERS)})")



@dataclass
class Hits:
    """Answers for a ray batch: `t` (+inf on a miss), `prim` (-1 on a miss), `u`, `v`.

    With `stats=True` also per-ray `box_tests`, `triangle_tests`, `interior_visits`,
    `leaf_visits` and `cost` (C_box box_tests + C_tri triangle_tests); in mode "all",
    `hit_count` counts every triangle the segment meets.
    """

    t: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    box_tests: np.ndarray | None = None
    triangle_tests: np.ndarray | None = None
    interior_visits: np.ndarray | None = None
    leaf_visits: np.ndarray | None = None
    cost: np.ndarray | None = None
    hit_count: np.ndarray | None = None

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays that are present, by name (for np.savez, pandas)."""
        return {k: v for k, v in vars(self).items() if v is not None}

    @classmethod
    def concat(cls, parts: list[Hits]) -> Hits:
        """One result from the results of consecutive slices of a batch."""
        fields = parts[0].arrays().keys()
        return cls(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields})

    def to_frame(self):
        """The arrays as a pandas DataFrame, a row per ray (with a `hit` column)."""
        import pandas as pd

        return pd.DataFrame(self.arrays() | {"hit": self.hit})

    def __len__(self) -> int:
        return len(self.t)


class Bvh:
    """A BVH over a mesh's triangles; made by `build_bvh`."""

    def __init__(self, core: _core.TriangleBvh, params: _core.BuildParams, mesh: Mesh, build_seconds: float,
                 heuristic: str = "sah", orientation: str = "all", area=None, record=None,
                 query_build: dict | None = None):
        self._core = core
        self._params = params
        self._record = record
        self.mesh = mesh
        self.build_seconds = build_seconds
        self.heuristic, self.orientation, self.area = heuristic, orientation, area
        # Of a tree built for closest or any hits (build_bvh's query): {"query", "kept",
        # "predicted"}, the candidate kept and each candidate's predicted cost; else None.
        self.query_build = query_build

    def save(self, path) -> Path:
        """Writes the tree, its mesh, parameters and per-node records to one file (a versioned,
        checksummed format); `bvhlab.load_bvh(path)` reads it back without building."""
        return saved.write(path, self.to_bytes())

    def to_bytes(self) -> bytes:
        """What `save` writes (and what pickling a Bvh stores)."""
        area = self.area.spec() if self.area is not None else None
        header = dict(heuristic=self.heuristic, orientation=self.orientation, area=area,
                      params=self.params, build_seconds=self.build_seconds, query_build=self.query_build)
        return saved.encode("bvh", header, self.mesh, [saved.record_array(self._record)], self._core.save())

    def __reduce__(self):
        return bvh_from_bytes, (self.to_bytes(),)

    @property
    def params(self) -> dict:
        """The build parameters by name (BUILD_PARAMETERS), as the quality preset and the
        arguments made them."""
        return build_params_dict(self._params)

    @property
    def width(self) -> int:
        """Children per node of the tree that `intersect` traces: 2, 4 or 8."""
        return self._core.width

    @property
    def node_count(self) -> int:
        """Nodes of the binary tree the builder made (what `nodes()` and `construction()` list)."""
        return self._core.node_count

    @property
    def leaf_count(self) -> int:
        """Leaves of the binary tree the builder made."""
        return self._core.leaf_count

    @property
    def depth(self) -> int:
        """Levels of the binary tree below its root."""
        return self._core.depth

    @property
    def traced_node_count(self) -> int:
        """Nodes of the tree `intersect` traces (the wide one for width 4 and 8)."""
        return self._core.traced_node_count

    @property
    def traced_leaf_count(self) -> int:
        """Leaves of the tree `intersect` traces."""
        return self._core.traced_leaf_count

    @property
    def triangle_count(self) -> int:
        """Triangles in the tree: the mesh's, less the degenerate ones."""
        return self._core.triangle_count

    @property
    def reference_count(self) -> int:
        """Leaf slots: triangle_count, plus the references spatial splits duplicated (a
        triangle cut by a split plane is referenced on both sides; `prim_ids()` repeats it)."""
        return self._core.reference_count

    @property
    def memory_bytes(self) -> int:
        return self._core.memory_bytes

    @property
    def c_box(self) -> float:
        return self._params.c_box

    @property
    def c_tri(self) -> float:
        return self._params.c_tri

    def cost(self, area=None, tree: str = "traced", probability=None, query: str = "all", visibility=None,
             resolution: int = 256, compat: str | None = None, model: str | None = None,
             threads: int | None = None) -> float:
        """Predicted cost of a ray that never stops early, the root's box test counted:
        C_box P(root) + sum of k C_box P(n) over interior nodes of k children + sum of
        C_tri |leaf| P(leaf). With P = SA(n) / SA(root) (no area) it is the SAH estimate; with an
        influence area, P is the area's exact hit probability and the estimate is PAH's: the
        expected all-hits cost of the area's own rays. `tree`: "traced" (the tree `intersect`
        traces, whose measured all-hits cost this predicts) or "binary" (the tree the builder
        made; the same for width 2). `probability`: a function fn(lo, hi) as build_bvh's
        heuristic="custom" takes, in place of SA or the area's P.

        query="closest" or "any" predicts the area's closest-hit or any-hit cost instead, from
        the area's `visibility` (area.visibility(self, resolution) when not given;
        docs/visibility.md). model="traced" (the default): each of the visibility's cell rays
        traced through this tree as `intersect` traces it, in its order and stopping where it
        stops, its cost weighted by the cell's share of the area's rays (`threads` trace them).
        model="reach" (closest hits only): the sum above with P_reach, the share of the area's
        rays that meet a node's box before their first hit, in place of P: the nodes every
        closest-hit traversal visits, whatever its order, and what query="closest" builds
        minimise; it leaves out the nodes a nearer child's subtree visits past the first hit
        before finding it, so it is a few percent low.

        compat="paper" is the original program's estimate of the binary tree (bvhlab.paper):
        its P (paper_probability with an area, else SA(n) / SA(root)), each at most 1, and no
        term for the root's own box test."""
        if compat not in (None, "paper"):
            raise ParameterError(f"unknown compat '{compat}' (expected None or 'paper')")
        if compat == "paper":
            if query != "all" or probability is not None or visibility is not None or model is not None:
                raise ParameterError("compat='paper' is the original's all-hits estimate: no query, probability, "
                                     "visibility or model")
            return self.paper_cost(area)
        if tree not in ("traced", "binary"):
            raise ParameterError(f"unknown tree '{tree}' (expected 'traced' or 'binary')")
        binary = tree == "binary"
        if query not in COST_QUERIES:
            raise ParameterError(f"unknown query '{query}' (expected {_choices(COST_QUERIES)})")
        if query != "all":
            return self._visibility_cost(area, query, visibility, resolution, probability, binary, model, threads)
        if model is not None:
            raise ParameterError(f"a model is for query='closest' or 'any' (the all-hits cost is exact), got "
                                 f"{model!r}")
        if visibility is not None:
            raise ParameterError("a visibility is for query='closest' or 'any'")
        if probability is not None:
            if area is not None:
                raise ParameterError("give an area or a probability function, not both")
            return self._core.function_cost(checked_probability(probability), self._params.c_box,
                                            self._params.c_tri, binary)
        if area is None:
            return self._core.sah_cost(self._params.c_box, self._params.c_tri, binary)
        return self._core.pah_cost(area._core, self._params.c_box, self._params.c_tri, binary)

    def _visibility_cost(self, area, query: str, visibility, resolution, probability, binary: bool, model,
                         threads) -> float:
        """cost(query="closest" | "any"): the traced or the reach model, on the area's visibility."""
        model = "traced" if model is None else model
        if model not in COST_MODELS:
            raise ParameterError(f"unknown model {model!r} (expected {_choices(COST_MODELS)})")
        if model == "reach" and query != "closest":
            raise ParameterError(f"model 'reach' predicts closest hits only (P_reach is the share of rays that "
                                 f"meet a box before their first hit), got query {query!r}")
        if model == "traced" and binary and self.width != 2:
            raise ParameterError(f"model 'traced' traces the tree that is traced, not the binary one of a width "
                                 f"{self.width} tree (tree='binary' takes model='reach')")
        if probability is not None:
            raise ParameterError(f"query={query!r} takes its probability from the visibility, not a function")
        if visibility is None:
            if area is None:
                raise ParameterError(f"query={query!r} needs an area or its visibility")
            visibility = area.visibility(self, resolution, threads=threads)
        elif area is not None and visibility.area is not area:
            raise ParameterError("the visibility is another area's")
        if model == "reach":
            return self._core.reach_cost(visibility._core, self._params.c_box, self._params.c_tri, binary)
        return visibility._core.traced_cost(self._core, query, self._params.c_box, self._params.c_tri,
                                            _threads(threads))

    def paper_cost(self, area=None, probability: bool = True, root_test: bool = False) -> float:
        """The binary tree's all-hits estimate the original's way (bvhlab.paper): with
        `probability` its P (paper_probability with an area, else SA(n) / SA(root)), each at most
        1, else the exact P; with `root_test` False (the original's) no term for the root's own
        box test. cost(area, compat="paper") is paper_cost(area)."""
        return self._core.paper_cost(None if area is None else area._core, self._params.c_box,
                                     self._params.c_tri, bool(probability), bool(root_test))

    def construction(self):
        """Per-node records of the build, depth-first, as a pandas DataFrame: index (into
        nodes()), depth, leaf, count, lo_x .. hi_z, strategy (leaf, heuristic, fallback,
        median), orientations_tried, axis, bin, split_cost, p_father (the node's P under the
        build's heuristic), p_left, p_right, seconds (with BVHLAB_NODE_TIMINGS, else 0)."""
        import pandas as pd

        df = pd.DataFrame(saved.record_array(self._record), columns=list(_core.RECORD_COLUMNS))
        for c in ("index", "depth", "count", "orientations_tried", "axis", "bin"):
            df[c] = df[c].astype(np.int64)
        df["leaf"] = df["leaf"].astype(bool)
        df["strategy"] = pd.Categorical.from_codes(df["strategy"].astype(int), categories=list(STRATEGIES))
        return df

    def summary(self, area=None, levels=(1, 2, 3, 4, 5)) -> dict:
        """The built-in collectors (see bvhlab.construction.summarize): max level, node and leaf
        counts, leaf-size histogram, SAH and PAH cost, fallback share, mean orientations
        tried, sibling projected overlap per level (plain and culled), timings."""
        from .construction import summarize

        return summarize(self, area, levels)

    def nodes(self) -> np.ndarray:
        """The node array (structured: lo, first, hi, count); index 1 is padding."""
        out = np.zeros(self._core.node_storage, dtype=NODE_DTYPE)
        self._core.copy_nodes(out.view(np.float32).reshape(-1, 8))
        return out

    def prim_ids(self) -> np.ndarray:
        """Face index of each leaf slot, in leaf order."""
        out = np.empty(self.reference_count, dtype=np.uint32)
        self._core.copy_prim_ids(out)
        return out

    def intersect(self, rays: np.ndarray, mode: str = "closest", stats: bool = False,
                  threads: int | None = None, order: str = "caller") -> Hits:
        """Traces a (n, 8) float32 batch in parallel.

        With order="coherent", closest and any queries without stats are traced in a Morton
        order of the rays' origins and directions (faster for rays that travel together:
        cameras, plane waves, shadow rays to a light), neighbours of one direction eight at a
        time as SIMD packets (a wide tree); the answers are the same, in the caller's order.

        >>> hits = bvh.intersect(rays, mode="closest", stats=True)  # doctest: +SKIP
        >>> hits.t, hits.prim, hits.cost                             # doctest: +SKIP
        """
        rays = check_rays(rays)
        if mode not in MODES:
            raise ParameterError(f"unknown mode '{mode}' (expected {_choices(MODES)})")
        check_order(order)
        n = rays.shape[0]
        out = answer_arrays(n)
        counters = np.empty((n, 4), dtype=np.uint32) if stats else None
        counts = np.empty(n, dtype=np.uint32) if mode == "all" else None
        self._core.intersect(rays, mode, **out, stats=counters, counts=counts, threads=_threads(threads), order=order)
        hits = Hits(**out, hit_count=counts)
        if counters is not None:
            hits.box_tests, hits.triangle_tests, hits.interior_visits, hits.leaf_visits = (
                counters[:, k].copy() for k in range(4)
            )
            hits.cost = self.c_box * hits.box_tests.astype(np.float64) + self.c_tri * hits.triangle_tests
        return hits


def checked_probability(fn):
    """A heuristic's probability function fn(lo, hi) -> (k,) values for (k, 3) box corners, its
    answers checked (one finite value >= 0 per box) before the builder takes them."""
    if not callable(fn):
        raise TypeError(f"probability must be a function fn(lo, hi) of (k, 3) box corners, got {type(fn).__name__}")

    def checked(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        p = np.asarray(fn(lo, hi), dtype=np.float64)
        if p.shape != (len(lo),):
            raise ParameterError(f"it returned shape {p.shape} for {len(lo)} boxes (expected ({len(lo)},))")
        bad = ~(np.isfinite(p) & (p >= 0))
        if bad.any():
            i = int(np.argmax(bad))
            raise ParameterError(f"it returned {float(p[i])!r} for the box {lo[i].tolist()} .. {hi[i].tolist()} "
                                 "(expected a finite value >= 0)")
        return np.ascontiguousarray(p)

    return checked


def build_params_dict(params: _core.BuildParams) -> dict:
    """The parameters of a build by name, as make_build_params takes them."""
    return {name: getattr(params, name) for name in BUILD_PARAMETERS}


def bvh_from_bytes(data: bytes, source: str = "bytes") -> Bvh:
    """The Bvh that `Bvh.to_bytes` gave (SavedFileError naming `source` if it is not one)."""
    head, mesh, (rows,), core = saved.decode(data, "bvh", source)
    area = area_from_spec(head["area"]) if head["area"] is not None else None
    params, heuristic, orientation = make_build_params(head["heuristic"], head["orientation"], area,
                                                       **head["params"])
    tree = _core.TriangleBvh.load(core, source)
    if tree.triangle_count > mesh.triangle_count:
        raise SavedFileError(f"{source}: corrupt file: the tree holds more triangles than its mesh")
    return Bvh(tree, params, mesh, float(head["build_seconds"]), heuristic, orientation, area,
               saved.restore_record(rows), head.get("query_build"))


def load_bvh(path) -> Bvh:
    """The Bvh that `Bvh.save(path)` wrote: the same tree, mesh, parameters and records, so it
    answers every query as the saved one did. A file that is not one, is corrupt, holds a
    scene or comes from a newer format raises bvhlab.SavedFileError saying which."""
    return bvh_from_bytes(saved.read(path), str(path))


def release_build_memory() -> None:
    """Frees the memory that builds keep for the next build: a build's large temporary arrays
    come from a cache of blocks that earlier builds gave back (the largest kept: at most 8
    blocks and 256 MB), so that a program that builds again and again does not fault in fresh
    pages each time."""
    _core.release_build_memory()


def make_build_params(heuristic: str = "sah", orientation: str | None = None, area=None, *,
                      quality: str | None = None, **params):
    """Checked core build parameters: (BuildParams, heuristic, orientation), from `quality`'s
    preset (QUALITIES; "medium", the defaults, when None) and the parameters given, which
    override it. Unknown names, wrong types and bad values raise errors that name the
    parameter."""
    if quality is not None and quality not in QUALITIES:
        raise ParameterError(f"unknown quality {quality!r} (expected {_choices(QUALITIES)})")
    if heuristic not in HEURISTICS:
        raise ParameterError(f"unknown heuristic '{heuristic}' (available: {', '.join(HEURISTICS)})")
    orientation = orientation or "all"
    if orientation not in ORIENTATIONS:
        raise ParameterError(f"unknown orientation '{orientation}' (available: {', '.join(ORIENTATIONS)})")
    if area is not None and not hasattr(area, "_core"):
        raise TypeError(f"area must be a bvhlab.PlaneArea or PointArea, got {type(area).__name__}")
    core_params = _core.BuildParams.preset(getattr(_core.Quality, quality or "medium"))
    core_params.heuristic = getattr(_core.Heuristic, heuristic)
    core_params.orientation = getattr(_core.Orientation, orientation)
    for key, value in params.items():
        if key not in BUILD_PARAMETERS:
            raise TypeError(f"unknown build parameter '{key}' (known: {', '.join(BUILD_PARAMETERS)})")
        if key == "width" and (isinstance(value, bool) or value not in WIDTHS):
            raise ParameterError(f"build parameter 'width' must be one of {', '.join(map(str, WIDTHS))}, got {value!r}")
        try:
            setattr(core_params, key, value)
        except TypeError as e:
            raise TypeError(f"build parameter '{key}' has the wrong type: {value!r}") from e
    core_params.validate()
    return core_params, heuristic, orientation


BUILD_QUERIES = ("all", "closest", "any")
COST_QUERIES = ("all", "closest", "any")
COST_MODELS = ("traced", "reach")


def check_build_query(query, heuristic: str, visibility_resolution) -> None:
    """The query a tree is built for, checked: "all" (the heuristic's P: the all-hits cost),
    "closest" or "any" (the candidate on P_reach, on the area's P or on SA that the area's
    visibility at `visibility_resolution` predicts cheapest for that query: docs/visibility.md)."""
    if query not in BUILD_QUERIES:
        raise ParameterError(f"unknown query {query!r} (expected {_choices(BUILD_QUERIES)})")
    if query != "all" and heuristic != "pah":
        raise ParameterError(f"query {query!r} builds on the area's P and P_reach: it needs heuristic 'pah', "
                             f"got {heuristic!r}")
    if isinstance(visibility_resolution, bool) or not isinstance(visibility_resolution, (int, np.integer)) or \
            not 1 <= visibility_resolution <= 2048:
        raise ParameterError(f"visibility_resolution must be an integer in [1, 2048], got {visibility_resolution!r}")


def build_bvh(mesh: Mesh, heuristic: str = "sah", threads: int | None = None, *, orientation: str | None = None,
              area=None, triangles=None, probability=None, quality: str | None = None, query: str = "all",
              visibility_resolution: int = 256, **params) -> Bvh:
    """Builds a BVH over `mesh`, or over the faces listed in `triangles`.

    `heuristic`: "sah" (surface area), "pah" (projected area under `area`, an influence
    area) or "custom": P(box) from `probability`, a function fn(lo, hi) that takes (k, 3)
    float32 arrays of box corners and returns k probabilities (the builder calls it in batches:
    a heuristic prototyped in Python; docs/extending.md), or an area's Visibility, whose P_reach
    the core computes (docs/visibility.md). `orientation`: "all" (every axis, the
    cheapest split wins; the default), "longest" (LSPH) or "facing" (SPFH, needs `area`).

    Parameters, with bvhlab's defaults (the paper's names; `PAPER_PARAMETERS` has the paper's
    values): `bins` 32, `max_triangles_per_leaf` 2 (a node with at most this many triangles is
    a leaf), `max_leaf_size` 8 (a node with more is always split), `always_split` False (when
    True, never weigh a split against a leaf, as the paper's builder did), `max_leaf_cost`,
    `max_leaf_area`, `max_leaf_hit_probability` 0 (off), `max_levels` 100,
    `max_non_fallback_levels` 100, `split_plane_quality_threshold` 0.4,
    `acceptable_children_father_hit_probability_ratio` 1.3,
    `excellent_children_father_hit_probability_ratio` 0.9, `sah_weight` 0 (PAH only: build with
    (1 - w) P_area + w SA/SA_root, a regularisation towards SAH), `spatial_splits` False
    (planes that cut triangles are weighed where object splits overlap by more than
    `spatial_alpha` 1e-3 of the root's P; cut triangles are referenced on both sides, at most
    `reference_budget` 1.0 x the triangles more: `reference_count`), `optimize` 0 (rounds of
    reinsertion after the build: subtrees moved where the build's own P says the tree costs
    less; 3 takes most of the gain, docs/design.md), `c_box` 1.0, `c_tri` 1.2,
    `parallel_threshold` 4096. `paper_splits` False (the original program's builder, with its
    rules `paper_root_orientation`, `paper_fallback_axis`, `paper_planes`, each True) and
    `paper_probability` False (its PAH probability) reproduce the published trees
    (bvhlab.paper, docs/reproduction.md). `threads=None` uses all cores; the tree is the same
    for every thread count.

    `query` ("all", "closest" or "any"; with heuristic "pah"): "closest" and "any" build a tree
    for that query's cost from the area's visibility through the whole mesh on a raster of
    `visibility_resolution` squared cells (docs/visibility.md): three candidates, on P_reach (the
    share of the area's rays that meet a box before their first hit, as heuristic="custom" with
    probability=area.visibility(mesh) builds it), on the area's P and on SA, every other
    parameter the same, and keeps the one whose cost for the query the visibility predicts
    lowest (Bvh.cost(area, query=...)); `Bvh.query_build` says which, with each one's cost.

    `quality` ("fast", "medium" or "high"; default "medium") starts from a preset, as Embree's
    build qualities: "fast" builds with 8 bins and leaves of up to 8 triangles (a third less
    time than "medium" on the bunny and Sponza, for 4-10% more SAH cost), "high" with spatial
    splits and 3 rounds of reinsertion (docs/build_quality.md); parameters given override it.

    `width` (2, 4 or 8; default `DEFAULT_WIDTH`, the fastest on this CPU): children per node of
    the tree that is traced. For 4 and 8 the binary tree is collapsed into a wide one under the
    probability that built it (SA, or the area's P), weighing `collapse_node_cost` (a wide node's
    visit in units of C_box; 8) against C_tri per triangle, with leaves of at most
    `collapse_leaf_size` (8) triangles. Answers are the same for every width.

    >>> bvh = build_bvh(load_mesh(scene_path("bunny")))  # doctest: +SKIP
    >>> local = build_bvh(mesh, heuristic="pah", orientation="facing", area=area,
    ...                   triangles=area.select_triangles(mesh))  # doctest: +SKIP
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"mesh must be a bvhlab.Mesh (see bvhlab.load_mesh), got {type(mesh).__name__}")
    core_params, heuristic, orientation = make_build_params(heuristic, orientation, area, quality=quality, **params)
    if (heuristic == "custom") != (probability is not None):
        raise ParameterError("heuristic 'custom' takes its P from probability=fn, and probability= needs "
                             f"heuristic='custom' (got heuristic {heuristic!r}"
                             f"{', no probability' if probability is None else ', a probability'})")
    if (heuristic == "pah" or orientation == "facing") and area is None:
        raise ParameterError(f"heuristic '{heuristic}' with orientation '{orientation}' needs an influence area "
                             "(area=...)")
    check_build_query(query, heuristic, visibility_resolution)
    visibility = None
    if query != "all":  # the candidates in the core, from the area's visibility
        visibility = area.visibility(mesh, resolution=int(visibility_resolution), threads=threads)
    subset = None
    if triangles is not None:
        subset = np.asarray(triangles)
        if subset.ndim != 1 or (subset.size and not np.issubdtype(subset.dtype, np.integer)):
            raise ValueError("triangles must be a 1-d array of face indices")
        if subset.size and (subset.min() < 0 or subset.max() >= mesh.triangle_count):
            raise ValueError(f"triangles: face index out of range for {mesh.triangle_count} faces")
        subset = np.ascontiguousarray(subset, dtype=np.uint32)
    nthreads = _threads(threads)
    record = _core.Construction()
    start = time.perf_counter()
    try:
        if visibility is not None:
            core, choice = _core.TriangleBvh.build_for_query(
                mesh.vertices, mesh.faces, core_params, query, area._core, visibility._core, nthreads, record, subset)
            return Bvh(core, core_params, mesh, time.perf_counter() - start, heuristic, orientation, area, record,
                       dict(query=query, **choice))
        reach = probability._core if isinstance(getattr(probability, "_core", None), _core.Visibility) else None
        function = checked_probability(probability) if probability is not None and reach is None else None
        core = _core.TriangleBvh(mesh.vertices, mesh.faces, core_params, nthreads,
                                 area._core if area is not None else None, record, subset, function, reach)
    except MeshError as e:
        raise MeshError(f"{mesh.name}: {e}") from e
    return Bvh(core, core_params, mesh, time.perf_counter() - start, heuristic, orientation, area, record)


def brute_force_intersect(mesh: Mesh, rays: np.ndarray, mode: str = "closest") -> tuple[Hits, np.ndarray]:
    """Reference answers with every triangle tested (slow: for tests). Returns (hits, hit_count)."""
    rays = check_rays(rays)
    out = answer_arrays(rays.shape[0])
    counts = np.empty(rays.shape[0], dtype=np.uint32)
    _core.brute_force_intersect(mesh.vertices, mesh.faces, rays, mode, **out, counts=counts)
    hits = Hits(**out)
    return hits, counts


def brute_force_all_hits_stats(bvh: Bvh, rays: np.ndarray) -> np.ndarray:
    """(n, 4) box_tests, triangle_tests, interior_visits, leaf_visits found by testing every node."""
    rays = check_rays(rays)
    out = np.empty((rays.shape[0], 4), dtype=np.uint32)
    bvh._core.brute_force_all_hits_stats(rays, out)
    return out
