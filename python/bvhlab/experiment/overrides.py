"""Overrides (`--set key=value`, `builds.*.compat`) and sweeps ([sweep]: the cartesian
product of lists of values), applied to a document before it is checked."""

from __future__ import annotations

import copy
import itertools
import tomllib

from .spec import ExperimentError, _Checker


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(doc: dict, path: str, value) -> None:
    """Sets the dotted `path` in `doc`; through an array of tables it sets every element, and
    a `*` part stands for every key of its table (`builds.*.compat`)."""
    parts = path.split(".")

    def walk(node, i):
        if isinstance(node, list):
            for item in node:
                walk(item, i)
            return
        if not isinstance(node, dict):
            raise ExperimentError(f"override {path}: '{'.'.join(parts[:i])}' is not a table")
        if parts[i] == "*":
            for child in node.values():
                if i == len(parts) - 1:
                    raise ExperimentError(f"override {path}: '*' cannot be the last part")
                walk(child, i + 1)
            return
        if i == len(parts) - 1:
            node[parts[i]] = copy.deepcopy(value)
            return
        walk(node.setdefault(parts[i], {}), i + 1)

    walk(doc, 0)


def parse_overrides(overrides) -> list[tuple[str, object]]:
    """(key, value) pairs from a dict, or from "key=value" strings (values in TOML syntax)."""
    if isinstance(overrides, dict):
        return list(overrides.items())
    out = []
    for item in overrides or []:
        if "=" not in item:
            raise ExperimentError(f"override {item!r}: expected KEY=VALUE")
        key, text = item.split("=", 1)
        out.append((key.strip(), _parse_value(text.strip())))
    return out


def expand_sweep(doc: dict, source: str) -> list[tuple[dict, dict]]:
    """The cartesian product of the [sweep] lists: (document, {path: value}) per point."""
    sweep = doc.get("sweep", {})
    check = _Checker(source)
    check.table("sweep", sweep)
    for key, values in sweep.items():
        if not isinstance(values, list) or not values:
            check.fail(f"sweep.{key}", f"expected a non-empty list of values, got {values!r}")
    base = {k: v for k, v in doc.items() if k != "sweep"}
    if not sweep:
        return [(base, {})]
    points = []
    for combo in itertools.product(*sweep.values()):
        point = dict(zip(sweep.keys(), combo, strict=True))
        variant = copy.deepcopy(base)
        for key, value in point.items():
            apply_override(variant, key, value)
        points.append((variant, point))
    return points
