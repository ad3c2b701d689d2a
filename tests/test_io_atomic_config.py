"""Atomic writes keep old files on failure; config validation gives one-line errors."""

from __future__ import annotations

import pytest

from cgavs.errors import ConfigError, InputError
from cgavs.io.atomic import atomic_dir, atomic_open, atomic_write_text
from cgavs.io.config import Field, load_yaml, validate


def test_atomic_open_keeps_old_file_on_error(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old contents\n")
    with pytest.raises(RuntimeError), atomic_open(path) as fh:
        fh.write("half a new file")
        raise RuntimeError("crash")
    assert path.read_text() == "old contents\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temp file left


def test_atomic_write_replaces(tmp_path):
    path = tmp_path / "out.txt"
    atomic_write_text(path, "a\n")
    atomic_write_text(path, "b\n")
    assert path.read_text() == "b\n"


def test_atomic_write_into_missing_folder_is_input_error(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        atomic_write_text(tmp_path / "nope" / "x.txt", "x")


def test_atomic_dir_replaces_only_when_complete(tmp_path):
    out = tmp_path / "run"
    with atomic_dir(out) as d:
        (d / "a.txt").write_text("1")
    assert (out / "a.txt").read_text() == "1"
    with pytest.raises(ValueError), atomic_dir(out) as d:
        (d / "b.txt").write_text("2")
        raise ValueError("fail")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    with atomic_dir(out) as d:
        (d / "c.txt").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == ["c.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


SCHEMA = {
    "threshold": Field(float, 0.5),
    "count": Field(int, 3),
    "name": Field(str, required=True),
    "section": {"flag": Field(bool, False), "values": Field(list, None,
                                                            check=lambda v: None if len(v) == 3
                                                            else "expected 3 values")},
}


def test_validate_fills_defaults_and_coerces_int_to_float():
    out = validate({"name": "x", "threshold": 1}, SCHEMA, "c.yaml")
    assert out == {"threshold": 1.0, "count": 3, "name": "x",
                   "section": {"flag": False, "values": None}}
    assert isinstance(out["threshold"], float)


@pytest.mark.parametrize("data, fragment", [
    ({"name": "x", "thresold": 1}, "c.yaml: thresold: unknown key"),
    ({"name": "x", "count": 1.5}, "c.yaml: count: expected an integer"),
    ({"name": "x", "count": True}, "c.yaml: count: expected an integer"),
    ({}, "c.yaml: name: missing required key"),
    ({"name": "x", "section": {"flag": "yes"}}, "c.yaml: section.flag: expected true/false"),
    ({"name": "x", "section": {"values": [1]}}, "c.yaml: section.values: expected 3 values"),
    ({"name": "x", "section": [1, 2]}, "c.yaml: section: expected a mapping"),
])
def test_validate_errors(data, fragment):
    with pytest.raises(ConfigError) as info:
        validate(data, SCHEMA, "c.yaml")
    assert str(info.value).startswith(fragment)
    assert "\n" not in str(info.value)


def test_load_yaml_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(InputError, match=r"bad.yaml: invalid YAML at line"):
        load_yaml(bad)
    with pytest.raises(InputError, match="is a folder"):
        load_yaml(tmp_path)


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")])
def test_validate_refuses_non_finite_numbers(value):
    schema = {"s": {"step": Field(float, 1.0, lambda v: None if v > 0 else "must be > 0")}}
    with pytest.raises(ConfigError, match=r"s\.step: expected a finite number"):
        validate({"s": {"step": value}}, schema, "c.yaml")


@pytest.mark.parametrize("key", ["symmetry.r_step", "tracking.theta_window_deg", "edges.subpixel_sigma"])
def test_estimate_config_refuses_infinity(tmp_path, key):
    from cgavs.io.estimate_config import load_estimate_config

    section, name = key.split(".")
    cfg = tmp_path / "estimate.yaml"
    cfg.write_text(f"{section}:\n  {name}: .inf\n")
    with pytest.raises(ConfigError, match=f"{key}: expected a finite number") as info:
        load_estimate_config(cfg)
    assert str(cfg) in str(info.value) and "\n" not in str(info.value)


def test_load_yaml_reads_what_the_pure_python_safe_loader_reads(tmp_path):
    """load_yaml parses with libyaml when PyYAML has it: every YAML the project ships, and a few
    awkward scalars, must come out as PyYAML's pure-Python SafeLoader reads them with the same
    resolvers (the oracle; ``1e-3`` is a number in both), and a duplicate key is an error."""
    from pathlib import Path

    import yaml

    from cgavs.io import config

    class Pure(yaml.SafeLoader):
        yaml_implicit_resolvers = config._UniqueKeyLoader.yaml_implicit_resolvers

    root = Path(__file__).resolve().parents[1]
    files = sorted(root.glob("configs/**/*.yaml")) + sorted(root.glob("sample_data/**/*.yaml"))
    odd = tmp_path / "odd.yaml"
    odd.write_text("a: 1e3\nb: .inf\nc: -.nan\nd: 0x1F\ne: 1_000\nf: ~\ng: [yes, no, on, off]\n"
                   "h: 2026-12-13\ni: !!str 12\nj: 'x: y'\nk: {p: [1, {q: 2}]}\nl: -2E-5\n",
                   encoding="utf-8")
    assert len(files) >= 5
    for path in [*files, odd]:
        ours = load_yaml(path)
        theirs = yaml.load(path.read_text(encoding="utf-8"), Loader=Pure)  # noqa: S506
        assert repr(ours) == repr(theirs), path
    assert load_yaml(odd)["a"] == 1000.0
    dup = tmp_path / "dup.yaml"
    dup.write_text("a: 1\nb: 2\na: 3\n", encoding="utf-8")
    with pytest.raises(InputError, match="duplicate key 'a'"):
        load_yaml(dup)
