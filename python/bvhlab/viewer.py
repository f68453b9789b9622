"""`bvhlab view`: a local web server for a run directory's viewer data (`<run>/viewer/`, written
by `bvhlab run`) and the viewer's page (three.js, built from viewer/ in the source tree and
installed with the package). Nothing is fetched from anywhere else."""

from __future__ import annotations

import json
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from importlib.resources import files
from pathlib import Path
from urllib.parse import unquote


class ViewerError(ValueError):
    """A run directory or page the viewer cannot serve: the message says what is missing."""


def page_dir() -> Path:
    """The built page: installed in the package, or viewer/dist in a source checkout."""
    for candidate in (Path(str(files("bvhlab"))) / "viewer", Path(__file__).resolve().parents[2] / "viewer" / "dist"):
        if (candidate / "index.html").exists():
            return candidate
    raise ViewerError("the viewer's page is not built: run `make viewer` (npm ci and vite build in viewer/), "
                      "then reinstall the package")


def load_manifest(run_dir: Path) -> dict:
    """The run's viewer manifest, checked."""
    from .rundir import check_run_directory

    path = Path(run_dir) / "viewer" / "manifest.json"
    if not Path(run_dir).is_dir():
        raise ViewerError(f"{run_dir}: no such run directory")
    try:
        check_run_directory(run_dir)
    except (OSError, ValueError) as e:
        raise ViewerError(str(e)) from e
    if not path.exists():
        raise ViewerError(f"{path}: missing (write it with `bvhlab run FILE --out {run_dir}`)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ViewerError(f"{path}: not valid JSON: {e}") from e
    cases = manifest.get("cases") if isinstance(manifest, dict) else None
    if not isinstance(manifest, dict) or manifest.get("format") != 1 or not isinstance(cases, list) or not cases or \
            not all(isinstance(c, dict) and isinstance(c.get("id"), str) and isinstance(c.get("name"), str)
                    for c in cases):
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ViewerError(f"{path}: not a bvhlab viewer manifest (format {found!r})")
    return manifest


def case_query(manifest: dict, case: str | None) -> str:
    """The page's query for `case`: a case id ("name/build") or a case name (its first build)."""
    if case is None:
        return ""
    ids = [c["id"] for c in manifest["cases"]]
    names = {c["name"] for c in manifest["cases"]}
    if case not in ids and case not in names:
        raise ViewerError(f"no case {case!r} in this run (cases: {', '.join(sorted(names))})")
    from urllib.parse import quote

    return f"?case={quote(case)}"


class _Handler(SimpleHTTPRequestHandler):
    """The page at /, the run's viewer data under /data/; no directory listings, and a
    connection idle for `timeout` seconds is closed."""

    timeout = 30

    def __init__(self, *args, page: Path, data: Path, **kwargs):
        self.data = data
        super().__init__(*args, directory=str(page), **kwargs)

    def translate_path(self, path: str) -> str:
        clean = path.split("?", 1)[0].split("#", 1)[0]
        if clean.startswith("/data/"):
            target = (self.data / unquote(clean.removeprefix("/data/"))).resolve()
            return str(target) if target.is_relative_to(self.data) else str(self.data / "missing")
        return super().translate_path(path)

    def end_headers(self):
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def list_directory(self, path):
        self.send_error(404, "no directory listings")
        return None

    def log_message(self, format, *args):  # quiet: the CLI prints the address
        pass


def make_server(run_dir: Path, port: int = 8000, host: str = "127.0.0.1") -> ThreadingHTTPServer:
    """A server for `run_dir` on host:port (port 0: any free port); call serve_forever()."""
    load_manifest(run_dir)
    handler = partial(_Handler, page=page_dir(), data=(Path(run_dir) / "viewer").resolve())
    try:
        return ThreadingHTTPServer((host, port), handler)
    except OSError as e:
        raise ViewerError(f"cannot listen on {host}:{port}: {e.strerror or e}") from e
