"""Heuristics prototyped in Python: build_bvh(heuristic="custom", probability=fn) builds the
tree the built-in heuristic with the same P builds, calls fn in batches, and names bad answers."""

import numpy as np
import pytest

import bvhlab


def half_area(lo, hi):
    """SA / 2 of boxes as the builder computes it (float32, in its order)."""
    e = (hi - lo).astype(np.float32)
    area = e[:, 0] * e[:, 1] + e[:, 1] * e[:, 2] + e[:, 2] * e[:, 0]
    return np.where(e[:, 0] >= 0, area, np.float32(0))


@pytest.mark.parametrize("width", bvhlab.WIDTHS)
@pytest.mark.parametrize("orientation", ["all", "longest"])
def test_surface_area_as_a_function_builds_the_sah_tree(suzanne, width, orientation):
    lo, hi = (c.astype(np.float32)[None] for c in suzanne.bounds)
    root = float(half_area(lo, hi)[0])
    batches = []

    def surface_area(lo, hi):
        assert lo.shape == hi.shape and lo.shape[1] == 3 and lo.dtype == np.float32
        batches.append(len(lo))
        return half_area(lo, hi).astype(np.float64) * (1.0 / root)

    sah = bvhlab.build_bvh(suzanne, width=width, orientation=orientation)
    custom = bvhlab.build_bvh(suzanne, "custom", width=width, orientation=orientation, probability=surface_area)
    assert np.array_equal(custom.nodes(), sah.nodes()) and np.array_equal(custom.prim_ids(), sah.prim_ids())
    assert custom.traced_node_count == sah.traced_node_count and custom.heuristic == "custom"
    assert custom.cost(probability=surface_area) == pytest.approx(sah.cost(), rel=1e-12)
    assert max(batches) > 1  # sweeps ask for their candidates at once
    rays = bvhlab.rays.camera_for(suzanne.bounds, (32, 24))
    assert np.array_equal(custom.intersect(rays).t, sah.intersect(rays).t)


def test_an_areas_probability_as_a_function_builds_the_pah_tree(suzanne):
    centre = suzanne.bounds.mean(axis=0)
    area = bvhlab.PointArea(eye=centre + (0.5, 0.3, 4), direction=(-0.1, 0, -1), fov=(50, 40), near=1, far=9)
    pah = bvhlab.build_bvh(suzanne, "pah", area=area, width=2)
    custom = bvhlab.build_bvh(suzanne, "custom", width=2, probability=lambda lo, hi: area.probability(lo, hi))
    assert np.array_equal(custom.nodes(), pah.nodes())
    assert custom.cost(probability=area.probability) == pytest.approx(pah.cost(area=area), rel=1e-12)


def test_bad_probability_functions_are_named(suzanne):
    def refused(fn, match):
        with pytest.raises(bvhlab.ParameterError, match=match):
            bvhlab.build_bvh(suzanne, "custom", probability=fn)

    refused(lambda lo, hi: np.ones(len(lo) + 1), r"probability function raised ParameterError: it returned shape")
    refused(lambda lo, hi: 1 / 0, "probability function raised ZeroDivisionError: division by zero")
    refused(lambda lo, hi: -np.ones(len(lo)), r"it returned -1\.0 for the box \[.*\] \.\. \[.*\] \(expected a finite")
    refused(lambda lo, hi: np.full(len(lo), np.nan), "it returned nan for the box")
    with pytest.raises(bvhlab.ParameterError, match="heuristic 'custom' takes its P from probability=fn"):
        bvhlab.build_bvh(suzanne, "custom")
    with pytest.raises(bvhlab.ParameterError, match="probability= needs heuristic='custom'"):
        bvhlab.build_bvh(suzanne, probability=lambda lo, hi: np.ones(len(lo)))
    with pytest.raises(TypeError, match="probability must be a function"):
        bvhlab.build_bvh(suzanne, "custom", probability=3)


def test_the_documented_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "extending.md").read_text()
    exec(compile(re.findall(r"```python\n(.*?)```", text, re.S)[0], "docs/extending.md", "exec"), {})
    assert float(capsys.readouterr().out) > 0
