"""What ``cgavs simulate`` writes per run: ``trajectory.csv`` (ARCHITECTURE.md columns, then the
extras), ``metrics.json`` and the plots (cf. Figs. 6-8), and a sweep's ``comparison.csv``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from cgavs.pipelines.simulate import RunOutput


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
    """One row per run: the sweep's comparison table (the error columns of a part of the pose
    the run's task does not control are empty)."""
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COMPARISON_COLUMNS)
    for r in runs:
        rep, m = r.report, r.report["metrics"]
        # a part of the pose the task does not control: empty cells (not a tracking figure)
        pe, de = (m[k] if m[k].get("controlled", True) else {}
                  for k in ("position_error", "direction_error"))
        vals = [r.cfg.label or "run", rep["law"], "/".join(f"{k:g}" for k in rep["K"]),
                f"{rep['epsilon']:g}", pe.get("rms_after_m"),
                pe.get("final_m"), de.get("rms_after_deg"),
                pe.get("settled_time_s"), de.get("settled_time_s"),
                m["chattering"]["total_variation_per_s"], m["chattering"]["hf_power"],
                m["peak_joint_speed"]["max_rad_s"], m["limit_hits"]["velocity_total"],
                m["limit_hits"]["position_total"], rep["stability"].get("satisfied"),
                len(rep["warnings"])]
        writer.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v))
                         for v in vals])
    return buf.getvalue()
