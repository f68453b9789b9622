"""A run's results: the tables, and writing them with the report, plots and viewer data."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class ExperimentResult:
    """`results` (one row per case and build), `rays` (per-ray records, when asked for) and
    `construction` (per-node records of each local BVH), as pandas DataFrames; `views` (what
    the web viewer shows of each row) and `meshes` (each scene's mesh, by name)."""

    name: str
    results: object
    rays: object
    construction: object
    seconds: float = 0.0
    views: list = field(default_factory=list)
    meshes: dict = field(default_factory=dict)
    computed: int = 0  # cases measured; a sweep shares what its points leave unchanged
    compare: list = field(default_factory=list)  # (build, baseline) pairs the report compares

    def write(self, out: str | Path, plots: bool = True, viewer: bool = True, force: bool = False) -> list[Path]:
        """Writes results.csv, construction.parquet, rays.parquet (if any), report.md, the plots,
        (with `viewer`) the web viewer's data in viewer/, and last run.json (see
        `bvhlab.rundir`) into `out`; returns the paths written.

        The run owns `out`: everything is written into a temporary sibling directory, which
        then replaces `out` as a whole, so a run that is stopped half way leaves `out` as it
        was, and no file of an earlier run survives beside the new results. An `out` that
        holds files but no earlier run is refused unless `force`."""
        import shutil
        import tempfile

        from ..report import write_report
        from ..rundir import check_output_directory, write_run_manifest
        from ..viewdata import write_viewer_data

        out = check_output_directory(out, force)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.writing-", dir=out.parent))
        try:
            written = [tmp / "results.csv", tmp / "construction.parquet"]
            self.results.to_csv(written[0], index=False)
            self.construction.to_parquet(written[1], index=False)
            if self.rays is not None:
                written.append(tmp / "rays.parquet")
                self.rays.to_parquet(written[-1], index=False)
            if viewer and self.views:
                written += write_viewer_data(self.name, self.views, self.meshes, tmp)
            written += write_report(self, tmp, plots=plots)
            written.append(write_run_manifest(tmp, written, experiment=self.name, rows=len(self.results)))
            if out.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
                out.rename(old / out.name)
                tmp.rename(out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.rename(out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return [out / p.relative_to(tmp) for p in written]
