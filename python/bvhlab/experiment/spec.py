"""Checking an experiment document: every key, type and value, with errors that name the
file, the key and the value; the checked cases and specs the runner takes."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .. import _core
from ..area import DISTRIBUTIONS, PlaneArea, PointArea
from ..bvh import (
    BUILD_PARAMETERS,
    BUILD_QUERIES,
    HEURISTICS,
    ORIENTATIONS,
    QUALITIES,
    check_build_query,
    make_build_params,
)
from ..errors import AreaError, ParameterError
from ..mesh import scene_path
from ..paper import SWITCHES
from ..rays import RAY_FILE_SUFFIXES
from ..scene import TOP_LEVEL_RANGES
from ..viewdata import VIEW_DEPTH

SECTIONS = ("experiment", "meshes", "generators", "areas", "builds", "cases", "sweep")
# Names of meshes, generators, areas, builds and cases become parts of file names.
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
ORIENTATION_NAMES = {"facing": "spfh", "longest": "lsph", "all": "all"}


class ExperimentError(ValueError):
    """A bad experiment file: the message names the file, the key and the value."""


# ---------------------------------------------------------------------------------------------
# Checking values


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise ExperimentError(f"{self.source}: {key}: {problem}")

    def number(self, key, v, lo=-math.inf, hi=math.inf, positive=False):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"expected a number, got {v!r}")
        if not math.isfinite(v):
            self.fail(key, f"must be finite, got {v!r}")
        if positive and not v > 0:
            self.fail(key, f"must be positive, got {v!r}")
        if not lo <= v <= hi:
            self.fail(key, f"must be in [{lo}, {hi}], got {v!r}")
        return float(v)

    def integer(self, key, v, lo=0, hi=None):
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, f"expected an integer, got {v!r}")
        if v < lo or (hi is not None and v > hi):
            self.fail(key, f"must be >= {lo}, got {v!r}" if hi is None else f"must be in [{lo}, {hi}], got {v!r}")
        return int(v)

    def string(self, key, v, choices=None):
        if not isinstance(v, str):
            self.fail(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            self.fail(key, f"unknown value {v!r} (expected one of {', '.join(map(repr, choices))})")
        return v

    def vector(self, key, v, n=3, positive=False):
        if not isinstance(v, list) or len(v) != n:
            self.fail(key, f"expected a list of {n} numbers, got {v!r}")
        return [self.number(f"{key}[{i}]", x, positive=positive) for i, x in enumerate(v)]

    def table(self, key, v):
        if not isinstance(v, dict):
            self.fail(key, f"expected a table, got {v!r}")
        return v

    def names(self, key, table):
        """The names a section gives (they become file names): plain identifiers only."""
        for name in table:
            self.name(f"{key}.{name}", name)
        return table

    def name(self, key, v):
        if not isinstance(v, str) or not NAME.fullmatch(v):
            self.fail(key, f"names must be letters, digits, '_', '-' and '.' (not first), got {v!r}")
        return v

    def keys(self, key, table, allowed):
        for k in table:
            if k not in allowed:
                where = f"{key}.{k}" if key else k
                self.fail(where, f"unknown key (known: {', '.join(sorted(allowed))})")

    def required(self, key, table, name):
        if name not in table:
            self.fail(f"{key}.{name}", "missing")
        return table[name]


@dataclass
class Case:
    """One test case under one build: what a results row describes."""

    name: str
    label: str
    scene: str
    area: str
    build: str
    rays: dict
    sweep: dict = field(default_factory=dict)


def _check_mesh(check, key, spec, base: Path):
    check.table(key, spec)
    if "parts" in spec:  # a mesh joined from transformed parts
        check.keys(key, spec, {"parts"})
        parts = spec["parts"]
        if not isinstance(parts, list) or not parts:
            check.fail(f"{key}.parts", f"expected a non-empty list of tables, got {parts!r}")
        return {"parts": [_check_generator(check, f"{key}.parts[{i}]", p) if isinstance(p, dict) and "kind" in p
                          else _check_mesh(check, f"{key}.parts[{i}]", p, base) for i, p in enumerate(parts)]}
    check.keys(key, spec, {"path", "scale", "rotation", "translation"})
    path = check.string(f"{key}.path", check.required(key, spec, "path"))
    if path.startswith("bundled:"):
        try:
            resolved = scene_path(path.removeprefix("bundled:"))
        except FileNotFoundError as e:
            check.fail(f"{key}.path", str(e))
    else:
        resolved = (base / path).resolve()
        if not resolved.exists():
            check.fail(f"{key}.path", f"no such file {path!r} (relative to the experiment file)")
    scale = spec.get("scale", 1.0)
    scale = check.vector(f"{key}.scale", scale, positive=True) if isinstance(scale, list) else \
        [check.number(f"{key}.scale", scale, positive=True)] * 3
    return {"path": resolved, "scale": scale,
            "rotation": check.vector(f"{key}.rotation", spec.get("rotation", [0, 0, 0])),
            "translation": check.vector(f"{key}.translation", spec.get("translation", [0, 0, 0]))}


def _check_generator(check, key, spec):
    check.table(key, spec)
    kind = check.string(f"{key}.kind", check.required(key, spec, "kind"), ["random_triangles", "room"])
    check.keys(key, spec, {"kind", "count", "region", "edge", "seed", "paper_seed", "paper_skip"}
               if kind == "random_triangles" else {"kind", "region"})
    region = spec.get("region", [[0, 0, 0], [10, 10, 10]])
    if not isinstance(region, list) or len(region) != 2:
        check.fail(f"{key}.region", f"expected [[x0, y0, z0], [x1, y1, z1]], got {region!r}")
    lo, hi = (check.vector(f"{key}.region[{i}]", r) for i, r in enumerate(region))
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        check.fail(f"{key}.region", f"the low corner must be below the high one, got {region!r}")
    if kind == "room":
        return {"kind": kind, "region": [lo, hi]}
    return {"kind": kind, "count": check.integer(f"{key}.count", check.required(key, spec, "count"), lo=1),
            "region": [lo, hi], "edge": check.number(f"{key}.edge", spec.get("edge", 1.0), positive=True),
            "seed": check.integer(f"{key}.seed", spec.get("seed", 1)),
            # Under paper_random_scenes: std::mt19937(paper_seed), paper_skip triangles dropped first.
            "paper_seed": check.integer(f"{key}.paper_seed", spec.get("paper_seed", 1), lo=0, hi=2**32 - 1),
            "paper_skip": check.integer(f"{key}.paper_skip", spec.get("paper_skip", 0), lo=0)}


def _check_area(check, key, spec):
    check.table(key, spec)
    kind = check.string(f"{key}.kind", check.required(key, spec, "kind"), ["plane", "point"])
    if kind == "plane":
        check.keys(key, spec, {"kind", "center", "direction", "size", "depth", "up"})
        args = dict(center=check.vector(f"{key}.center", check.required(key, spec, "center")),
                    direction=check.vector(f"{key}.direction", check.required(key, spec, "direction")),
                    size=check.vector(f"{key}.size", check.required(key, spec, "size"), n=2, positive=True),
                    depth=check.number(f"{key}.depth", check.required(key, spec, "depth"), positive=True),
                    up=check.vector(f"{key}.up", spec.get("up", [0, 1, 0])))
    else:
        check.keys(key, spec, {"kind", "eye", "direction", "fov", "near", "far", "up", "distribution"})
        args = dict(eye=check.vector(f"{key}.eye", check.required(key, spec, "eye")),
                    direction=check.vector(f"{key}.direction", check.required(key, spec, "direction")),
                    fov=check.vector(f"{key}.fov", check.required(key, spec, "fov"), n=2, positive=True),
                    near=check.number(f"{key}.near", check.required(key, spec, "near"), positive=True),
                    far=check.number(f"{key}.far", check.required(key, spec, "far"), positive=True),
                    up=check.vector(f"{key}.up", spec.get("up", [0, 1, 0])),
                    distribution=check.string(f"{key}.distribution", spec.get("distribution", "image"),
                                              list(DISTRIBUTIONS)))
    try:  # the area's own checks (zero direction, fov, near >= far) name the value
        (PlaneArea if kind == "plane" else PointArea)(**args)
    except AreaError as e:
        check.fail(key, str(e))
    return {"kind": kind, **args}


def _check_rays(check, key, spec, seed, base: Path):
    """A case's rays: the area's own, a camera's, random ones in the scene's bounds, or the
    rays of a file (.npy: an (n, 8) array; .parquet: columns ox .. tmax)."""
    kind = check.string(f"{key}.kind", spec.get("kind", "file" if "file" in spec else "area"),
                        ["area", "camera", "random", "file"])
    if kind == "file":
        check.keys(key, spec, {"kind", "file"})
        name = check.string(f"{key}.file", check.required(key, spec, "file"))
        path = (base / name).resolve()
        if path.suffix.lower() not in RAY_FILE_SUFFIXES:
            check.fail(f"{key}.file", f"expected a {' or '.join(RAY_FILE_SUFFIXES)} file, got {name!r}")
        if not path.is_file():
            check.fail(f"{key}.file", f"no such file {name!r} (relative to the experiment file)")
        return {"kind": kind, "file": str(path)}
    if kind == "area":
        check.keys(key, spec, {"kind", "count", "seed", "jitter_deg"})
        return {"kind": kind, "count": check.integer(f"{key}.count", spec.get("count", 100_000), lo=1),
                "seed": check.integer(f"{key}.seed", spec.get("seed", seed)),
                "jitter_deg": check.number(f"{key}.jitter_deg", spec.get("jitter_deg", 0.0), lo=0, hi=90)}
    if kind == "random":
        check.keys(key, spec, {"kind", "count", "seed"})
        return {"kind": kind, "count": check.integer(f"{key}.count", spec.get("count", 100_000), lo=1),
                "seed": check.integer(f"{key}.seed", spec.get("seed", seed))}
    check.keys(key, spec, {"kind", "eye", "target", "fov", "resolution", "up"})
    resolution = spec.get("resolution", [320, 240])
    if not isinstance(resolution, list) or len(resolution) != 2:
        check.fail(f"{key}.resolution", f"expected [width, height], got {resolution!r}")
    return {"kind": kind, "eye": check.vector(f"{key}.eye", check.required(key, spec, "eye")),
            "target": check.vector(f"{key}.target", check.required(key, spec, "target")),
            "fov": check.number(f"{key}.fov", spec.get("fov", 45.0), lo=1e-3, hi=179.9),
            "resolution": [check.integer(f"{key}.resolution[{i}]", v, lo=1) for i, v in enumerate(resolution)],
            "up": check.vector(f"{key}.up", spec.get("up", [0, 1, 0]))}


def _check_bvh_params(check, key, spec, default_heuristic, local: bool):
    check.table(key, spec)
    query_keys = {"query", "visibility_resolution"} if local else set()  # a local tree's: it has an area
    check.keys(key, spec, {"heuristic", "orientation", "quality", *query_keys, *BUILD_PARAMETERS})
    out = dict(spec)
    if local:
        out["query"] = check.string(f"{key}.query", spec.get("query", "all"), list(BUILD_QUERIES))
        out["visibility_resolution"] = check.integer(f"{key}.visibility_resolution",
                                                     spec.get("visibility_resolution", 256), lo=1, hi=2048)
    # Experiments study the cost model of the binary tree (the paper's) unless told otherwise.
    out["width"] = check.integer(f"{key}.width", spec.get("width", 2), lo=2, hi=8)
    # A custom heuristic is a Python function: it is built with build_bvh, not named in a file.
    out["heuristic"] = check.string(f"{key}.heuristic", spec.get("heuristic", default_heuristic),
                                    [h for h in HEURISTICS if h != "custom"])
    out["orientation"] = check.string(f"{key}.orientation", spec.get("orientation", "all"), list(ORIENTATIONS))
    if "quality" in spec:
        out["quality"] = check.string(f"{key}.quality", spec["quality"], list(QUALITIES))
    defaults = _core.BuildParams()  # each parameter's type is the core's
    for name, value in spec.items():
        if name in ("heuristic", "orientation", "width", "quality", *query_keys):
            continue
        kind = type(getattr(defaults, name))
        if kind is bool:
            if not isinstance(value, bool):
                check.fail(f"{key}.{name}", f"expected true or false, got {value!r}")
        elif kind is int:
            check.integer(f"{key}.{name}", value, lo=0)
        else:
            check.number(f"{key}.{name}", value, lo=0)
    try:  # the builder's own checks (ranges, combinations) name the parameter
        params = {k: v for k, v in out.items() if k not in query_keys}
        make_build_params(**params)
        if local:
            check_build_query(out["query"], out["heuristic"], out["visibility_resolution"])
    except (ParameterError, TypeError) as e:
        check.fail(key, str(e))
    return out


def _check_build(check, key, spec):
    check.table(key, spec)
    check.keys(key, spec, {"local", "global", "top_level", "top_level_params", "affinity_deg", "compat", "label"}
               | set(SWITCHES))
    tl = check.table(f"{key}.top_level_params", spec.get("top_level_params", {}))
    check.keys(f"{key}.top_level_params", tl, {"max_depth", "resolution"})
    for name, value in tl.items():
        lo, hi = TOP_LEVEL_RANGES[name]
        check.integer(f"{key}.top_level_params.{name}", value, lo=lo, hi=hi)
    compat = check.string(f"{key}.compat", spec.get("compat", ""), ["", "paper"])
    # compat = "paper" turns every switch on; each can also be set alone (or off) by its name.
    paper = {}
    for name in SWITCHES:
        value = spec.get(name, compat == "paper")
        if not isinstance(value, bool):
            check.fail(f"{key}.{name}", f"expected true or false, got {value!r}")
        paper[name] = value
    local = _check_bvh_params(check, f"{key}.local", spec.get("local", {}), "pah", local=True)
    global_ = _check_bvh_params(check, f"{key}.global", spec.get("global", {}), "sah", local=False)
    for params, heuristic in ((local, True), (global_, False)):
        if paper["paper_splits"]:
            params["paper_splits"] = True
            for rule in ("paper_root_orientation", "paper_fallback_axis", "paper_planes"):
                params[rule] = paper[rule]
        if paper["paper_probability"] and heuristic:
            params["paper_probability"] = True
        if paper["paper_leaf_rule"]:
            params.update(always_split=True, max_triangles_per_leaf=1)
    label = spec.get("label")
    if label is not None:
        label = check.string(f"{key}.label", label)
    return {"local": local, "global": global_, "paper": paper, "label": label,
            "top_level": check.string(f"{key}.top_level", spec.get("top_level", "octree"),
                                      ["list", "octree", "grid", "kdtree"]),
            "top_level_params": tl,
            "affinity_deg": check.number(f"{key}.affinity_deg", spec.get("affinity_deg", 5.0), lo=0, hi=180),
            "compat": "paper" if paper["paper_protocol"] else None}


@dataclass
class ExperimentSpec:
    """A checked experiment document (one sweep point)."""

    name: str
    seed: int
    per_ray: bool
    levels: list[int]
    view_depth: int
    meshes: dict
    generators: dict
    areas: dict
    builds: dict
    cases: list[Case]
    compare: list = field(default_factory=list)  # (build, baseline) pairs for the report; [] = the default


def check_document(doc: dict, source: str, base: Path, sweep_point: dict | None = None) -> ExperimentSpec:
    check = _Checker(source)
    check.keys("", doc, set(SECTIONS))
    exp = check.table("experiment", doc.get("experiment", {}))
    check.keys("experiment", exp, {"name", "seed", "per_ray", "levels", "view_depth", "compare"})
    view_depth = check.integer("experiment.view_depth", exp.get("view_depth", VIEW_DEPTH), lo=0, hi=64)
    seed = check.integer("experiment.seed", exp.get("seed", 0))
    per_ray = exp.get("per_ray", False)
    if not isinstance(per_ray, bool):
        check.fail("experiment.per_ray", f"expected true or false, got {per_ray!r}")
    levels = exp.get("levels", [1, 2, 3, 4, 5])
    if not isinstance(levels, list):
        check.fail("experiment.levels", f"expected a list of depths, got {levels!r}")
    levels = [check.integer(f"experiment.levels[{i}]", v, lo=0, hi=200) for i, v in enumerate(levels)]
    meshes = {n: _check_mesh(check, f"meshes.{n}", s, base)
              for n, s in check.names("meshes", check.table("meshes", doc.get("meshes", {}))).items()}
    generators = {n: _check_generator(check, f"generators.{n}", s)
                  for n, s in check.names("generators", check.table("generators", doc.get("generators", {}))).items()}
    clash = set(meshes) & set(generators)
    if clash:
        check.fail(f"generators.{sorted(clash)[0]}", "a mesh has the same name")
    areas = {n: _check_area(check, f"areas.{n}", s)
             for n, s in check.names("areas", check.table("areas", doc.get("areas", {}))).items()}
    builds = {n: _check_build(check, f"builds.{n}", s)
              for n, s in check.names("builds", check.table("builds", doc.get("builds", {}))).items()}
    raw_cases = doc.get("cases", [])
    if not isinstance(raw_cases, list) or not raw_cases:
        check.fail("cases", "expected at least one [[cases]] table")
    cases = []
    for i, c in enumerate(raw_cases):
        key = f"cases[{i}]"
        check.table(key, c)
        check.keys(key, c, {"name", "label", "scene", "area", "rays", "builds"})
        name = check.name(f"{key}.name", check.required(key, c, "name"))
        scene = check.string(f"{key}.scene", check.required(key, c, "scene"))
        if scene not in meshes and scene not in generators:
            check.fail(f"{key}.scene", f"unknown scene {scene!r} (meshes and generators: "
                                       f"{', '.join(sorted(meshes) + sorted(generators))})")
        area = check.string(f"{key}.area", check.required(key, c, "area"), sorted(areas))
        rays = check.table(f"{key}.rays", c.get("rays", {}))
        rays = _check_rays(check, f"{key}.rays", rays, seed, base)
        build_names = c.get("builds", sorted(builds))
        if not isinstance(build_names, list) or not build_names:
            check.fail(f"{key}.builds", f"expected a non-empty list of build names, got {build_names!r}")
        for j, b in enumerate(build_names):
            check.string(f"{key}.builds[{j}]", b, sorted(builds))
            cases.append(Case(name=name, label=check.string(f"{key}.label", c.get("label", name)), scene=scene,
                              area=area, build=b, rays=rays, sweep=dict(sweep_point or {})))
    compare = exp.get("compare", [])
    if not isinstance(compare, list):
        check.fail("experiment.compare", f"expected a list of [build, baseline] pairs, got {compare!r}")
    for i, pair in enumerate(compare):
        if not isinstance(pair, list) or len(pair) != 2:
            check.fail(f"experiment.compare[{i}]", f"expected [build, baseline], got {pair!r}")
        for j, name in enumerate(pair):
            check.string(f"experiment.compare[{i}][{j}]", name, sorted(builds))
    return ExperimentSpec(name=check.name("experiment.name", exp.get("name", Path(source).stem)), seed=seed,
                          per_ray=per_ray, levels=levels, view_depth=view_depth, meshes=meshes,
                          generators=generators, areas=areas, builds=builds, cases=cases,
                          compare=[tuple(p) for p in compare])


def heuristics_label(build: dict) -> str:
    """The build's `label`, else its local heuristic and orientation ("pah+spfh")."""
    if build.get("label"):
        return build["label"]
    local = build["local"]
    label = f"{local['heuristic']}+{ORIENTATION_NAMES.get(local['orientation'], local['orientation'])}"
    return label + (f"/{local['query']}" if local.get("query", "all") != "all" else "")


def read_document(path: Path) -> dict:
    """An experiment file's TOML, unchecked; errors name the file."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such experiment file")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ExperimentError(f"{path}: not valid TOML: {e}") from e


def read_area(path: str | Path, name: str) -> dict:
    """The checked spec of the area `name` of an experiment file's [areas] (for area_from_spec)."""
    path = Path(path)
    doc = read_document(path)
    check = _Checker(str(path))
    areas = check.table("areas", doc.get("areas", {}))
    if name not in areas:
        check.fail(f"areas.{name}", f"no such area (the file has: {', '.join(sorted(areas)) or 'none'})")
    return _check_area(check, f"areas.{name}", areas[name])
