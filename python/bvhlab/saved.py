"""The file behind `Bvh.save` / `load_bvh` and `Scene.save` / `load_scene` (and pickling): one
file each, read back into an object that answers every query as the saved one did, without
building again.

A file is the core's checksummed container (include/bvhlab/archive.h, kind "python"): a JSON
header (what the Python object knows: the mesh's name, the build's heuristic and parameters,
the areas) and binary parts (the mesh's arrays, the builds' per-node records, and the core's
own saved tree or scene, which it checks again when it reads it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import _core
from .errors import SavedFileError
from .mesh import Mesh

FORMAT_VERSION = 1  # of the header; the container and the core's parts carry their own
RECORD_COLUMNS = len(_core.RECORD_COLUMNS)  # a per-node record as _core.Construction.copy writes it


def record_array(record: _core.Construction | None) -> np.ndarray:
    rows = np.zeros((record.size if record is not None else 0, RECORD_COLUMNS))
    if record is not None:
        record.copy(rows)
    return rows


def restore_record(rows: np.ndarray) -> _core.Construction:
    record = _core.Construction()
    record.restore(np.ascontiguousarray(rows))
    return record


def encode(kind: str, header: dict, mesh: Mesh, records: list, core: bytes) -> bytes:
    """A file of `kind` ("bvh" or "scene"): header, mesh, per-node records, the core's part."""
    head = dict(kind=kind, header_version=FORMAT_VERSION, bvhlab=_core.VERSION,
                mesh=dict(name=mesh.name, vertices=len(mesh.vertices), faces=len(mesh.faces)),
                records=[len(r) for r in records], **header)
    parts = [mesh.vertices.tobytes(), mesh.faces.tobytes(), *(r.tobytes() for r in records), core]
    return _core.write_file(json.dumps(head), parts)


def decode(data: bytes, kind: str, source: str) -> tuple[dict, Mesh, list[np.ndarray], np.ndarray]:
    """The header, mesh, records and core part (bytes, as uint8) of a file that must hold `kind`."""
    data = bytes(data)
    text, spans = _core.read_file(data, source)
    view = memoryview(data)
    parts = [view[offset:offset + size] for offset, size in spans]
    try:
        head = json.loads(text)
        held = head["kind"]
        version = int(head["header_version"])
        sizes = head["mesh"]["vertices"], head["mesh"]["faces"]
        records = [int(n) for n in head["records"]]
    except (ValueError, KeyError, TypeError) as e:
        raise SavedFileError(f"{source}: corrupt file: its header cannot be read ({e})") from None
    if held != kind:
        loader = {"bvh": "bvhlab.load_bvh", "scene": "bvhlab.load_scene"}.get(held, "nothing in bvhlab")
        raise SavedFileError(f"{source}: it holds a saved {held}, not a {kind} (read it with {loader})")
    if version > FORMAT_VERSION:
        raise SavedFileError(f"{source}: header version {version} was written by a newer bvhlab "
                             f"({head.get('bvhlab', '?')}); this one ({_core.VERSION}) reads up to {FORMAT_VERSION}")
    expected = [12 * sizes[0], 12 * sizes[1], *(8 * RECORD_COLUMNS * n for n in records)]
    if len(parts) != len(expected) + 1 or [len(p) for p in parts[:-1]] != expected:
        raise SavedFileError(f"{source}: corrupt file: its parts do not match its header")
    # The arrays are read where they lie in the file (parts are 8-byte aligned); the mesh is
    # copied, so that it does not keep the whole file alive.
    mesh = Mesh(np.frombuffer(parts[0], dtype=np.float32).reshape(-1, 3).copy(),
                np.frombuffer(parts[1], dtype=np.uint32).reshape(-1, 3).copy(), name=head["mesh"]["name"])
    rows = [np.frombuffer(p, dtype=np.float64).reshape(-1, RECORD_COLUMNS) for p in parts[2:-1]]
    return head, mesh, rows, np.frombuffer(parts[-1], dtype=np.uint8)


def write(path: str | Path, data: bytes) -> Path:
    """Writes `data` to `path` whole or not at all (a temporary file renamed over it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(data)
    partial.replace(path)
    return path


def read(path: str | Path) -> bytes:
    path = Path(path)
    if path.is_dir():
        raise SavedFileError(f"{path}: is a directory, not a saved file")
    return path.read_bytes()

