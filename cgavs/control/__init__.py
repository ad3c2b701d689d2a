"""Pose-tracking control in the paper's form (Sections V-VI): laws, references, the loop.

    from cgavs.control import ControllerParams, Limits, simulate
    from cgavs.robot.evaluator import PoseEvaluator
    model = load_model("configs/robots/arm7.yaml")                # cgavs.io.robot_model
    ref = paper_reference(time_grid(10.0, 1e-3))               # eq. (43), half-step grid
    res = simulate(PoseEvaluator(model, 1), model.n, [ControllerParams()], ref, q0[None],
                   1e-3, Limits(model.q_lower, model.q_upper, model.qd_max))

The kinematics is :mod:`cgavs.robot`'s (one implementation); ``Chain``, ``ChainEvaluator`` and
``fk_jacobian`` (:mod:`cgavs.control.chain`) are thin adapters kept for existing callers.

See docs/control.md for the equations, the eq. (35) shape fix and the sign conventions.
"""

from cgavs.control.chain import Chain, ChainEvaluator, fk_jacobian
from cgavs.control.disturbance import Disturbance
from cgavs.control.expressions import ExpressionError, compile_expression
from cgavs.control.laws import LAWS, TASKS, ControllerParams, dls_apply, dls_pinv, switching
from cgavs.control.loop import INTEGRATORS, Limits, SimulationResult, simulate
from cgavs.control.metrics import chattering, errors, run_metrics, stability_check
from cgavs.control.reachability import check_reachability
from cgavs.control.references import (
    Reference,
    align_signs,
    expression_reference,
    paper_reference,
    sampled_reference,
    time_grid,
    transform_samples,
)

__all__ = [
    "INTEGRATORS", "LAWS", "TASKS", "Chain", "ChainEvaluator", "ControllerParams", "Disturbance",
    "ExpressionError", "Limits", "Reference", "SimulationResult", "align_signs", "chattering",
    "check_reachability", "compile_expression", "dls_apply", "dls_pinv", "errors",
    "expression_reference", "fk_jacobian", "paper_reference", "run_metrics", "sampled_reference",
    "simulate", "stability_check", "switching", "time_grid", "transform_samples",
]
