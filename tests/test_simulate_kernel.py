"""The scalar fast path's kinematics kernel is checked, and a bad kernel is never silent."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

import cgavs.robot.kernel as kernel_mod
from cgavs.pipelines.simulate import run_simulate

ROOT = Path(__file__).resolve().parent.parent
ARM7 = str(ROOT / "configs" / "robots" / "arm7.yaml")


def _cfg(tmp_path: Path) -> Path:
    cfg = {"robot": ARM7, "initial_q": [1.0, -1.3, 1.0, 1.7, 0.8, 0.6, 0.0], "duration": 0.02,
           "dt": 0.002, "output": {"plots": False}, "reachability": {"check": False}}
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return p


def test_scalar_path_is_used(tmp_path):
    run_simulate(_cfg(tmp_path), tmp_path / "out")
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["loop_path"] == "scalar"


@pytest.mark.parametrize("where", [0, 6 + 3])   # a wrong p_x, a wrong Jacobian entry
def test_wrong_scalar_kernel_raises(tmp_path, monkeypatch, where):
    real = kernel_mod.get_kernel

    def bad_kernel(model, jacobian, *a, **kw):
        k = real(model, jacobian, *a, **kw)

        def scalar(*q):
            out = list(k.scalar(*q))
            out[where] += 1e-6
            return tuple(out)

        return replace(k, scalar=scalar)

    monkeypatch.setattr(kernel_mod, "get_kernel", bad_kernel)
    with pytest.raises(RuntimeError, match="internal error.*disagrees"):
        run_simulate(_cfg(tmp_path), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_no_kernel_is_an_error_not_a_fallback(tmp_path, monkeypatch):
    """The generated kernel is the only kinematics (the batched path runs it too), so a model
    it cannot handle fails loudly and writes nothing."""
    def unsupported(*a, **kw):
        raise NotImplementedError("no generated kernel for this model")

    monkeypatch.setattr(kernel_mod, "get_kernel", unsupported)
    with pytest.raises(NotImplementedError):
        run_simulate(_cfg(tmp_path), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_kernel_exception_is_not_swallowed(tmp_path, monkeypatch):
    def broken(*a, **kw):
        raise ZeroDivisionError("a bug in the generator")

    monkeypatch.setattr(kernel_mod, "get_kernel", broken)
    with pytest.raises(ZeroDivisionError):
        run_simulate(_cfg(tmp_path), tmp_path / "out")
