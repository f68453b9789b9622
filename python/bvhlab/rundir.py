"""A run's output directory: what `bvhlab run` may write into, and the manifest (run.json,
written last) by which readers tell a complete run from a partial or foreign directory."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ._core import VERSION

RUN_MANIFEST = "run.json"


def write_run_manifest(directory: Path, files: list[Path], experiment: str, rows: int) -> Path:
    """Writes `directory`/run.json (the last file of a run): each file's size and SHA-256."""
    entries = {}
    for f in files:
        data = f.read_bytes()
        entries[f.relative_to(directory).as_posix()] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    path = directory / RUN_MANIFEST
    path.write_text(json.dumps({"format": 1, "status": "complete", "bvhlab": VERSION, "experiment": experiment,
                                "rows": rows, "files": entries}, indent=1))
    return path


def check_output_directory(out: str | Path, force: bool = False) -> Path:
    """`out` as a path a run may write: not a file, and not a directory of other files
    (unless `force`); raises naming the problem. Called before any case runs."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / RUN_MANIFEST).exists() and not force:
        raise FileExistsError(f"{out}: holds files that are not a bvhlab run; give another --out, or --force to "
                              "replace them")
    return out


def check_run_directory(run_dir: str | Path) -> dict:
    """The manifest of a complete run, checked: every file it lists is there with its size.
    Raises naming what is missing or wrong."""
    run_dir = Path(run_dir)
    path = run_dir / RUN_MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"{path}: missing, so {run_dir} is not a complete run (run `bvhlab run FILE --out "
                                f"{run_dir}` again)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON: {e}") from e
    if not isinstance(manifest, dict) or manifest.get("status") != "complete" or not isinstance(
            manifest.get("files"), dict):
        raise ValueError(f"{path}: not the manifest of a complete bvhlab run")
    for name, entry in manifest["files"].items():
        f = run_dir / name
        if not f.is_file() or not isinstance(entry, dict) or f.stat().st_size != entry.get("bytes"):
            raise ValueError(f"{f}: missing or not as the run wrote it (run the experiment again)")
    return manifest
