"""Running an experiment: its cases, serially or on a Dask cluster, into one result."""

from __future__ import annotations

import time
from pathlib import Path

from rich.markup import escape

from ..mesh import Mesh
from .factories import generate, make_mesh
from .metrics import run_case, with_sweep
from .overrides import apply_override, expand_sweep, parse_overrides
from .results import ExperimentResult
from .spec import Case, ExperimentSpec, check_document, read_document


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
        doc = read_document(path)
        for key, value in parse_overrides(overrides):
            apply_override(doc, key, value)
        points = expand_sweep(doc, str(path))
        return cls([check_document(d, str(path), path.parent, point) for d, point in points], str(path))

    def restricted(self, scenes) -> Experiment:
        """The experiment with only the cases of these scenes (names of its meshes or generators)."""
        from dataclasses import replace

        keep = set(scenes)
        return Experiment([replace(s, cases=[c for c in s.cases if c.scene in keep]) for s in self.specs], self.source)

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

        from ..bvh import _threads

        _threads(threads)  # checked before anything runs

        start = time.perf_counter()
        jobs = self.cases
        # A sweep point that leaves a case's inputs as they were (a build the sweep does not
        # touch) shares that case's outcome: each distinct job is computed once.
        keys = [_inputs(spec, case) for spec, case in jobs]
        first = {}
        for i, key in enumerate(keys):
            first.setdefault(key, i)
        unique = sorted(first.values())
        computed, meshes = {}, None
        with Progress(disable=not progress, transient=True) as bar:
            task = bar.add_task(escape(f"{Path(self.source).name}: {len(unique)} cases"), total=len(unique))
            if dask is None:
                meshes = {}
                for i in unique:
                    computed[i] = _run_one(*jobs[i], meshes, threads, viewer)
                    bar.advance(task)
            else:
                from distributed import Client, as_completed

                client = dask if isinstance(dask, Client) else Client(dask)
                futures = {client.submit(_run_one, *jobs[i], None, threads, viewer, pure=False): i for i in unique}
                for future in as_completed(futures):
                    computed[futures[future]] = future.result()
                    bar.advance(task)
        outcomes = [computed[i] if first[key] == i else with_sweep(computed[first[key]], case.sweep)
                    for i, (key, (_, case)) in enumerate(zip(keys, jobs, strict=True))]
        rows, rays, nodes, views = zip(*outcomes, strict=True)
        rays = [r for r in rays if r is not None]
        scene_names, scene_meshes = {}, {}
        for (spec, case), view in zip(jobs, views, strict=True):
            if view is None:
                continue
            paper = _paper_scene(spec, case)
            key = _mesh_key(spec, case.scene, paper)
            if key not in scene_names:  # one name per distinct mesh (sweeps may vary a scene)
                taken = sum(k[0] == case.scene for k in scene_names)
                scene_names[key] = case.scene if taken == 0 else f"{case.scene}~{taken}"
                scene_meshes[scene_names[key]] = (meshes or {}).get(key) or _scene_mesh(spec, case.scene, paper)
            view["scene"] = scene_names[key]
        return ExperimentResult(self.specs[0].name, pd.DataFrame(list(rows)),
                                pd.concat(rays, ignore_index=True) if rays else None,
                                pd.concat(nodes, ignore_index=True), time.perf_counter() - start,
                                [v for v in views if v is not None], scene_meshes, computed=len(unique),
                                compare=self.specs[0].compare)


def _scene_mesh(spec: ExperimentSpec, name: str, paper: bool = False) -> Mesh:
    if name in spec.meshes:
        return make_mesh(spec.meshes[name], name)
    return generate(spec.generators[name], name, paper)


def _paper_scene(spec: ExperimentSpec, case: Case) -> bool:
    """Whether the case's scene is the original's random soup (its build's paper_random_scenes)."""
    return spec.builds[case.build]["paper"]["paper_random_scenes"] and case.scene in spec.generators


def _inputs(spec: ExperimentSpec, case: Case) -> str:
    """Everything a case's outcome depends on, but the sweep point's label."""
    return repr((_mesh_key(spec, case.scene, _paper_scene(spec, case)), spec.areas[case.area], case.rays,
                 spec.builds[case.build], case.name, case.label, case.area, case.build, spec.per_ray, spec.levels,
                 spec.view_depth))


def _mesh_key(spec: ExperimentSpec, scene: str, paper: bool = False) -> tuple[str, str]:
    return scene, repr((spec.meshes.get(scene) or spec.generators.get(scene), paper))


def _run_one(spec: ExperimentSpec, case: Case, meshes: dict | None, threads, viewer: bool = True):
    paper = _paper_scene(spec, case)
    key = _mesh_key(spec, case.scene, paper)
    if meshes is None:
        mesh = _scene_mesh(spec, case.scene, paper)
    else:
        mesh = meshes.get(key) or meshes.setdefault(key, _scene_mesh(spec, case.scene, paper))
    return run_case(spec, case, mesh, threads, viewer)
