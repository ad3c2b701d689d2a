"""Numbers in exponent form (``1e-3``) in the YAML files and ``--sweep`` values read as numbers.

PyYAML (YAML 1.1) reads them as strings unless they have a dot and a signed exponent, so a
config with ``dt: 1e-3`` failed with "dt: expected a number, got '1e-3'". Each test failed on
the code before the fix."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cgavs.io.config import load_yaml, parse_yaml
from cgavs.io.simulate_config import load_config
from cgavs.io.sweep import Sweep, parse_sweeps

ARM7 = str(Path(__file__).resolve().parents[1] / "configs" / "robots" / "arm7.yaml")


@pytest.mark.parametrize("text, value", [
    ("1e-3", 0.001), ("2E5", 200000.0), ("1.5e3", 1500.0), ("-1e-3", -0.001), (".5e2", 50.0),
    ("+3e0", 3.0),
])
def test_exponent_numbers_are_numbers(text, value):
    assert parse_yaml(f"v: {text}")["v"] == value


@pytest.mark.parametrize("text", ["1e", "e5", "1e-3x", "'1e-3'", "2e3.5"])
def test_other_words_stay_strings(text):
    assert isinstance(parse_yaml(f"v: {text}")["v"], str)


def test_the_global_safe_loader_is_unchanged():
    assert yaml.safe_load("v: 1e-3")["v"] == "1e-3"


def test_a_simulate_config_with_exponent_numbers_loads(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"robot: {ARM7}\nduration: 2e-2\ndt: 1e-3\ncontroller: {{epsilon: 5E1}}\n")
    assert load_yaml(cfg)["dt"] == 0.001
    data = load_config(cfg).data
    assert (data["duration"], data["dt"], data["controller"]["epsilon"]) == (0.02, 0.001, 50.0)


def test_sweep_values_in_exponent_form_are_numbers():
    assert parse_sweeps(["controller.epsilon=1e1,5e1"]) == [
        Sweep("controller.epsilon", (10.0, 50.0), ("1e1", "5e1"))]
