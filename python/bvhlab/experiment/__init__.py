"""Experiments: TOML files that declare meshes, areas, rays, builds and test cases, checked
with errors that name the file, the key and the value, and run into one row per case and
build (the paper's columns). docs/experiments.md is the manual.

The steps, a module each: `overrides` (--set and [sweep], applied to the document), `spec`
(checking it into cases), `factories` (meshes, generated scenes, rays), `runner` (the cases,
serially or on Dask), `metrics` (one case under one build, measured) and `results` (writing).
"""

from .overrides import apply_override, expand_sweep, parse_overrides
from .results import ExperimentResult
from .runner import Experiment
from .spec import Case, ExperimentError, ExperimentSpec, check_document, read_area

__all__ = ["Case", "Experiment", "ExperimentError", "ExperimentResult", "ExperimentSpec", "apply_override",
           "check_document", "expand_sweep", "parse_overrides", "read_area"]
