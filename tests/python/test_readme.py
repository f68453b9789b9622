"""The README's examples are the real thing: the Python one runs here, the C++ one is
examples/quickstart.cpp, which the C++ test suite builds and runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def block(lang: str) -> str:
    return blocks(lang)[0]


def test_python_examples_run(capsys):
    first, pah, scene = blocks("python")
    assert len(first.strip().splitlines()) <= 12
    exec(compile(first, "README.md", "exec"), {})
    assert "hit, mean cost" in capsys.readouterr().out
    exec(compile(pah, "README.md", "exec"), {})
    out = capsys.readouterr().out
    estimate, measured = (float(x.rstrip(",")) for x in out.split()[2:5:2])
    assert abs(estimate - measured) < 0.01 * estimate
    exec(compile(scene, "README.md", "exec"), {})
    assert "verdict" in capsys.readouterr().out


def test_cpp_example_is_the_tested_file():
    assert block("cpp") == (ROOT / "examples" / "quickstart.cpp").read_text()
