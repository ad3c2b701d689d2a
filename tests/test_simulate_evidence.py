"""The issue's evidence on the paper scenario (Section VI, eq. 43, arm7 stand-in, K = 7.5 I).

1. tanh law, no disturbance: position error < 1 mm and direction error < 0.5 deg from t = 1 s.
2. sign instead of tanh: the chattering metric (total variation of u per second after 1 s)
   is at least 100x larger.
3. A bounded random disturbance that satisfies eq. (38): the sliding-mode error stays below
   the proportional law's under the same disturbance (same K).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgavs.control.metrics import errors
from cgavs.io.simulate_config import load_config
from cgavs.pipelines.simulate import run_group

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

PAPER = CONFIGS / "paper_section6.yaml"


def run(overrides=(), label=""):
    cfg = load_config(PAPER, overrides=[("output.plots", False), *overrides], label=label)
    runs, _ = run_group([cfg])
    return runs[0]


def test_paper_scenario_tracks_within_1mm_and_half_degree():
    r = run()
    ep, ed = errors(r.s)
    after = r.t >= 1.0
    assert ep[after].max() < 1e-3
    assert ed[after].max() < 0.5
    assert ep[0] > 0.2                                   # it really starts away from x_ref
    rep = r.report
    assert rep["stability"]["satisfied"] and rep["stability"]["discretisation"]["satisfied"]
    assert rep["reachability"]["reachable"]
    # K = 7.5 asks far more than the arm's joint speeds: the limits were enforced and counted
    assert rep["metrics"]["peak_joint_speed"]["max_ratio_to_limit"] <= 1 + 1e-9
    assert rep["metrics"]["peak_joint_speed"]["demand_ratio_to_limit"] > 5
    assert rep["metrics"]["limit_hits"]["velocity_total"] > 0
    assert any("speed limits" in w for w in rep["warnings"])


def test_sign_chatters_at_least_100x_more_than_tanh():
    short = [("duration", 3.0)]
    tanh = run(short)
    sign = run([*short, ("controller.law", "sign")])
    tv_tanh = tanh.report["metrics"]["chattering"]["total_variation_per_s"]
    tv_sign = sign.report["metrics"]["chattering"]["total_variation_per_s"]
    assert tv_sign >= 100 * tv_tanh
    hf_tanh = tanh.report["metrics"]["chattering"]["hf_power"]
    hf_sign = sign.report["metrics"]["chattering"]["hf_power"]
    assert hf_sign >= 100 * hf_tanh


def test_sliding_mode_beats_proportional_under_bounded_disturbance():
    dist = [("duration", 3.0), ("disturbance.kind", "random"),
            ("disturbance.amplitude", [0.3, 0.3, 0.3, 0.2, 0.2, 0.2]),
            ("disturbance.seed", 11), ("disturbance.hold", 0.05)]
    smc = run(dist)
    prop = run([*dist, ("controller.law", "proportional")])
    stab = smc.report["stability"]
    assert stab["satisfied"]                              # eq. (38): 7.5 > 0.2 + 0.62
    assert stab["lambda_bound"] == pytest.approx(np.linalg.norm([0.3] * 3 + [0.2] * 3))
    np.testing.assert_array_equal(smc.lam, prop.lam)      # the same disturbance
    assert np.abs(smc.lam).max() > 0.25
    ms, mp = smc.report["metrics"], prop.report["metrics"]
    assert ms["position_error"]["rms_after_m"] < mp["position_error"]["rms_after_m"] / 5
    assert ms["position_error"]["max_after_m"] < mp["position_error"]["max_after_m"]
    assert ms["direction_error"]["rms_after_deg"] < mp["direction_error"]["rms_after_deg"]


def test_violated_conditions_are_warnings():
    r = run([("duration", 0.3), ("controller.K", 0.5), ("controller.epsilon", 5000.0),
             ("disturbance.kind", "constant"), ("disturbance.amplitude", 0.4),
             ("reachability.check", False)])
    w = " | ".join(r.report["warnings"])
    assert "eq. (38) violated" in w and "acts like sign" in w
    assert r.report["stability"]["satisfied"] is False


def test_panda_plus_y_leaves_the_limits_minus_y_fits():
    """The issue's note on the Panda: from the home configuration, eq. (43)'s +y approach
    direction leaves the joint limits near x = -0.2 on the branch the solver follows, while -y
    fits the whole path with margin. (From the home seed the solver ends with joints 1, 2 and 4
    on their limits at the worst sample; which joints bind depends on the IK branch, the issue
    names joint 6.) This is a property of the branch, not of the robot: see
    :func:`test_panda_plus_y_is_reachable_on_another_branch`."""
    from cgavs.control import Chain, Reference, check_reachability, paper_reference, time_grid
    from cgavs.io.robot_model import load_model

    chain = Chain.from_model(load_model(CONFIGS / "robots" / "panda.yaml"))
    ref = paper_reference(time_grid(3.2, 0.01))
    home = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    plus = check_reachability(chain, ref, home, oriented=True, samples=33, iterations=150)
    minus_ref = Reference(ref.t, ref.x * [1, 1, 1, 1, -1, 1], ref.xdot)
    minus = check_reachability(chain, minus_ref, home, oriented=True, samples=33,
                               iterations=150)
    assert not plus["reachable"] and plus["max_position_residual_m"] > 0.01
    assert plus["worst_reference_position"][0] == pytest.approx(-0.2, abs=0.03)
    assert plus["joints_at_limit_at_worst"]
    assert plus["warnings"] and "not reachable" in plus["warnings"][0]
    assert minus["reachable"] and minus["max_position_residual_m"] < 1e-9


def test_panda_plus_y_is_reachable_on_another_branch():
    """Red-team round 3: an independent global IK (own MDH kinematics, bounded least squares
    with random restarts, every bound shrunk by 0.1 rad) found this configuration on the +y
    path at x = -0.2; from it the check finds the whole +y path reachable, so the docs' claim
    is about the home seed's branch only."""
    from cgavs.control import Chain, check_reachability, paper_reference, time_grid
    from cgavs.io.robot_model import load_model

    model = load_model(CONFIGS / "robots" / "panda.yaml")
    seed = np.array([1.425, -1.533, 2.098, -2.767, 2.76, 3.429, 0.673])
    assert np.all(seed > model.q_lower + 0.09) and np.all(seed < model.q_upper - 0.09)
    chain = Chain.from_model(model)
    ref = paper_reference(time_grid(3.2, 0.01))
    res = check_reachability(chain, ref, seed, oriented=True, samples=33, iterations=150)
    assert res["reachable"] and res["max_position_residual_m"] < 1e-9 and not res["warnings"]
