"""An influence area's visibility: how far its rays get before their first hit, over its
window on a raster, and the share of its rays that reach a box before their first hit
(P_reach), which predicts a tree's closest-hit cost as P predicts its all-hits cost
(docs/visibility.md)."""

from __future__ import annotations

import numpy as np

from . import _core
from .boxes import check_boxes
from .errors import MeshError, ParameterError
from .mesh import Mesh
from .threads import check_threads


class Visibility:
    """One ray through the centre of each of resolution x resolution cells of an influence
    area's window (`area.visibility(...)` makes one), traced for its first hit through
    `target`, a Bvh of the mesh or the Mesh itself (for which a default BVH is built):
    `depth` is each ray's first-hit t (its segment's end where it hits nothing) and `weight`
    each cell's share of the area's rays, both (resolution, resolution) with rows along the
    window's y; `rays` the cells' rays, row by row.

    >>> vis = area.visibility(mesh, resolution=256)    # doctest: +SKIP
    >>> vis.reach(box_min, box_max)                    # doctest: +SKIP
    >>> bvh.cost(area=area, query="closest")           # doctest: +SKIP
    """

    def __init__(self, area, target, resolution: int = 256, threads: int | None = None):
        if not isinstance(getattr(area, "_core", None), _core.InfluenceArea):
            raise ParameterError(f"area must be an InfluenceArea, got {type(area).__name__}")
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
            raise ParameterError(f"resolution must be an integer, got {resolution!r}")
        nthreads = check_threads(threads)
        self.area = area
        if isinstance(target, Mesh):
            try:
                self._core = _core.Visibility(area._core, target.vertices, target.faces, int(resolution), nthreads)
            except MeshError as e:
                raise MeshError(f"{target.name}: {e}") from e
        elif isinstance(getattr(target, "_core", None), _core.TriangleBvh):
            self._core = _core.Visibility(area._core, target._core, int(resolution), nthreads)
        else:
            raise ParameterError(f"visibility needs a Bvh or a Mesh, got {type(target).__name__}")

    @property
    def resolution(self) -> int:
        return self._core.resolution

    @property
    def depth(self) -> np.ndarray:
        out = np.empty(self.resolution ** 2, dtype=np.float32)
        self._core.depth(out)
        return out.reshape(self.resolution, self.resolution)

    @property
    def weight(self) -> np.ndarray:
        out = np.empty(self.resolution ** 2, dtype=np.float64)
        self._core.weight(out)
        return out.reshape(self.resolution, self.resolution)

    @property
    def rays(self) -> np.ndarray:
        out = np.empty((self.resolution ** 2, 8), dtype=np.float32)
        self._core.rays(out)
        return out

    def reach(self, box_min, box_max):
        """P_reach of the box (or of each of k boxes): the weight of the cells whose ray enters
        it, as the traversal's box test does, no later than its first hit."""
        lo, hi, single = check_boxes(box_min, box_max)
        out = np.empty(len(lo))
        self._core.reach(lo, hi, out)
        return float(out[0]) if single else out
