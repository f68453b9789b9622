"""bvhlab: bounding volume hierarchies specialised to known ray distributions.

>>> import bvhlab
>>> mesh = bvhlab.load_mesh(bvhlab.scene_path("suzanne"))
>>> bvh = bvhlab.build_bvh(mesh)
>>> hits = bvh.intersect(bvhlab.rays.camera_for(mesh.bounds, (64, 48)))
"""

from . import rays
from .area import InfluenceArea, PlaneArea, PointArea
from .bvh import DEFAULT_WIDTH, WIDTHS, Bvh, Hits, brute_force_all_hits_stats, brute_force_intersect, build_bvh
from .experiment import Experiment, ExperimentError, ExperimentResult
from .mesh import Mesh, MeshError, load_mesh, scene_path
from .scene import Scene, SceneHits

__all__ = [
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
    "brute_force_all_hits_stats",
    "brute_force_intersect",
    "build_bvh",
    "load_mesh",
    "rays",
    "scene_path",
]
__version__ = "0.1.0"
