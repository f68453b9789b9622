"""The report answers its comparison, per sweep point; its Markdown tables are well formed; the
plot functions return figures and leave matplotlib's backend and pyplot alone."""

import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

from bvhlab import report
from bvhlab.experiment import Experiment

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "experiments" / "quickstart.toml"


@pytest.fixture(scope="module")
def quickstart():
    return Experiment.from_toml(QUICKSTART, {"cases.rays.count": 3000}).run(progress=False)


def tables(markdown: str) -> list[list[str]]:
    """The Markdown tables of a document, each as its lines."""
    found, current = [], []
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            found.append(current)
            current = []
    return found


def cells(line: str) -> int:
    return len(re.split(r"(?<!\\)\|", line.strip())) - 2


def assert_well_formed(markdown: str) -> None:
    for table in tables(markdown):
        assert len(table) >= 2 and re.fullmatch(r"\|(---\|)+", table[1]), table[:2]
        width = cells(table[0])
        assert width == table[1].count("---")
        for line in table:
            assert line.startswith("| ") or line is table[1]
            assert line.endswith("|") and cells(line) == width, line


def test_the_report_answers_the_comparison(tmp_path, quickstart):
    written = quickstart.write(tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert_well_formed(text)
    for build, baseline in [("pah_spfh", "sah_spfh"), ("pah_lsph", "sah_lsph")]:
        assert f"## {build} against {baseline}" in text
        assert re.search(rf"closest-hit cost: `{build}` is [0-9.]+% (cheaper|dearer) than `{baseline}` \(geometric "
                         r"mean of the per-case ratios [0-9.]+\); it wins \d of 3 cases", text)
    table = report.ratios(quickstart.results, "pah_spfh", "sah_spfh")
    rows = quickstart.results.set_index(["name", "build"])[report.CLOSEST]
    expected = [rows[(n, "pah_spfh")] / rows[(n, "sah_spfh")] for n in table.name]
    assert table["closest-hit ratio"].to_numpy() == pytest.approx(expected)
    summary = report.group_summary(table)
    overall = summary[summary.kind == "all"].iloc[0]
    assert overall["closest-hit wins"] + overall["closest-hit losses"] + overall["closest-hit ties"] == 3
    assert overall["all-hits geomean"] == pytest.approx(np.exp(np.log(table["all-hits ratio"]).mean()))
    assert {"comparison.png", "h_vs_h_star.png"} <= {p.name for p in written}


def test_markdown_escapes_what_would_break_a_table():
    import pandas as pd

    frame = pd.DataFrame({"a | b": ["x|y", "z"], ("tuple", "col"): [1.5, 2.0]})
    text = report.markdown(frame)
    assert_well_formed(text)
    assert "a \\| b" in text and "x\\|y" in text and "tuple col" in text


def test_plots_return_figures_and_leave_the_backend_alone(tmp_path, quickstart):
    import matplotlib.pyplot as plt

    backend, open_figures = matplotlib.get_backend(), plt.get_fignums()
    results = quickstart.results
    figures = [report.plot_comparison(results), report.plot_predicted_vs_measured(results),
               report.plot_cost_per_configuration(results), report.plot_overlap(results),
               report.plot_break_even(results), report.plot_heat_maps(quickstart.rays, results.name.iloc[0])]
    assert all(isinstance(f, Figure) for f in figures)
    assert matplotlib.get_backend() == backend and plt.get_fignums() == open_figures
    path = tmp_path / "break_even.png"
    assert isinstance(report.plot_break_even(results, path=path), Figure) and path.stat().st_size > 0
    assert [p.name for p in tmp_path.glob("*.png")] == ["break_even.png"]  # nothing written unless asked


def test_sweeps_report_per_point_and_compute_unchanged_builds_once(tmp_path):
    experiment = Experiment.from_toml(QUICKSTART, {"cases.rays.count": 2000})
    single = len(experiment.cases)
    text = QUICKSTART.read_text() + '\n[sweep]\n"builds.pah_spfh.local.bins" = [8, 16, 40]\n'
    (tmp_path / "sweep.toml").write_text(text)
    result = Experiment.from_toml(tmp_path / "sweep.toml", {"cases.rays.count": 2000}).run(progress=False)
    # 3 cases x 4 builds at each of 3 points; only pah_spfh changes between points.
    assert len(result.results) == 3 * single and result.computed == single + 2 * 3
    assert sorted(result.results["sweep_builds.pah_spfh.local.bins"].unique()) == [8, 16, 40]
    unchanged = result.results[result.results.build == "sah_spfh"].groupby("name")[report.CLOSEST].nunique()
    assert (unchanged == 1).all()
    assert set(result.rays["sweep_builds.pah_spfh.local.bins"]) == {8, 16, 40}
    written = result.write(tmp_path / "out")
    text = (tmp_path / "out" / "report.md").read_text()
    assert_well_formed(text)
    for k, bins in enumerate([8, 16, 40]):
        assert f"# Sweep point {k}: builds.pah_spfh.local.bins = {bins}" in text
        assert f"comparison-p{k}.png" in {p.name for p in written}
    assert "(18 measured; sweep points share what they leave unchanged)" in text


def test_chosen_comparisons(tmp_path):
    text = QUICKSTART.read_text().replace("levels = [1, 2, 3, 4]",
                                          'levels = [1, 2]\ncompare = [["pah_spfh", "pah_lsph"]]')
    (tmp_path / "cmp.toml").write_text(text)
    result = Experiment.from_toml(tmp_path / "cmp.toml", {"cases.rays.count": 2000}).run(progress=False)
    result.write(tmp_path / "out", plots=False)
    report_text = (tmp_path / "out" / "report.md").read_text()
    assert "## pah_spfh against pah_lsph" in report_text and "against sah_spfh" not in report_text
