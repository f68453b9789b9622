"""What bvhlab raises for bad input: one class per kind, each a ValueError, each message naming
the file, the element, the field and the value. The core raises the same classes
(include/bvhlab/errors.h), so callers tell errors apart by type, never by message text."""

from __future__ import annotations

from . import _core

MeshError = _core.MeshError
MeshError.__doc__ = "A mesh that cannot be read or used: the file and the problem named."
RayError = _core.RayError
RayError.__doc__ = "A ray batch that cannot be traced: the ray, the field and the value named."
ParameterError = _core.ParameterError
ParameterError.__doc__ = "A build, scene or top-level parameter that is unknown or out of range."
AreaError = _core.AreaError
AreaError.__doc__ = "An influence area that cannot be made, or that does not fit its scene."
SavedFileError = _core.SavedFileError
SavedFileError.__doc__ = (
    "A saved BVH or scene that is not one, is corrupt, holds the other kind, or was written in a "
    "format version this bvhlab does not read."
)

for _error in (MeshError, RayError, ParameterError, AreaError, SavedFileError):
    _error.__module__ = "bvhlab"

__all__ = ["AreaError", "MeshError", "ParameterError", "RayError", "SavedFileError"]
