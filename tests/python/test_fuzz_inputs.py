"""Fuzzing the Python entry points that read files: whatever the bytes, a loader returns a mesh
or raises MeshError naming the file, and the experiment checker returns an experiment or raises
ExperimentError; nothing else escapes (no KeyError, TypeError, IndexError, crash or hang)."""

import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bvhlab

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def load(tmp_path, name: str, data: bytes):
    path = tmp_path / name
    path.write_bytes(data)
    try:
        mesh = bvhlab.load_mesh(path)
    except bvhlab.MeshError as e:
        assert name in str(e)
        return None
    assert mesh.triangle_count > 0 and mesh.faces.max() < len(mesh.vertices)
    return mesh


@FUZZ
@given(data=st.binary(max_size=400), suffix=st.sampled_from(["obj", "ply", "stl", "off", "obj.gz"]))
def test_loaders_take_any_bytes(tmp_path, data, suffix):
    load(tmp_path, f"fuzz.{suffix}", data)


number = st.one_of(st.integers(-3, 12), st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.sampled_from(["x", "1e40", "-0", "nan"]))
obj_line = st.one_of(
    st.tuples(st.just("v"), number, number, number),
    st.tuples(st.just("f"), st.integers(-6, 9), st.integers(-6, 9), st.integers(-6, 9)),
    st.tuples(st.just("f"), st.text("0123456789/-", min_size=1, max_size=6), st.integers(1, 4), st.integers(1, 4)),
    st.tuples(st.sampled_from(["#", "vn", "vt", "g", "o", "usemtl", "s"]), number, number, number),
)


@FUZZ
@given(lines=st.lists(obj_line, max_size=30))
def test_obj_text_with_any_indices(tmp_path, lines):
    text = "\n".join(" ".join(str(x) for x in line) for line in lines) + "\n"
    mesh = load(tmp_path, "fuzz.obj", text.encode())
    if mesh is not None:  # what loads also builds, or is refused by name (non-finite coordinates)
        try:
            bvhlab.build_bvh(mesh)
        except bvhlab.MeshError as e:
            assert "fuzz.obj" in str(e)


QUICKSTART = tomllib.loads((__import__("pathlib").Path(__file__).resolve().parents[2] / "experiments" /
                            "quickstart.toml").read_text())
value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-5, 10**6), st.floats(allow_nan=True), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=8,
)


def _paths(doc, prefix=()):
    for key, v in doc.items():
        yield prefix + (key,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (key,))


PATHS = sorted(set(_paths(QUICKSTART)))


@FUZZ
@given(changes=st.lists(st.tuples(st.sampled_from(PATHS), value), min_size=1, max_size=4))
def test_the_experiment_checker_takes_any_values(tmp_path, changes):
    import copy

    import tomli_w

    doc = copy.deepcopy(QUICKSTART)
    for path, v in changes:
        table = doc
        for key in path[:-1]:
            table = table.setdefault(key, {}) if isinstance(table, dict) else {}
        if isinstance(table, dict):
            if v is None:
                table.pop(path[-1], None)
            else:
                table[path[-1]] = v
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return  # not representable in TOML (NaN keys and the like)
    path = tmp_path / "fuzz.toml"
    path.write_text(text)
    try:
        bvhlab.Experiment.from_toml(path)
    except bvhlab.ExperimentError as e:
        assert "fuzz.toml" in str(e)


@pytest.mark.parametrize("text", ["[experiment\nname = 1", "cases = 3", "[[cases]]\nname = 'x'", "\x00\xff"])
def test_the_experiment_checker_names_the_file_for_broken_documents(tmp_path, text):
    path = tmp_path / "broken.toml"
    path.write_text(text, errors="surrogateescape")
    with pytest.raises(bvhlab.ExperimentError, match="broken.toml"):
        bvhlab.Experiment.from_toml(path)
