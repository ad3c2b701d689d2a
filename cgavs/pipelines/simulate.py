"""``cgavs simulate``: a robot, a controller and a reference in, a trajectory folder out.

Flow: read and validate the YAML config (every key in :data:`SCHEMA`), load the robot
(``cgavs.io.robot_model.load_model``), build the reference on the integrator's half-step grid (the
paper's eq. 43, expressions of ``t``, or a ``cgavs estimate`` references file), check
eq. (38), the discretisation bound and the reference's reachability up front, run the loop
(batched over ``--sweep`` values where they are batchable), then write per run
``trajectory.csv``, ``metrics.json`` and PNG plots (Figs. 6-8) into an atomic folder.

References file (``reference.kind: file`` or ``--references``): rows with ``status == ok``
and finite ``stamp``, the position columns (``mass_x..z``, x_Mref) and the direction columns
(``axis_dx..dz`` = L_Mref, or ``view_dx..dz`` = L_Vref with ``direction_columns: view``);
mapped into the robot base frame by ``x_base = R x + t`` (``reference.rotation``,
``reference.translation``); the simulation's ``t = 0`` is the first valid stamp plus
``reference.time_offset``.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from cgavs.errors import ConfigError, InputError

if TYPE_CHECKING:
    from cgavs.control.references import Reference
    from cgavs.robot.model import RobotModel

# --------------------------------------------------------------------------------------------
# configuration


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
            "amplitude": F((float, list), 0.0, _num_or_vec(6, nonneg=True, at_most=LARGE)),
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


def _set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        if node.get(p) is None:
            node[p] = {}
        if not isinstance(node[p], dict):
            raise ConfigError(None, key, f"{p!r} is not a section")
        node = node[p]
    node[parts[-1]] = value


def _get_dotted(data: dict, key: str) -> Any:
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


def parse_config(raw: Any, path: Path, references: str | os.PathLike[str] | None = None,
                 label: str = "") -> SimConfig:
    """Validate a parsed YAML document; ``references`` (``--references``) overrides the file."""
    from cgavs.io.config import validate

    data = validate(raw, schema(), path)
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
                _set_dotted(raw, key, value)
            except ConfigError as exc:
                raise ConfigError(p, key, _problem(exc)) from None
        cfg = parse_config(raw, p, references, label)
    return replace(cfg, sweep=sweep)


def _problem(exc: InputError) -> str:
    """The message of ``exc`` without its file and key."""
    key = getattr(exc, "key", "")
    return exc.message.removeprefix(f"{key}: ") if key else exc.message


def sweep_text(value: Any) -> str:
    """A ``--sweep`` value written as on the command line: ``abc``, ``10``, ``[0,0.5,1]``."""
    if isinstance(value, list):
        return "[" + ",".join(map(sweep_text, value)) + "]"
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    return str(value)


def _caused_by(exc: InputError, key: str, paths: dict[str, Path | None]) -> bool:
    """True when the swept ``key`` is the cause of ``exc``: an error in the file a swept path
    key (``robot``, ``reference.file``) names, or an error of the config (not of those files)
    at the key, inside it (``reference.position[0]``) or at a section holding it (an unknown
    section)."""
    where = None if exc.path is None else Path(exc.path)
    named = paths.get(key)
    if named is not None and where == named:
        return True
    if not isinstance(exc, ConfigError) or where in {p for p in paths.values() if p is not None}:
        return False
    return (exc.key == key or exc.key.startswith((key + ".", key + "["))
            or key.startswith(exc.key + "."))


@contextlib.contextmanager
def swept(sweep: Sequence[tuple[str, Any] | tuple[str, Any, str]], paths: dict[str, Path | None] | None = None
          ) -> Iterator[None]:
    """Re-raise an :class:`InputError` that a ``--sweep`` value caused with
    ``(from --sweep KEY=VALUE)`` appended: the file is fine, the command line is not.
    ``sweep``: ``(key, value)`` or ``(key, value, text)`` items; ``VALUE`` is the text as typed
    when given (``yes``, not the parsed ``true``), else :func:`sweep_text` of the value.
    ``paths``: the files swept keys name (``{"robot": cfg.robot_path}``)."""
    try:
        yield
    except InputError as exc:
        if getattr(exc, "from_sweep", False):
            raise
        hit = next((kv for kv in sweep if _caused_by(exc, kv[0], paths or {})), None)
        if hit is None:
            raise
        note = f"(from --sweep {hit[0]}={hit[2] if len(hit) > 2 else sweep_text(hit[1])})"
        noted = (ConfigError(exc.path, exc.key, f"{_problem(exc)} {note}")
                 if isinstance(exc, ConfigError) else InputError(exc.path, f"{exc.message} {note}"))
        noted.from_sweep = True
        raise noted from None


def swept_config(cfg: SimConfig) -> contextlib.AbstractContextManager[None]:
    """:func:`swept` for the values of one config (also the robot and reference files)."""
    return swept(cfg.sweep, {"robot": cfg.robot_path, "reference.file": cfg.reference_path})


# --------------------------------------------------------------------------------------------
# building the run


def _read_reference_file(cfg: SimConfig, t: np.ndarray):
    from cgavs.control.references import sampled_reference, transform_samples
    from cgavs.io.results import read_results, rows_to_arrays

    ref = cfg.data["reference"]
    kind = "view" if ref["direction_columns"] == "view" else "axis"
    dcols = [f"{kind}_dx", f"{kind}_dy", f"{kind}_dz"]
    pcols = ["mass_x", "mass_y", "mass_z"]
    path = cfg.reference_path
    rows = read_results(path, required=("stamp", "status", *pcols, *dcols))
    arr = rows_to_arrays(rows, ("stamp", *pcols, *dcols))
    status = np.array([str(r.get("status", "")) for r in rows])
    ok = (status == "ok") & np.isfinite(np.stack([arr[c] for c in arr], -1)).all(-1) \
        if rows else np.zeros(0, bool)
    # ok rows with the pose but no finite stamp cannot be placed in time: dropped, and reported
    no_stamp = int(np.sum((status == "ok") & ~np.isfinite(arr["stamp"])
                          & np.isfinite(np.stack([arr[c] for c in (*pcols, *dcols)], -1)).all(-1))) \
        if rows else 0
    if not np.any(ok):
        raise InputError(path, f"no valid rows (status ok with stamp, {', '.join(pcols)} and "
                               f"{', '.join(dcols)}) among {len(rows)}")
    stamps = arr["stamp"][ok]
    pts = np.stack([arr[c][ok] for c in pcols], -1)
    from cgavs.control.references import Reference

    dirs = np.stack([arr[c][ok] for c in dcols], -1)
    with np.errstate(over="ignore"):  # 1e300 squared: inf, not zero
        if np.any(np.linalg.norm(dirs, axis=1) < 1e-9):
            raise InputError(path, f"a valid row has a zero {kind} direction")
    scale = np.abs(dirs).max(axis=1, keepdims=True)  # only the direction of the row matters:
    dirs = np.where(scale > 1e150, dirs / scale, dirs)  # 1e300 would overflow in R d, |d|
    R = None if ref["rotation"] is None else np.array(ref["rotation"], float)
    tr = None if ref["translation"] is None else np.array(ref["translation"], float)
    from cgavs.control.references import MAX_MAGNITUDE

    big = ~(np.abs(pts) <= MAX_MAGNITUDE).all(axis=1)  # before R and t: 1e300 would overflow
    with np.errstate(over="ignore", invalid="ignore"):
        pts, dirs = transform_samples(pts, dirs, R, tr)
    big |= ~(np.abs(pts) <= MAX_MAGNITUDE).all(axis=1)
    if big.any():  # the norms of the errors would overflow (1e300 printed numpy warnings)
        k = int(np.argmax(big))
        raise InputError(path, f"a valid row's position (stamp {stamps[k]:g}) has a "
                               f"coordinate beyond +-{MAX_MAGNITUDE:g} m in the robot base "
                               "frame")
    t0 = float(stamps.min()) + ref["time_offset"]
    reference = sampled_reference(t + t0, stamps, pts, dirs, source=str(path))
    steps = np.diff(stamps)
    info = {"file": str(path), "rows": len(rows), "valid_rows": int(ok.sum()),
            "stamp_start": float(stamps.min()), "stamp_end": float(stamps.max()),
            "direction_columns": kind, "nonfinite_stamps": no_stamp,
            # sampled_reference sorts the samples by stamp and keeps the first of equal stamps
            "out_of_order_stamps": int(np.sum(steps < 0)), "repeated_stamps": int(np.sum(steps == 0))}
    return Reference(t, reference.x, reference.xdot, reference.source), info


def build_reference(cfg: SimConfig, t: np.ndarray) -> tuple[Reference, dict]:
    """The reference on the grid ``t`` (:class:`cgavs.control.references.Reference`) and a
    JSON-ready description of it."""
    from cgavs.control.expressions import ExpressionError
    from cgavs.control.references import expression_reference, paper_reference

    ref = cfg.data["reference"]
    if ref["kind"] == "paper":
        return paper_reference(t), {"kind": "paper", "equation": "43"}
    if ref["kind"] == "file":
        reference, info = _read_reference_file(cfg, t)
        return reference, {"kind": "file", **info}
    for key in ("position", "direction", "velocity"):
        if ref[key] is None:
            continue
        from cgavs.control.expressions import compile_expression

        for i, e in enumerate(ref[key]):
            try:
                compile_expression(e)
            except ExpressionError as exc:
                raise ConfigError(cfg.path, f"reference.{key}[{i}]", str(exc)) from None
    try:
        reference = expression_reference(t, ref["position"], ref["direction"], ref["velocity"])
    except ValueError as exc:
        raise ConfigError(cfg.path, "reference", str(exc)) from None
    return reference, {"kind": "expressions", "position": ref["position"],
                       "direction": ref["direction"], "velocity": ref["velocity"]}


def _controller(cfg: SimConfig, n: int):
    from cgavs.control.laws import ControllerParams

    c = cfg.data["controller"]
    if c["posture"] is not None and len(c["posture"]) != n:
        raise ConfigError(cfg.path, "controller.posture", f"expected {n} values (the robot has "
                                                          f"{n} joints), got {len(c['posture'])}")
    return ControllerParams(
        law=c["law"], K=np.broadcast_to(np.asarray(c["K"], float), (6,)),
        epsilon=c["epsilon"], feedforward=c["feedforward"], damping=c["damping"],
        damping_max=c["damping_max"], manipulability_threshold=c["manipulability_threshold"],
        task=c["task"], oriented=c["oriented"], nullspace_gain=c["nullspace_gain"],
        posture=None if c["posture"] is None else np.asarray(c["posture"], float),
        sta_k1=c["sta_k1"], sta_k2=c["sta_k2"])


def _disturbance(cfg: SimConfig):
    from cgavs.control.disturbance import Disturbance

    d = cfg.data["disturbance"]
    return Disturbance(d["kind"], d["amplitude"], d["frequency"], d["phase"], d["seed"],
                       d["hold"])


def _initial_q(cfg: SimConfig, n: int) -> np.ndarray:
    q0 = cfg.data["initial_q"]
    if q0 is None:
        return np.zeros(n)
    if len(q0) != n:
        raise ConfigError(cfg.path, "initial_q", f"expected {n} values (the robot has {n} "
                                                 f"joints), got {len(q0)}")
    return np.asarray(q0, float)


def _group_key(cfg: SimConfig) -> str:
    data = copy.deepcopy(cfg.data)
    for key in BATCHABLE:
        _set_dotted(data, key, None)
    return json.dumps([data, str(cfg.robot_path), str(cfg.reference_path)], sort_keys=True,
                      default=str)


@dataclass(frozen=True)
class RunOutput:
    """One simulated run: its config, the arrays of its batch member and its report."""

    cfg: SimConfig
    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    x: np.ndarray
    ref: np.ndarray
    s: np.ndarray
    lam: np.ndarray
    report: dict
    model: RobotModel


def _scalar_kernel(model):
    """The robot package's generated scalar ``p, d, J`` kernel (``transform=False``: outputs
    ``p`` (3), ``d`` (3), then ``J`` row-major, so ``kin_offset = 0``), checked at a test
    configuration against the paper's formulation written literally in CGA
    (:mod:`cgavs.robot.cga_kinematics`: the motor products of eqs. 15-16 for ``p`` and ``d``,
    eqs. 18-19 for ``J``).

    A kernel that disagrees (beyond 1e-9) is a bug, not a reason to fall back silently: it
    raises ``RuntimeError`` (an internal error, shown with its traceback).
    """
    from cgavs import cga
    from cgavs.robot import cga_kinematics as ck
    from cgavs.robot.kernel import get_kernel

    n = model.n
    k = get_kernel(model, True, transform=False)
    q = np.linspace(0.3, -0.4, n)
    out = np.asarray(k.scalar(*q.tolist()), dtype=float)
    if out.shape[0] != 6 + 6 * n:
        raise RuntimeError(f"internal error: the scalar kernel of {model.name!r} returned "
                           f"{out.shape[0]} values, expected {6 + 6 * n}")
    M = cga.motor_multivector(ck.prefix_motors(model, q)[-1])
    p = cga.down(M * ck.ee_point(model) * ~M)
    d = cga.line_plucker(M * ck.ee_line(model) * ~M).direction
    expect = np.concatenate([p, d, ck.pose_jacobian_cga(model, q).ravel()])
    if not np.allclose(out, expect, rtol=0.0, atol=1e-9):
        worst = float(np.max(np.abs(out - expect)))
        raise RuntimeError(f"internal error: the scalar kernel of {model.name!r} disagrees "
                           f"with the CGA formulation by {worst:.3g} at q = "
                           f"{q.round(3).tolist()}")
    return k.scalar


@dataclass(frozen=True)
class PreparedGroup:
    """What a batch needs before its loop runs: the robot ``model``, the time grid, the
    ``reference`` (and its ``ref_info`` for metrics.json), and per config its controller,
    initial joint positions and disturbance."""

    model: RobotModel
    t_grid: np.ndarray
    reference: Reference
    ref_info: dict
    ctrls: list
    q0: np.ndarray
    dists: list


def prepare_group(cfgs: Sequence[SimConfig], preview: bool = False) -> PreparedGroup:
    """Load the robot and build the reference, controllers and initial poses of one batch:
    the config errors only the robot or the reference reveal (``initial_q`` of the wrong
    length, a bad expression, a missing robot file) are raised here. ``preview``: the
    reference on the first step only (a cheap check of every group before any run)."""
    from cgavs.control.references import time_grid
    from cgavs.io.robot_model import load_model

    c0 = cfgs[0]
    with swept_config(c0):  # the group's configs share every key these read
        model = load_model(c0.robot_path)
        dt = c0.data["dt"]
        t_grid = time_grid(dt if preview else c0.data["duration"], dt)
        reference, ref_info = build_reference(c0, t_grid)
    ctrls, q0s, dists = [], [], []
    for c in cfgs:
        with swept_config(c):
            ctrls.append(_controller(c, model.n))
            q0s.append(_initial_q(c, model.n))
            dists.append(_disturbance(c))
    return PreparedGroup(model, t_grid, reference, ref_info, ctrls, np.stack(q0s), dists)


def run_group(cfgs: Sequence[SimConfig], progress: Callable[[int], None] | None = None
              ) -> tuple[list[RunOutput], float]:
    """Simulate configs that differ only in :data:`BATCHABLE` keys in one batch.

    Returns the runs and the wall time of the loop (s).
    """
    from cgavs.control.loop import Limits, simulate, simulate_scalar
    from cgavs.control.metrics import run_metrics, stability_check
    from cgavs.control.reachability import check_reachability
    from cgavs.robot.evaluator import PoseEvaluator

    p = prepare_group(cfgs)
    model, t_grid, reference, ref_info = p.model, p.t_grid, p.reference, p.ref_info
    ctrls, q0, dists = p.ctrls, p.q0, p.dists
    n = model.n
    d0 = cfgs[0].data
    lam = np.stack([d.sample(t_grid) for d in dists])
    lim_cfg = d0["limits"]
    limits = Limits(model.q_lower, model.q_upper, model.qd_max, lim_cfg["position"],
                    lim_cfg["velocity"])
    outside = (q0 < model.q_lower - 1e-9) | (q0 > model.q_upper + 1e-9)
    kernel = _scalar_kernel(model) if len(cfgs) == 1 and \
        ctrls[0].manipulability_threshold == 0 else None
    if kernel is not None:
        result = simulate_scalar(kernel, n, ctrls[0], reference, q0[0], d0["dt"], limits,
                                 lam[0] if np.any(lam) else None, d0["integrator"],
                                 kin_offset=0, progress=progress)
    else:
        result = simulate(PoseEvaluator(model, len(cfgs)), n, ctrls, reference, q0, d0["dt"],
                          limits, lam if np.any(lam) else None, d0["integrator"], progress)
    runs = []
    for b, cfg in enumerate(cfgs):
        m = cfg.data["metrics"]
        stab = stability_check(ctrls[b], reference.xdot,
                               np.abs(lam[b]).max(axis=0), cfg.data["dt"])
        stab["lambda_bound"] = max(stab["lambda_bound"], dists[b].bound
                                   if dists[b].kind != "none" else 0.0)
        warnings = list(stab.pop("warnings"))
        reach = None
        if cfg.data["reachability"]["check"]:
            reach = check_reachability(model, reference, q0[b], ctrls[b].task,
                                       ctrls[b].oriented, cfg.data["reachability"]["samples"])
            warnings += reach.pop("warnings")
        if cfg.data["metrics"]["after"] >= cfg.data["duration"]:
            warnings.append(f"metrics.after ({cfg.data['metrics']['after']:g} s) is not before the end "
                            f"of the run ({cfg.data['duration']:g} s): the steady-state figures "
                            "are those of the last sample")
        if np.any(outside[b]):
            warnings.append("initial_q outside the joint limits at joint(s) "
                            + ", ".join(str(j + 1) for j in np.nonzero(outside[b])[0])
                            + (" (clamped)" if limits.position else ""))
        if ref_info.get("kind") == "file":
            span = ref_info["stamp_end"] - ref_info["stamp_start"] - cfg.data["reference"][
                "time_offset"]
            if cfg.data["duration"] > span + 1e-9:
                warnings.append(f"the run lasts {cfg.data['duration'] - span:.3g} s beyond the "
                                "last reference sample (its value is held)")
            if ref_info.get("nonfinite_stamps"):
                warnings.append(f"{ref_info['nonfinite_stamps']} ok row(s) of {ref_info['file']} "
                                "have an empty or non-finite stamp and were left out")
            if ref_info.get("out_of_order_stamps"):
                warnings.append(f"{ref_info['file']}: {ref_info['out_of_order_stamps']} valid row(s) "
                                "have a stamp earlier than the row before; the samples were sorted by stamp")
            if ref_info.get("repeated_stamps"):
                warnings.append(f"{ref_info['file']}: {ref_info['repeated_stamps']} valid row(s) repeat "
                                "the previous row's stamp; the first of each was used")
        s = result.s[b]
        rows = list(ctrls[b].rows)
        s_ctrl = s.copy()
        s_ctrl[:, [i for i in range(6) if i not in rows]] = 0.0
        met = run_metrics(result.t, result.q[b], result.u[b], s_ctrl, model.qd_max,
                          result.velocity_hits[b], result.position_hits[b], m["after"],
                          m["position_tol"], m["direction_tol_deg"], m["hf_cutoff"])
        hits = met["limit_hits"]
        demand = float(result.demand_ratio[b])
        met["peak_joint_speed"]["demand_ratio_to_limit"] = demand if math.isfinite(demand) \
            else None
        if hits["velocity_total"]:
            worst = int(np.argmax(hits["velocity_per_joint"])) + 1
            warnings.append(f"joint speed limits bound at {hits['velocity_total']} samples "
                            f"(the law asked up to {demand:.3g}x the limits; mostly joint "
                            f"{worst})")
        if hits["position_total"]:
            worst = int(np.argmax(hits["position_per_joint"])) + 1
            warnings.append(f"joint position limits bound at {hits['position_total']} samples "
                            f"(mostly joint {worst})")
        report = {
            "config": str(cfg.path), "label": cfg.label, "robot": model.name,
            "robot_file": str(cfg.robot_path), "n_joints": n,
            "law": ctrls[b].law, "task": ctrls[b].task, "oriented": ctrls[b].oriented,
            "feedforward": ctrls[b].feedforward, "K": ctrls[b].K.tolist(),
            "epsilon": ctrls[b].epsilon, "integrator": d0["integrator"], "dt": d0["dt"],
            "duration": d0["duration"], "steps": int(result.t.size - 1),
            "controlled_rows": rows, "loop_path": "scalar" if kernel is not None else "batched",
            "batch_size": len(cfgs), "reference": ref_info,
            "disturbance": {"kind": dists[b].kind, "amplitude": dists[b].amplitude.tolist(),
                            "bound": dists[b].bound},
            "stability": stab, "reachability": reach, "metrics": met, "warnings": warnings,
        }
        runs.append(RunOutput(cfg, result.t, result.q[b], result.u[b], result.x[b],
                              result.ref[b], s, result.lam[b], report, model))
    return runs, result.wall_time


# --------------------------------------------------------------------------------------------
# writing


def trajectory_columns(n: int) -> list[str]:
    """Header of ``trajectory.csv`` (ARCHITECTURE.md, then the extras)."""
    cols = ["t", *[f"q{j + 1}" for j in range(n)], *[f"u{j + 1}" for j in range(n)],
            "px", "py", "pz", "dx", "dy", "dz",
            "ref_px", "ref_py", "ref_pz", "ref_dx", "ref_dy", "ref_dz",
            *[f"s{i + 1}" for i in range(6)]]
    return cols + [f"lambda{i + 1}" for i in range(6)] + ["pos_err", "dir_err_deg"]


def trajectory_csv(run: RunOutput, every: int = 1) -> str:
    """``trajectory.csv`` text: one row per (every-th) sample, ``%.10g`` numbers."""
    from cgavs.control.metrics import errors

    ep, ed = errors(run.s)
    table = np.column_stack([run.t, run.q, run.u, run.x, run.ref, run.s, run.lam, ep, ed])
    # an every beyond the run is its first and last samples (np.arange refuses 10**400)
    idx = np.arange(0, table.shape[0], min(every, table.shape[0]))
    if idx[-1] != table.shape[0] - 1:
        idx = np.append(idx, table.shape[0] - 1)
    table = table[idx]
    cols = trajectory_columns(run.q.shape[1])
    fmt = ",".join(["%.10g"] * table.shape[1])
    body = "\n".join(fmt % tuple(row) for row in table.tolist())
    return ",".join(cols) + "\n" + body + "\n"


def write_run(folder: Path, run: RunOutput) -> None:
    """Write ``trajectory.csv``, ``metrics.json`` and the plots of one run into ``folder``."""
    from cgavs.control import plots
    from cgavs.control.metrics import errors
    from cgavs.io.atomic import atomic_write_bytes, atomic_write_text

    out = run.cfg.data["output"]
    atomic_write_text(folder / "trajectory.csv", trajectory_csv(run, out["every"]))
    atomic_write_text(folder / "metrics.json", json.dumps(_jsonable(run.report), indent=2,
                                                          sort_keys=False) + "\n")
    if out["plots"]:
        ch = run.model
        ep, ed = errors(run.s)
        title = f"{run.report['robot']}: {run.report['law']}" + \
            (f" ({run.cfg.label})" if run.cfg.label else "")
        figs = {
            "pose.png": plots.pose_figure(run.t, run.x, run.ref, f"{title}: pose (cf. Fig. 6)"),
            "joint_velocities.png": plots.joint_velocity_figure(
                run.t, run.u, ch.qd_max, f"{title}: joint velocities (cf. Fig. 7)"),
            "joint_angles.png": plots.joint_angle_figure(
                run.t, run.q, ch.q_lower, ch.q_upper, f"{title}: joint angles (cf. Fig. 8)"),
            "errors.png": plots.error_figure(run.t, ep, ed, f"{title}: tracking errors"),
        }
        for name, fig in figs.items():
            atomic_write_bytes(folder / name, plots.figure_png(fig))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


COMPARISON_COLUMNS = ("run", "law", "K", "epsilon", "pos_err_rms_after_m", "pos_err_final_m",
                      "dir_err_rms_after_deg", "pos_settled_s", "dir_settled_s",
                      "chattering_tv_per_s", "hf_power", "peak_joint_speed", "velocity_hits",
                      "position_hits", "eq38_satisfied", "warnings")


def comparison_csv(runs: Sequence[RunOutput]) -> str:
    """One row per run: the sweep's comparison table."""
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COMPARISON_COLUMNS)
    for r in runs:
        rep, m = r.report, r.report["metrics"]
        vals = [r.cfg.label or "run", rep["law"], "/".join(f"{k:g}" for k in rep["K"]),
                f"{rep['epsilon']:g}", m["position_error"]["rms_after_m"],
                m["position_error"]["final_m"], m["direction_error"]["rms_after_deg"],
                m["position_error"]["settled_time_s"], m["direction_error"]["settled_time_s"],
                m["chattering"]["total_variation_per_s"], m["chattering"]["hf_power"],
                m["peak_joint_speed"]["max_rad_s"], m["limit_hits"]["velocity_total"],
                m["limit_hits"]["position_total"], rep["stability"].get("satisfied"),
                len(rep["warnings"])]
        writer.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v))
                         for v in vals])
    return buf.getvalue()


@dataclass(frozen=True)
class Sweep:
    """One ``--sweep KEY=V1,V2,...``: the dotted key, its values (YAML scalars) and the text
    of each value as typed (what an error quotes: ``1e999``, not the parsed ``inf``)."""

    key: str
    values: tuple[Any, ...]
    texts: tuple[str, ...]

    def items(self) -> list[tuple[str, Any, str]]:
        """``(key, value, text)`` of each value: the overrides of :func:`load_config`."""
        return [(self.key, v, t) for v, t in zip(self.values, self.texts, strict=True)]


def parse_sweeps(specs: Sequence[str]) -> list[Sweep]:
    """``["controller.epsilon=10,50", ...]`` -> ``[Sweep("controller.epsilon", (10, 50),
    ("10", "50")), ...]``.

    Values are read as YAML scalars; ``;`` separates values instead of ``,`` when a value is
    itself a list (``initial_q=[0,0,0];[0,1,0]``). Refused (``InputError``; the command makes
    it a usage error): an empty value (``1,,2`` was read as ``1,2``), a value given twice
    (``10,1e1``: two runs, one folder), a key swept twice or inside another swept key (the
    later ``--sweep`` overrode the earlier one under both labels), and two runs whose folder
    names (:func:`_label`) would be the same.
    """
    from cgavs.io.config import parse_yaml

    out = []
    for spec in specs:
        if "=" not in spec:
            raise InputError(None, f"--sweep {spec!r}: expected KEY=V1,V2,...")
        key, values = spec.split("=", 1)
        key = key.strip()
        parts = values.split(";") if ";" in values else values.split(",")
        texts = tuple(v.strip() for v in parts)
        if not key or not any(texts):
            raise InputError(None, f"--sweep {spec!r}: expected KEY=V1,V2,...")
        if not all(texts):
            raise InputError(None, f"--sweep {key}: empty value at position "
                                   f"{texts.index('') + 1} in {values.strip()!r}")
        try:
            vals = tuple(parse_yaml(t) for t in texts)
        except yaml.YAMLError:
            raise InputError(None, f"--sweep {spec!r}: values must be YAML scalars") from None
        sweep = Sweep(key, vals, texts)
        _check_repeats(sweep)
        out.append(sweep)
    _check_keys(out)
    _check_labels(out)
    return out


def _same_value(a: Any, b: Any) -> bool:
    """``a == b`` for swept values, with ``true`` not equal to ``1`` (Python's ``True == 1``)
    and lists compared item by item (``[0,0]`` and ``[0.0,0]`` are the same)."""
    if isinstance(a, list) or isinstance(b, list):
        return isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and \
            all(map(_same_value, a, b))
    return isinstance(a, bool) == isinstance(b, bool) and a == b


def _check_repeats(sweep: Sweep) -> None:
    """An ``InputError`` for a value of ``sweep`` given twice (compared parsed: ``10`` and
    ``1e1`` are one value); the message quotes both texts when they differ."""
    for j, (v, text) in enumerate(zip(sweep.values, sweep.texts, strict=True)):
        i = next((i for i in range(j) if _same_value(sweep.values[i], v)), None)
        if i is not None:
            first = sweep.texts[i]
            both = "" if first == text else f" (as {first} and {text})"
            raise InputError(None, f"--sweep {sweep.key}: value {first} given twice{both}")


def _check_keys(sweeps: Sequence[Sweep]) -> None:
    """An ``InputError`` for a key swept twice, or inside a swept section (``controller`` and
    ``controller.epsilon``): the later value would silently override the earlier one."""
    for j, b in enumerate(sweeps):
        for a in sweeps[:j]:
            if a.key == b.key:
                raise InputError(None, f"--sweep: {a.key} is swept twice")
            outer, inner = sorted((a.key, b.key), key=len)
            if inner.startswith((outer + ".", outer + "[")):
                raise InputError(None, f"--sweep: {inner} is swept twice (also as part of "
                                       f"{outer})")


def _check_labels(sweeps: Sequence[Sweep]) -> None:
    """An ``InputError`` when two combinations would get one folder name (``a/x.yaml`` and
    ``a-x.yaml`` are both ``robot=a-x.yaml``): the second could not be written."""
    seen: dict[str, tuple[tuple[str, Any, str], ...]] = {}
    for combo in itertools.product(*[sw.items() for sw in sweeps]):
        label = _label(combo)
        if label in seen:
            def typed(c: Sequence[tuple[str, Any, str]]) -> str:
                return " ".join(f"{k}={t}" for k, _, t in c)

            raise InputError(None, f"--sweep: runs {typed(seen[label])} and {typed(combo)} would "
                                   f"share the folder {label!r}")
        seen[label] = combo


def _label(items: Sequence[tuple[str, Any, str]]) -> str:
    """Folder name of one sweep combination: ``epsilon=10_K=3``, ``initial_q=0,0.5,1`` (from
    the parsed values: ``1e1`` names the folder ``epsilon=10.0``)."""
    def text(v: Any) -> str:
        return ",".join(map(text, v)) if isinstance(v, list) else str(v)

    label = "_".join(f"{k.split('.')[-1]}={text(v)}" for k, v, *_ in items)
    return "".join(ch if ch.isalnum() or ch in "=._-," else "-" for ch in label)


@dataclass(frozen=True)
class SimulateSummary:
    """What the command reports: runs, loop wall time and the warnings of every run."""

    runs: list
    wall_time: float
    output: Path


def total_steps(cfgs: Sequence[SimConfig]) -> int:
    """Time steps the batched groups of ``cfgs`` will take (for a progress bar)."""
    groups: dict[str, SimConfig] = {}
    for c in cfgs:
        groups.setdefault(_group_key(c), c)
    return sum(int(round(c.data["duration"] / c.data["dt"])) for c in groups.values())


def config_files(cfgs: Sequence[SimConfig]) -> dict[str, str]:
    """The robot and reference files ``cfgs`` read, role -> path (a sweep's other files are
    the ``robot model of sweep run N``, N counting from 1)."""
    out: dict[str, str] = {}
    seen: set[Path] = set()
    for n, c in enumerate(cfgs, start=1):
        for role, path in (("robot model", c.robot_path), ("reference file", c.reference_path)):
            if path is None or path in seen:
                continue
            seen.add(path)
            out[role if role not in out else f"{role} of sweep run {n}"] = str(path)
    return out


#: An earlier simulate output holds one of these (see :func:`cgavs.io.atomic.atomic_dir`).
OUTPUT_MARKERS = ("trajectory.csv", "comparison.csv")


def run_simulate(config: str | os.PathLike[str], output: str | os.PathLike[str],
                 references: str | os.PathLike[str] | None = None,
                 sweeps: Sequence[str] = (),
                 progress: Callable[[int, int], Callable[[int], None] | None] | None = None,
                 check_inputs: Callable[[dict[str, str]], None] | None = None
                 ) -> SimulateSummary:
    """The whole command: configs (one, or the sweep's product), batched runs, the folder.

    ``progress(total_steps)``, when given, returns a callback ``update(steps_done)``.
    ``check_inputs(files)``, when given, is called with the robot and reference files the
    configs name (role -> path) before anything runs (the command refuses an ``-o`` folder
    that holds one: replacing the folder would delete it).
    """
    from cgavs.io.atomic import atomic_dir, atomic_write_text, check_output

    parsed = parse_sweeps(sweeps)
    cfg_path = Path(config)
    if parsed:
        combos = list(itertools.product(*[sw.items() for sw in parsed]))
        cfgs = [load_config(cfg_path, references, list(c), _label(c)) for c in combos]
        for sw in parsed:
            try:
                _get_dotted(cfgs[0].data, sw.key)
            except (KeyError, TypeError):
                raise ConfigError(cfg_path, sw.key, f"unknown key (from --sweep {sw.key}="
                                                    f"{sw.texts[0]})") from None
    else:
        cfgs = [load_config(cfg_path, references)]
    if check_inputs is not None:
        check_inputs(config_files(cfgs))
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(cfgs):
        groups.setdefault(_group_key(c), []).append(i)
    for idx in groups.values():  # every config error first, also those the robot reveals
        prepare_group([cfgs[i] for i in idx], preview=True)
    # then a bad -o, before the runs, not after them. An existing folder must hold
    # trajectory.csv or comparison.csv (an earlier output): a folder of the user's PNGs is
    # refused here, before the runs, by the rule atomic_dir applies when it replaces it
    check_output(output, folder=True, requires=OUTPUT_MARKERS)
    runs: list[RunOutput | None] = [None] * len(cfgs)
    wall = 0.0
    update = progress(total_steps(cfgs)) if progress is not None else None
    for idx in groups.values():
        outs, w = run_group([cfgs[i] for i in idx], update)
        wall += w
        for i, o in zip(idx, outs, strict=True):
            runs[i] = o
    done = [r for r in runs if r is not None]
    # an earlier run's folder may have plots this one does not, or other sweep runs ("K=3")
    with atomic_dir(output, replaces=("*.png", "*=*"), requires=OUTPUT_MARKERS) as tmp:
        if parsed:
            for r in done:
                sub = tmp / r.cfg.label
                sub.mkdir()
                write_run(sub, r)
            atomic_write_text(tmp / "comparison.csv", comparison_csv(done))
        else:
            write_run(tmp, done[0])
    return SimulateSummary(done, wall, Path(output))
