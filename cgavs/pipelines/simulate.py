"""``cgavs simulate``: a robot, a controller and a reference in, a trajectory folder out.

Flow: read and validate the YAML config (:mod:`cgavs.io.simulate_config`; ``--sweep``:
:mod:`cgavs.io.sweep`), load the robot
(``cgavs.io.robot_model.load_model``), build the reference on the integrator's half-step grid (the
paper's eq. 43, expressions of ``t``, or a ``cgavs estimate`` references file), check
eq. (38), the discretisation bound and the reference's reachability up front, run the loop
(batched over ``--sweep`` values where they are batchable), then write per run
``trajectory.csv``, ``metrics.json`` and PNG plots (Figs. 6-8) into an atomic folder
(:mod:`cgavs.pipelines.simulate_output`).

References file (``reference.kind: file`` or ``--references``): rows with ``status == ok``
and finite ``stamp``, the position columns (``mass_x..z``, x_Mref) and the direction columns
(``axis_dx..dz`` = L_Mref, or ``view_dx..dz`` = L_Vref with ``direction_columns: view``);
mapped into the robot base frame by ``x_base = R x + t`` (``reference.rotation``,
``reference.translation``); the simulation's ``t = 0`` is the first valid stamp plus
``reference.time_offset``.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cgavs.errors import ConfigError, InputError
from cgavs.io.simulate_config import BATCHABLE, SimConfig, get_dotted, load_config, set_dotted
from cgavs.io.sweep import parse_sweeps, sweep_label, swept_config
from cgavs.pipelines.simulate_output import comparison_csv, write_run

if TYPE_CHECKING:
    from cgavs.control.references import Reference
    from cgavs.robot.model import RobotModel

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
        set_dotted(data, key, None)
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


def scalar_kernel(model: RobotModel) -> Callable[..., Any]:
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
    from cgavs.control.loop import Limits, NonFiniteControlError, simulate, simulate_scalar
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
    kernel = scalar_kernel(model) if len(cfgs) == 1 and \
        ctrls[0].manipulability_threshold == 0 else None
    try:
        if kernel is not None:
            result = simulate_scalar(kernel, n, ctrls[0], reference, q0[0], d0["dt"], limits,
                                     lam[0] if np.any(lam) else None, d0["integrator"],
                                     kin_offset=0, progress=progress)
        else:
            result = simulate(PoseEvaluator(model, len(cfgs)), n, ctrls, reference, q0, d0["dt"],
                              limits, lam if np.any(lam) else None, d0["integrator"], progress)
    except NonFiniteControlError as exc:  # name the config (and the sweep run): its settings
        label = cfgs[exc.run].label if 0 <= exc.run < len(cfgs) else ""
        raise InputError(cfgs[0].path, str(exc) + (f" (sweep run {label})" if label else "")) from None
    runs = []
    for b, cfg in enumerate(cfgs):
        m = cfg.data["metrics"]
        stab = stability_check(ctrls[b], reference.xdot,
                               np.abs(lam[b]).max(axis=0), cfg.data["dt"], cfg.data["duration"])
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
        met = run_metrics(result.t, result.q[b], result.u[b], s, model.qd_max,
                          result.velocity_hits[b], result.position_hits[b], m["after"],
                          m["position_tol"], m["direction_tol_deg"], m["hf_cutoff"])
        # the part of the pose the task leaves free is measured (as in trajectory.csv) but not
        # tracked: flagged, not zeroed (zeros read as a perfect fit)
        for block, idx in (("position_error", (0, 1, 2)), ("direction_error", (3, 4, 5))):
            met[block]["controlled"] = any(i in rows for i in idx)
        hits = met["limit_hits"]
        demand = float(result.demand_ratio[b]) if np.any(np.isfinite(model.qd_max)) else math.nan
        met["peak_joint_speed"]["demand_ratio_to_limit"] = demand if math.isfinite(demand) \
            else None
        if lim_cfg["velocity"] == "off" and demand > 1.0:
            worst = int(np.argmax(met["peak_joint_speed"]["per_joint_rad_s"] / model.qd_max)) + 1
            warnings.append(f"joint speed limits are off (limits.velocity: off): the law asked up to "
                            f"{demand:.3g}x the robot's limits (mostly joint {worst})")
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
        cfgs = [load_config(cfg_path, references, list(c), sweep_label(c)) for c in combos]
        for sw in parsed:
            try:
                get_dotted(cfgs[0].data, sw.key)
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
