"""bvhlab: bounding volume hierarchies specialised to known ray distributions.

>>> import bvhlab
>>> mesh = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
>>> bvh = bvhlab.build_bvh(mesh)
>>> hits = bvh.intersect(bvhlab.rays.camera_for(mesh.bounds, (64, 48)))
"""

from . import _core, isa, rays
from ._core import ISA
from .area import InfluenceArea, PlaneArea, PointArea
from .bvh import (
    DEFAULT_WIDTH,
    WIDTHS,
    Bvh,
    Hits,
    brute_force_all_hits_stats,
    brute_force_intersect,
    build_bvh,
    load_bvh,
    release_build_memory,
)
from .errors import AreaError, MeshError, ParameterError, RayError, SavedFileError
from .experiment import Experiment, ExperimentError, ExperimentResult
from .fit import FittedAreas, fit_areas
from .mesh import Mesh, load_mesh, scene_path
from .scene import Scene, SceneHits, load_scene

__all__ = [
    "ISA",
    "isa",
    "DEFAULT_WIDTH",
    "WIDTHS",
    "Bvh",
    "Experiment",
    "ExperimentError",
    "ExperimentResult",
    "InfluenceArea",
    "PlaneArea",
    "PointArea",
    "Scene",
    "SceneHits",
    "Hits",
    "Mesh",
    "MeshError",
    "AreaError",
    "ParameterError",
    "RayError",
    "SavedFileError",
    "brute_force_all_hits_stats",
    "brute_force_intersect",
    "build_bvh",
    "fit_areas",
    "FittedAreas",
    "load_bvh",
    "load_mesh",
    "load_scene",
    "rays",
    "release_build_memory",
    "scene_path",
]
__version__ = _core.VERSION
