"""Public functions of the control package and the simulate pipeline carry type hints."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import cgavs.control

MODULES = ["cgavs.control." + m.name for m in pkgutil.iter_modules(cgavs.control.__path__)] + [
    "cgavs.pipelines.simulate", "cgavs.pipelines.simulate_output", "cgavs.io.simulate_config",
    "cgavs.io.sweep", "cgavs.robot.frames", "cgavs.robot.model"]


def _public_callables(name):
    mod = importlib.import_module(name)
    for key, obj in vars(mod).items():
        if key.startswith("_") or getattr(obj, "__module__", None) != name:
            continue
        if inspect.isfunction(obj):
            yield key, obj
        elif inspect.isclass(obj):
            for mk, mv in vars(obj).items():
                f = mv.__func__ if isinstance(mv, (classmethod, staticmethod)) else mv
                if inspect.isfunction(f) and (not mk.startswith("_") or mk == "__call__"):
                    yield f"{key}.{mk}", f


@pytest.mark.parametrize("name", MODULES)
def test_public_functions_are_annotated(name):
    missing = []
    for key, f in _public_callables(name):
        sig = inspect.signature(f)
        params = [p for p, v in sig.parameters.items()
                  if p not in ("self", "cls") and v.annotation is inspect.Parameter.empty]
        if params or sig.return_annotation is inspect.Signature.empty:
            missing.append(f"{key}({', '.join(params)})")
    assert not missing, missing


def test_the_named_functions_are_checked():
    names = {k for m in MODULES for k, _ in _public_callables(m)}
    assert {"Chain.create", "Chain.from_model", "pose_figure", "check_reachability",
            "compile_step", "build_reference", "rot_x", "homogeneous"} <= names
