"""Experiments: TOML files that declare meshes, areas, rays, builds and test cases, checked
with errors that name the file, the key and the value, and run into one row per case and
build (the paper's columns). docs/experiments.md is the manual."""

from __future__ import annotations

import copy
import itertools
import math
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.markup import escape

from .area import DISTRIBUTIONS, PlaneArea, PointArea
from .bvh import BUILD_PARAMETERS, HEURISTICS, ORIENTATIONS, make_build_params
from .mesh import Mesh, load_mesh, scene_path
from .scene import TOP_LEVEL_RANGES
from .viewdata import VIEW_DEPTH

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


# ---------------------------------------------------------------------------------------------
# Overrides and sweeps


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(doc: dict, path: str, value) -> None:
    """Sets the dotted `path` in `doc`; through an array of tables it sets every element, and
    a `*` part stands for every key of its table (`builds.*.compat`)."""
    parts = path.split(".")

    def walk(node, i):
        if isinstance(node, list):
            for item in node:
                walk(item, i)
            return
        if not isinstance(node, dict):
            raise ExperimentError(f"override {path}: '{'.'.join(parts[:i])}' is not a table")
        if parts[i] == "*":
            for child in node.values():
                if i == len(parts) - 1:
                    raise ExperimentError(f"override {path}: '*' cannot be the last part")
                walk(child, i + 1)
            return
        if i == len(parts) - 1:
            node[parts[i]] = copy.deepcopy(value)
            return
        walk(node.setdefault(parts[i], {}), i + 1)

    walk(doc, 0)


def _overrides(overrides) -> list[tuple[str, object]]:
    if isinstance(overrides, dict):
        return list(overrides.items())
    out = []
    for item in overrides or []:
        if "=" not in item:
            raise ExperimentError(f"override {item!r}: expected KEY=VALUE")
        key, text = item.split("=", 1)
        out.append((key.strip(), _parse_value(text.strip())))
    return out


def expand_sweep(doc: dict, source: str) -> list[tuple[dict, dict]]:
    """The cartesian product of the [sweep] lists: (document, {path: value}) per point."""
    sweep = doc.get("sweep", {})
    check = _Checker(source)
    check.table("sweep", sweep)
    for key, values in sweep.items():
        if not isinstance(values, list) or not values:
            check.fail(f"sweep.{key}", f"expected a non-empty list of values, got {values!r}")
    base = {k: v for k, v in doc.items() if k != "sweep"}
    if not sweep:
        return [(base, {})]
    points = []
    for combo in itertools.product(*sweep.values()):
        point = dict(zip(sweep.keys(), combo, strict=True))
        variant = copy.deepcopy(base)
        for key, value in point.items():
            apply_override(variant, key, value)
        points.append((variant, point))
    return points


# ---------------------------------------------------------------------------------------------
# The parsed experiment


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
    check.keys(key, spec, {"kind", "count", "region", "edge", "seed"} if kind == "random_triangles"
               else {"kind", "region"})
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
            "seed": check.integer(f"{key}.seed", spec.get("seed", 1))}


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
    except ValueError as e:
        check.fail(key, str(e))
    return {"kind": kind, **args}


def _check_rays(check, key, spec, seed):
    """A case's ray caster: the area's own rays, a camera, or random rays in the scene's bounds."""
    kind = check.string(f"{key}.kind", spec.get("kind", "area"), ["area", "camera", "random"])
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


def make_rays(spec: dict, area, mesh: Mesh) -> np.ndarray:
    """The rays of a case's caster."""
    from . import rays as casters

    if spec["kind"] == "area":
        return area.sample_rays(spec["count"], seed=spec["seed"], jitter_deg=spec["jitter_deg"])
    if spec["kind"] == "random":
        return casters.random_in_bounds(mesh.bounds, spec["count"], seed=spec["seed"])
    return casters.perspective(spec["eye"], spec["target"], spec["fov"], tuple(spec["resolution"]), up=spec["up"])


def _check_bvh_params(check, key, spec, default_heuristic):
    check.table(key, spec)
    check.keys(key, spec, {"heuristic", "orientation", *BUILD_PARAMETERS})
    out = dict(spec)
    # Experiments study the cost model of the binary tree (the paper's) unless told otherwise.
    out["width"] = check.integer(f"{key}.width", spec.get("width", 2), lo=2, hi=8)
    out["heuristic"] = check.string(f"{key}.heuristic", spec.get("heuristic", default_heuristic), list(HEURISTICS))
    out["orientation"] = check.string(f"{key}.orientation", spec.get("orientation", "all"), list(ORIENTATIONS))
    for name, value in spec.items():
        if name in ("heuristic", "orientation", "width"):
            continue
        if name == "always_split":
            if not isinstance(value, bool):
                check.fail(f"{key}.{name}", f"expected true or false, got {value!r}")
        elif name in ("bins", "max_triangles_per_leaf", "max_leaf_size", "max_levels", "max_non_fallback_levels",
                      "parallel_threshold", "collapse_leaf_size"):
            check.integer(f"{key}.{name}", value, lo=0)
        else:
            check.number(f"{key}.{name}", value, lo=0)
    try:  # the builder's own checks (ranges, combinations) name the parameter
        make_build_params(**out)
    except (ValueError, TypeError) as e:
        check.fail(key, str(e))
    return out


def _check_build(check, key, spec):
    check.table(key, spec)
    check.keys(key, spec, {"local", "global", "top_level", "top_level_params", "affinity_deg", "compat"})
    tl = check.table(f"{key}.top_level_params", spec.get("top_level_params", {}))
    check.keys(f"{key}.top_level_params", tl, {"max_depth", "resolution"})
    for name, value in tl.items():
        lo, hi = TOP_LEVEL_RANGES[name]
        check.integer(f"{key}.top_level_params.{name}", value, lo=lo, hi=hi)
    compat = check.string(f"{key}.compat", spec.get("compat", ""), ["", "paper"])
    return {"local": _check_bvh_params(check, f"{key}.local", spec.get("local", {}), "pah"),
            "global": _check_bvh_params(check, f"{key}.global", spec.get("global", {}), "sah"),
            "top_level": check.string(f"{key}.top_level", spec.get("top_level", "octree"),
                                      ["list", "octree", "grid", "kdtree"]),
            "top_level_params": tl,
            "affinity_deg": check.number(f"{key}.affinity_deg", spec.get("affinity_deg", 5.0), lo=0, hi=180),
            "compat": compat or None}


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


def check_document(doc: dict, source: str, base: Path, sweep_point: dict | None = None) -> ExperimentSpec:
    check = _Checker(source)
    check.keys("", doc, set(SECTIONS))
    exp = check.table("experiment", doc.get("experiment", {}))
    check.keys("experiment", exp, {"name", "seed", "per_ray", "levels", "view_depth"})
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
        rays = _check_rays(check, f"{key}.rays", rays, seed)
        build_names = c.get("builds", sorted(builds))
        if not isinstance(build_names, list) or not build_names:
            check.fail(f"{key}.builds", f"expected a non-empty list of build names, got {build_names!r}")
        for j, b in enumerate(build_names):
            check.string(f"{key}.builds[{j}]", b, sorted(builds))
            cases.append(Case(name=name, label=check.string(f"{key}.label", c.get("label", name)), scene=scene,
                              area=area, build=b, rays=rays, sweep=dict(sweep_point or {})))
    return ExperimentSpec(name=check.name("experiment.name", exp.get("name", Path(source).stem)), seed=seed,
                          per_ray=per_ray, levels=levels, view_depth=view_depth, meshes=meshes,
                          generators=generators, areas=areas, builds=builds, cases=cases)


# ---------------------------------------------------------------------------------------------
# Scenes and areas from specs


def rotation_matrix(degrees) -> np.ndarray:
    """X, then Y, then Z rotation (degrees)."""
    rx, ry, rz = np.radians(degrees)
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return z @ y @ x


def make_mesh(spec: dict, name: str) -> Mesh:
    if "parts" in spec:
        parts = [generate(p, name) if "kind" in p else make_mesh(p, name) for p in spec["parts"]]
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
        return Mesh(np.concatenate([p.vertices for p in parts]),
                    np.concatenate([p.faces.astype(np.int64) + o for p, o in zip(parts, offsets, strict=True)]),
                    name=name)
    mesh = load_mesh(spec["path"])
    v = mesh.vertices.astype(np.float64) * np.asarray(spec["scale"])
    v = v @ rotation_matrix(spec["rotation"]).T + np.asarray(spec["translation"])
    return Mesh(v, mesh.faces, name=name)


def room(spec: dict, name: str) -> Mesh:
    """The floor and four walls of the box `region` (no ceiling), two triangles each."""
    (x0, y0, z0), (x1, y1, z1) = spec["region"]
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1],
                  [x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]])
    quads = [(0, 1, 2, 3), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    faces = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return Mesh(v, np.array(faces), name=name)


def generate(spec: dict, name: str) -> Mesh:
    return room(spec, name) if spec["kind"] == "room" else random_triangles(spec, name)


def random_triangles(spec: dict, name: str) -> Mesh:
    """The paper's Random100/Random1000 construction: v0 uniform in the region, v1 = v0 + U[-e, e]^3,
    v2 = v1 + U[-e, e]^3 (chained offsets)."""
    rng = np.random.default_rng(spec["seed"])
    n, e = spec["count"], spec["edge"]
    v0 = rng.uniform(spec["region"][0], spec["region"][1], (n, 3))
    v1 = v0 + rng.uniform(-e, e, (n, 3))
    v2 = v1 + rng.uniform(-e, e, (n, 3))
    return Mesh(np.stack([v0, v1, v2], axis=1).reshape(-1, 3), np.arange(3 * n).reshape(n, 3), name=name)


def make_area(spec: dict):
    args = {k: v for k, v in spec.items() if k != "kind"}
    return PlaneArea(**args) if spec["kind"] == "plane" else PointArea(**args)


def heuristics_label(build: dict) -> str:
    local = build["local"]
    return f"{local['heuristic']}+{ORIENTATION_NAMES[local['orientation']]}"


# ---------------------------------------------------------------------------------------------
# Running


@dataclass
class ExperimentResult:
    """`results` (one row per case and build), `rays` (per-ray records, when asked for) and
    `construction` (per-node records of each local BVH), as pandas DataFrames; `views` (what
    the web viewer shows of each row) and `meshes` (each scene's mesh, by name)."""

    name: str
    results: object
    rays: object
    construction: object
    seconds: float = 0.0
    views: list = field(default_factory=list)
    meshes: dict = field(default_factory=dict)

    def write(self, out: str | Path, plots: bool = True, viewer: bool = True, force: bool = False) -> list[Path]:
        """Writes results.csv, construction.parquet, rays.parquet (if any), report.md, the plots,
        (with `viewer`) the web viewer's data in viewer/, and last run.json (see
        `bvhlab.rundir`) into `out`; returns the paths written.

        The run owns `out`: everything is written into a temporary sibling directory, which
        then replaces `out` as a whole, so a run that is stopped half way leaves `out` as it
        was, and no file of an earlier run survives beside the new results. An `out` that
        holds files but no earlier run is refused unless `force`."""
        import shutil
        import tempfile

        from .report import write_report
        from .rundir import check_output_directory, write_run_manifest
        from .viewdata import write_viewer_data

        out = check_output_directory(out, force)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.writing-", dir=out.parent))
        try:
            written = [tmp / "results.csv", tmp / "construction.parquet"]
            self.results.to_csv(written[0], index=False)
            self.construction.to_parquet(written[1], index=False)
            if self.rays is not None:
                written.append(tmp / "rays.parquet")
                self.rays.to_parquet(written[-1], index=False)
            if viewer and self.views:
                written += write_viewer_data(self.name, self.views, self.meshes, tmp)
            written += write_report(self, tmp, plots=plots)
            written.append(write_run_manifest(tmp, written, experiment=self.name, rows=len(self.results)))
            if out.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
                out.rename(old / out.name)
                tmp.rename(out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.rename(out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return [out / p.relative_to(tmp) for p in written]


class Experiment:
    """An experiment file, checked and expanded into cases.

    >>> exp = Experiment.from_toml("experiments/quickstart.toml", {"cases.rays.count": 1000})  # doctest: +SKIP
    >>> result = exp.run()                                                                    # doctest: +SKIP
    >>> result.write("out/quickstart")                                                        # doctest: +SKIP
    """

    def __init__(self, specs: list[ExperimentSpec], source: str):
        self.specs, self.source = specs, source

    @classmethod
    def from_toml(cls, path: str | Path, overrides=None) -> Experiment:
        """Reads and checks `path`; `overrides` maps dotted keys to values (or is a list of
        "key=value" strings, values in TOML syntax), applied before the checks."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such experiment file")
        try:
            doc = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as e:
            raise ExperimentError(f"{path}: not valid TOML: {e}") from e
        for key, value in _overrides(overrides):
            apply_override(doc, key, value)
        points = expand_sweep(doc, str(path))
        return cls([check_document(d, str(path), path.parent, point) for d, point in points], str(path))

    @property
    def cases(self) -> list[tuple[ExperimentSpec, Case]]:
        return [(spec, case) for spec in self.specs for case in spec.cases]

    def run(self, progress: bool = True, threads: int | None = None, dask: str | None = None,
            viewer: bool = True) -> ExperimentResult:
        """Runs every case, in order; with `dask` (a scheduler address, or a distributed.Client)
        the cases run on that cluster and the results are the same. `viewer=False` skips what
        only the web viewer needs (`views` stays empty)."""
        import pandas as pd
        from rich.progress import Progress

        from .bvh import _threads

        _threads(threads)  # checked before anything runs

        start = time.perf_counter()
        jobs = self.cases
        outcomes, meshes = [], None
        with Progress(disable=not progress, transient=True) as bar:
            task = bar.add_task(escape(f"{Path(self.source).name}: {len(jobs)} cases"), total=len(jobs))
            if dask is None:
                meshes = {}
                for spec, case in jobs:
                    outcomes.append(_run_one(spec, case, meshes, threads, viewer))
                    bar.advance(task)
            else:
                from distributed import Client, as_completed

                client = dask if isinstance(dask, Client) else Client(dask)
                futures = {client.submit(_run_one, spec, case, None, threads, viewer, pure=False): i
                           for i, (spec, case) in enumerate(jobs)}
                done = [None] * len(jobs)
                for future in as_completed(futures):
                    done[futures[future]] = future.result()
                    bar.advance(task)
                outcomes = done
        rows, rays, nodes, views = zip(*outcomes, strict=True)
        rays = [r for r in rays if r is not None]
        scene_names, scene_meshes = {}, {}
        for (spec, case), view in zip(jobs, views, strict=True):
            if view is None:
                continue
            key = _mesh_key(spec, case.scene)
            if key not in scene_names:  # one name per distinct mesh (sweeps may vary a scene)
                taken = sum(k[0] == case.scene for k in scene_names)
                scene_names[key] = case.scene if taken == 0 else f"{case.scene}~{taken}"
                scene_meshes[scene_names[key]] = (meshes or {}).get(key) or _scene_mesh(spec, case.scene)
            view["scene"] = scene_names[key]
        return ExperimentResult(self.specs[0].name, pd.DataFrame(list(rows)),
                                pd.concat(rays, ignore_index=True) if rays else None,
                                pd.concat(nodes, ignore_index=True), time.perf_counter() - start,
                                [v for v in views if v is not None], scene_meshes)


def _scene_mesh(spec: ExperimentSpec, name: str) -> Mesh:
    if name in spec.meshes:
        return make_mesh(spec.meshes[name], name)
    return generate(spec.generators[name], name)


def _mesh_key(spec: ExperimentSpec, scene: str) -> tuple[str, str]:
    return scene, repr(spec.meshes.get(scene) or spec.generators.get(scene))


def _run_one(spec: ExperimentSpec, case: Case, meshes: dict | None, threads, viewer: bool = True):
    from .metrics import run_case

    key = _mesh_key(spec, case.scene)
    if meshes is None:
        mesh = _scene_mesh(spec, case.scene)
    else:
        mesh = meshes.get(key) or meshes.setdefault(key, _scene_mesh(spec, case.scene))
    return run_case(spec, case, mesh, threads, viewer)
