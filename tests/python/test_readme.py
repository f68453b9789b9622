"""The README's examples are the real thing: the Python one runs here, the C++ one is
examples/quickstart.cpp, which the C++ test suite builds and runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def block(lang: str) -> str:
    text = (ROOT / "README.md").read_text()
    return re.search(rf"```{lang}\n(.*?)```", text, re.S).group(1)


def test_python_example_runs(capsys):
    code = block("python")
    assert len(code.strip().splitlines()) <= 12
    exec(compile(code, "README.md", "exec"), {})
    assert "hit, mean cost" in capsys.readouterr().out


def test_cpp_example_is_the_tested_file():
    assert block("cpp") == (ROOT / "examples" / "quickstart.cpp").read_text()
