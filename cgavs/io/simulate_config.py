"""The ``cgavs simulate`` config: its schema (every key, its type, range and default), validation,
and loading with ``--sweep`` overrides applied before validation (:mod:`cgavs.io.sweep` says which
swept value caused an error). See ``configs/paper_section6.yaml`` for a documented example.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import ConfigError
from cgavs.io.sweep import problem_text, swept

#: Largest damping (``controller.damping``, ``damping_max``), disturbance amplitude and
#: ``reference.translation`` (SI units: m, m/s, 1/s): far beyond any physical value, and small
#: enough that their squares and norms stay finite (1e200 overflowed with numpy warnings).
LARGE = 1e6
#: Largest ``reachability.samples``: the batched IK holds about 2 kB per sample (arm7), so
#: 1e5 samples are some 200 MB and 15 s; 1e12 was 'unexpected MemoryError'.
MAX_REACH_SAMPLES = 100_000
#: Seeds of ``numpy.random.default_rng``: non-negative (numpy refuses -1); below 2**64.
SEED_LIMIT = 2 ** 64


def _number(x: Any) -> bool:
    from cgavs.io.config import finite_number

    return finite_number(x)


def _text(x: Any) -> str:
    from cgavs.io.config import number_text

    return number_text(x)


def _num_or_vec(size: int, positive: bool = False, nonneg: bool = False,
                at_most: float | None = None) -> Callable:
    def check(v: Any) -> str | None:
        vals = v if isinstance(v, list) else [v]
        if isinstance(v, list) and len(v) != size:
            return f"expected a number or a list of {size} numbers, got {len(v)} values"
        for x in vals:
            if not _number(x):
                return f"expected numbers, got {_text(x)}"
            if positive and x <= 0:
                return f"must be > 0, got {x!r}"
            if nonneg and x < 0:
                return f"must be >= 0, got {x!r}"
            if at_most is not None and abs(x) > at_most:
                return f"must be at most {at_most:g} in size, got {x!r}"
        return None
    return check


def _vec(size: int | None = None, at_most: float | None = None) -> Callable:
    def check(v: Any) -> str | None:
        if size is not None and len(v) != size:
            return f"expected {size} values, got {len(v)}"
        for x in v:
            if not _number(x):
                return f"expected numbers, got {_text(x)}"
            if at_most is not None and abs(x) > at_most:
                return f"must be at most {at_most:g} in size, got {x!r}"
        return None
    return check


def _pos(v: Any) -> str | None:
    return None if v > 0 and math.isfinite(v) else f"must be a positive number, got {v!r}"


def _nonneg(v: Any) -> str | None:
    return None if v >= 0 and math.isfinite(v) else f"must be >= 0, got {v!r}"


def _pos_at_most(hi: float) -> Callable:
    def check(v: Any) -> str | None:
        return None if 0 < v <= hi else f"must be > 0 and at most {hi:g}, got {v!r}"
    return check


def _nonneg_at_most(hi: float) -> Callable:
    def check(v: Any) -> str | None:
        return None if 0 <= v <= hi else f"must be >= 0 and at most {hi:g}, got {v!r}"
    return check


def _int_range(lo: int, hi: int, hi_text: str) -> Callable:
    def check(v: Any) -> str | None:
        return None if lo <= v <= hi else f"must be between {lo} and {hi_text}, got {_text(v)}"
    return check


def _one_of(*options: str) -> Callable:
    def check(v: Any) -> str | None:
        return None if v in options else f"must be one of {', '.join(options)}, got {v!r}"
    return check


def _exprs(size: int) -> Callable:
    def check(v: Any) -> str | None:
        if len(v) != size:
            return f"expected {size} expressions, got {len(v)}"
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float, str)):
                return f"expected a number or an expression of t, got {x!r}"
            if not isinstance(x, str) and not _number(x):
                return f"expected a finite number or an expression of t, got {_text(x)}"
        return None
    return check


def _matrix3(v: Any) -> str | None:
    if len(v) != 3 or any(not isinstance(r, list) or len(r) != 3 for r in v):
        return "expected a 3x3 matrix (3 lists of 3 numbers)"
    for row in v:
        for x in row:
            if not _number(x):
                return f"expected a 3x3 matrix of numbers, got {_text(x)}"
            if abs(x) > 1 + 1e-6:  # no entry of a rotation is larger (and R^T R stays finite)
                return f"expected a proper rotation matrix (entries within [-1, 1]), got {x!r}"
    R = np.array(v, dtype=float)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        return "expected a proper rotation matrix"
    return None


def _import_field():
    from cgavs.io.config import Field

    return Field


def schema() -> dict:
    """The config schema (``cgavs.io.config`` fields); see ``configs/paper_section6.yaml``."""
    F = _import_field()
    return {
        "robot": F(str, required=True, doc="robot model (relative to this file or configs/)"),
        "initial_q": F(list, None, _vec(), doc="initial joint positions (default: zeros)"),
        "duration": F(float, 10.0, _pos, doc="simulated time (s)"),
        "dt": F(float, 0.001, _pos, doc="integration step (s)"),
        "integrator": F(str, "rk4", _one_of("rk4", "euler")),
        "controller": {
            "law": F(str, "tanh", _one_of("tanh", "sign", "proportional", "super_twisting")),
            "K": F((float, list), 7.5, _num_or_vec(6, positive=True), doc="diagonal gains"),
            "epsilon": F(float, 50.0, _pos, doc="sigmoid slope of eq. (40)"),
            "feedforward": F(bool, False, doc="add J+ xdot_ref"),
            "oriented": F(bool, False, doc="track +d_ref only (default: nearer of +-d_ref)"),
            "task": F(str, "pose", _one_of("pose", "position", "direction", "look_at")),
            "damping": F(float, 1e-3, _pos_at_most(LARGE), doc="DLS damping mu_min"),
            "damping_max": F(float, 0.05, _nonneg_at_most(LARGE),
                             doc="extra DLS damping at singularities"),
            "manipulability_threshold": F(float, 0.0, _nonneg, doc="w0 (0: constant damping)"),
            "nullspace_gain": F(float, 0.0, _nonneg, doc="k0 of the posture term"),
            "posture": F(list, None, _vec(), doc="null-space posture (default: mid-range)"),
            "sta_k1": F(float, 3.0, _pos, doc="super-twisting k1"),
            "sta_k2": F(float, 6.0, _pos, doc="super-twisting k2"),
        },
        "limits": {
            "position": F(bool, True),
            "velocity": F(str, "scale", _one_of("scale", "clip", "off")),
        },
        "disturbance": {
            "kind": F(str, "none", _one_of("none", "constant", "sinusoidal", "random")),
            "amplitude": F((float, list), 0.0, _num_or_vec(6, at_most=LARGE),
                           doc="lambda itself (constant, signed); >= 0 for sinusoidal/random"),
            "frequency": F(float, 1.0, _nonneg, doc="Hz (sinusoidal)"),
            "phase": F((float, list), 0.0, _num_or_vec(6), doc="rad (sinusoidal)"),
            "seed": F(int, 0, _int_range(0, SEED_LIMIT - 1, "2**64 - 1")),
            "hold": F(float, 0.01, _pos, doc="s between random draws (at least dt)"),
        },
        "reference": {
            "kind": F(str, "paper", _one_of("paper", "expressions", "file")),
            "position": F(list, None, _exprs(3)),
            "direction": F(list, None, _exprs(3)),
            "velocity": F(list, None, _exprs(6)),
            "file": F(str, None, doc="references file (relative to this file)"),
            "direction_columns": F(str, "axis", _one_of("axis", "view")),
            "time_offset": F(float, 0.0, doc="s added to the first valid stamp"),
            "rotation": F(list, None, _matrix3, doc="R of x_base = R x + t"),
            "translation": F(list, None, _vec(3, at_most=LARGE), doc="t of x_base = R x + t"),
        },
        "metrics": {
            "after": F(float, 1.0, _nonneg, doc="start of the steady-state window (s)"),
            "position_tol": F(float, 1e-3, _pos),
            "direction_tol_deg": F(float, 1.0, _pos),
            "hf_cutoff": F(float, 50.0, _pos, doc="Hz"),
        },
        "reachability": {
            "check": F(bool, True),
            "samples": F(int, 101, _int_range(2, MAX_REACH_SAMPLES, f"{MAX_REACH_SAMPLES:,}")),
        },
        "output": {
            "plots": F(bool, True),
            "every": F(int, 1, lambda v: None if v >= 1 else "must be >= 1",
                       doc="write every k-th sample"),
        },
    }


#: Keys that differ between members of one batched run (``--sweep`` over them is one batch).
BATCHABLE = ("initial_q", "controller.K", "controller.epsilon", "controller.damping",
             "controller.damping_max", "controller.manipulability_threshold",
             "controller.nullspace_gain", "controller.posture", "controller.sta_k1",
             "controller.sta_k2", "disturbance.kind", "disturbance.amplitude",
             "disturbance.frequency", "disturbance.phase", "disturbance.seed", "disturbance.hold")


def set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        if node.get(p) is None:
            node[p] = {}
        if not isinstance(node[p], dict):
            raise ConfigError(None, key, f"{p!r} is not a section")
        node = node[p]
    node[parts[-1]] = value


def get_dotted(data: dict, key: str) -> Any:
    node: Any = data
    for p in key.split("."):
        node = node[p]
    return node


def _package_configs() -> Path:
    return Path(__file__).resolve().parent.parent.parent / "configs"


def resolve_path(value: str, config_path: Path) -> Path:
    """``value`` as given if absolute; else relative to the config's folder, then to the
    package's ``configs/`` folder."""
    p = Path(value)
    if p.is_absolute():
        return p
    for base in (config_path.parent, _package_configs()):
        if (base / p).exists():
            return base / p
    return config_path.parent / p


@dataclass(frozen=True)
class SimConfig:
    """A validated config: ``data`` (defaults filled in), its ``path``, the resolved
    ``robot_path`` and ``reference_path`` (or ``None``), the sweep ``label`` and the
    ``sweep`` values applied over the file (``(key, value, text)`` items, :class:`Sweep`)."""

    data: dict
    path: Path
    robot_path: Path
    reference_path: Path | None
    label: str = ""
    sweep: tuple[tuple[str, Any, str], ...] = ()


def _velocity_off(raw: Any) -> Any:
    """``raw`` with ``limits.velocity: false`` read as ``'off'``: YAML 1.1 reads a bare ``off``
    (``velocity: off``, ``--sweep limits.velocity=off``) as false, and in the closed set
    ``scale | clip | off`` false can only mean off."""
    limits = raw.get("limits") if isinstance(raw, dict) else None
    if isinstance(limits, dict) and limits.get("velocity") is False:  # (sweep.OFF_KEYS)
        return {**raw, "limits": {**limits, "velocity": "off"}}
    return raw


def parse_config(raw: Any, path: Path, references: str | os.PathLike[str] | None = None,
                 label: str = "") -> SimConfig:
    """Validate a parsed YAML document; ``references`` (``--references``) overrides the file."""
    from cgavs.io.config import validate

    data = validate(_velocity_off(raw), schema(), path)
    if data["dt"] > data["duration"]:
        raise ConfigError(path, "dt", f"step {data['dt']:g} s is larger than the duration "
                                      f"{data['duration']:g} s")
    if data["duration"] / data["dt"] > 5e6:
        raise ConfigError(path, "dt", "more than 5 million steps; use a larger step")
    dist = data["disturbance"]
    if dist["kind"] == "random" and dist["hold"] < data["dt"] * (1 - 1e-9):
        # a draw per step at most: shorter holds are redrawn between the samples the loop
        # uses (the same seed would give a different disturbance at another step), and
        # 1e-100 asked for 5e97 draws ('invalid value encountered in cast', then IndexError)
        raise ConfigError(path, "disturbance.hold", f"must be at least the step dt = "
                                                    f"{data['dt']:g} s, got {dist['hold']:g}")
    amp = dist["amplitude"] if isinstance(dist["amplitude"], list) else [dist["amplitude"]]
    if dist["kind"] in ("sinusoidal", "random") and min(amp) < 0:
        # a constant disturbance is lambda itself (any sign); a sinusoid's sign is its phase and
        # a random one is drawn in [-a, a]
        raise ConfigError(path, "disturbance.amplitude",
                          f"must be >= 0 for kind {dist['kind']!r}, got {min(amp)!r} (a signed "
                          "lambda is kind 'constant')")
    ref = data["reference"]
    ref_path = None
    if references is not None:
        ref["kind"] = "file"
        ref_path = Path(references)
    elif ref["kind"] == "file":
        if not ref["file"]:
            raise ConfigError(path, "reference.file", "kind 'file' needs a file "
                                                      "(or --references)")
        ref_path = resolve_path(ref["file"], path)
    if ref["kind"] == "expressions" and (ref["position"] is None or ref["direction"] is None):
        raise ConfigError(path, "reference.position" if ref["position"] is None
                          else "reference.direction", "kind 'expressions' needs 3 position "
                                                      "and 3 direction expressions")
    return SimConfig(data, path, resolve_path(data["robot"], path), ref_path, label)


def load_config(path: str | os.PathLike[str], references: str | os.PathLike[str] | None = None,
                overrides: Sequence[tuple[str, Any] | tuple[str, Any, str]] = (), label: str = ""
                ) -> SimConfig:
    """Read ``path`` and apply dotted ``overrides`` (``--sweep`` values: ``(key, value)``, or
    ``(key, value, text)`` with the value's text as typed) before validating; an error a swept
    value caused says so (see :func:`swept`)."""
    from cgavs.io.config import load_yaml

    p = Path(path)
    raw = load_yaml(p)
    raw = {} if raw is None else copy.deepcopy(raw)
    if not isinstance(raw, dict):
        raise ConfigError(p, "top level", "expected a mapping")
    sweep = tuple(overrides)
    with swept(sweep):
        for key, value, *_text in sweep:
            try:
                set_dotted(raw, key, value)
            except ConfigError as exc:
                raise ConfigError(p, key, problem_text(exc)) from None
        cfg = parse_config(raw, p, references, label)
    return replace(cfg, sweep=sweep)
