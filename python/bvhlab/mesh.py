"""Triangle meshes: the `Mesh` value and `load_mesh` for files on disk."""

from __future__ import annotations

import gzip
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MeshError

SUFFIXES = ("obj", "ply", "stl", "glb", "gltf", "off")


@dataclass(frozen=True, eq=False)
class Mesh:
    """Triangles as arrays: `vertices` (n, 3) float32 and `faces` (m, 3) uint32.

    Face i is triangle i in every hit (`prim`). Arrays of other numeric types are converted
    when that loses nothing but precision (float64 vertices, non-negative integer faces).

    >>> m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> m.triangle_count
    1
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = field(default="mesh", compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise MeshError(f"{self.name}: vertices must have shape (n, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"{self.name}: faces must have shape (m, 3), got {f.shape}")
        if not np.issubdtype(v.dtype, np.number) or np.issubdtype(v.dtype, np.complexfloating):
            raise MeshError(f"{self.name}: vertices must be real numbers, got dtype {v.dtype}")
        if f.size and not np.issubdtype(f.dtype, np.integer):
            raise MeshError(f"{self.name}: faces must be integers, got dtype {f.dtype}")
        if f.size and f.min() < 0:
            i = int(np.argwhere(f < 0)[0][0])
            raise MeshError(f"{self.name}: face {i} has a negative vertex index {f[i].tolist()}")
        if f.size and f.max() > np.iinfo(np.uint32).max:
            raise MeshError(f"{self.name}: vertex index {f.max()} does not fit in uint32")
        object.__setattr__(self, "vertices", np.ascontiguousarray(v, dtype=np.float32))
        object.__setattr__(self, "faces", np.ascontiguousarray(f, dtype=np.uint32))

    def __eq__(self, other) -> bool:
        """The same vertices and faces (the name is not compared)."""
        return isinstance(other, Mesh) and np.array_equal(self.vertices, other.vertices) and \
            np.array_equal(self.faces, other.faces)

    __hash__ = None

    @property
    def triangle_count(self) -> int:
        return int(self.faces.shape[0])

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) array: the lowest and highest corner of the vertices that faces use."""
        used = self.vertices[self.faces.reshape(-1)] if self.faces.size else self.vertices
        return np.stack([used.min(axis=0), used.max(axis=0)])


def _file_type(path: Path) -> tuple[str, bool]:
    suffixes = [s.lstrip(".").lower() for s in path.suffixes]
    compressed = bool(suffixes) and suffixes[-1] == "gz"
    if compressed:
        suffixes = suffixes[:-1]
    kind = suffixes[-1] if suffixes else ""
    if kind not in SUFFIXES:
        known = ", ".join(f".{s}" for s in SUFFIXES)
        raise MeshError(f"{path}: unknown mesh format '.{kind}' (known: {known}, each optionally .gz)")
    return kind, compressed


def load_mesh(path: str | Path) -> Mesh:
    """Reads OBJ, PLY, STL, OFF, glTF or GLB (also gzip-compressed, `.obj.gz`) through trimesh.

    Polygons are fan-triangulated and a scene's parts are joined with their transforms applied.

    >>> mesh = load_mesh(scene_path("suzanne"))  # doctest: +SKIP
    """
    import trimesh

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such mesh file")
    if not path.is_file():
        raise MeshError(f"{path}: not a file")
    kind, compressed = _file_type(path)
    try:
        raw = path.read_bytes()
        if compressed:
            raw = gzip.decompress(raw)
    except (OSError, EOFError) as e:
        raise MeshError(f"{path}: cannot read: {e}") from e
    source = io.BytesIO(raw)
    if kind in ("obj", "off"):
        # Text: decoded here (bytes that are not UTF-8, in a comment say, become U+FFFD), so
        # that no guess at the encoding is needed; OBJ face indices are checked by line.
        text = raw.decode("utf-8", errors="replace")
        if kind == "obj" and _OBJ_ZERO_INDEX.search(text):
            _check_obj_faces(text, path)  # names the line
        source = io.StringIO(text)
    try:
        loaded = trimesh.load(source, file_type=kind, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for malformed files
        if kind == "obj":
            _check_obj_faces(text, path)  # a face index that refers to no vertex, by line
        raise MeshError(f"{path}: not a readable {kind.upper()} file: {e}") from e
    faces = getattr(loaded, "faces", None)
    if faces is None or len(faces) == 0:
        raise MeshError(f"{path}: the file holds no triangles")
    vertices, faces = np.asarray(loaded.vertices), np.asarray(faces)
    if faces.min() < 0 or faces.max() >= len(vertices):
        i = int(np.argwhere((faces < 0) | (faces >= len(vertices)))[0][0])
        raise MeshError(f"{path}: face {i} has vertex indices {faces[i].tolist()}, out of range for "
                        f"{len(vertices)} vertices")
    return Mesh(vertices, faces, name=path.name)


# A face line with an index 0 (alone or before a '/'): one search over the whole text.
_OBJ_ZERO_INDEX = re.compile(r"^f[^\n]*?[ \t][-+]?0+(?=[/ \t\r\n]|$)", re.M)


def _check_obj_faces(text: str, path: Path) -> None:
    """Raises naming the line of the first face index that is 0 (OBJ counts from 1) or refers
    to a vertex not defined (yet: negative indices count back from the last one defined)."""
    vertices = 0
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith("v "):
            vertices += 1
        elif line.startswith("f "):
            for token in line.split()[1:]:
                try:
                    index = int(token.split("/", 1)[0])
                except ValueError:
                    raise MeshError(f"{path}: line {number}: face index {token!r} is not an integer") from None
                if index == 0:
                    raise MeshError(f"{path}: line {number}: face index 0 (OBJ indices start at 1)")
                if index > vertices or index < -vertices:
                    raise MeshError(f"{path}: line {number}: face index {index} refers to no vertex "
                                    f"({vertices} defined so far)")


def scene_path(name: str) -> Path:
    """Path of a bundled scene: 'suzanne', 'bunny', 'sponza', or 'upstream/<File>'."""
    from importlib.resources import files

    aliases = {
        "suzanne": "suzanne.obj",
        "bunny": "stanford-bunny.obj.gz",
        "sponza": "crytek_sponza.obj.gz",
    }
    root = Path(str(files("bvhlab") / "scenes"))
    candidate = root / aliases.get(name, name)
    if not candidate.exists() and (root / f"{name}.obj").exists():
        candidate = root / f"{name}.obj"
    if not candidate.exists():
        available = sorted(aliases) + sorted(f"upstream/{p.stem}" for p in (root / "upstream").glob("*.obj"))
        raise FileNotFoundError(f"no bundled scene '{name}' (available: {', '.join(available)})")
    return candidate
