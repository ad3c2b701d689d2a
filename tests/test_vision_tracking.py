"""Tracking (a held theta window around the previous frame's line) and re-acquisition.

Truth: the drawn shape's axis (``vision_render.line_of``). A prior 60 degrees off the axis is a
track locked onto a wrong line: held strictly (``reacquire_cost: null``) the result stays in
the wrong window; with re-acquisition the global search finds the axis, whose mirror cost is
lower. A right prior keeps the windowed result.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from test_vision_features import PINHOLE, angle_err
from vision_render import line_of, render

from cgavs.errors import ConfigError
from cgavs.io.estimate_config import load_estimate_config
from cgavs.vision.features import Prior, analyse_image


def _params(window: float, reacquire: float | None):
    p = load_estimate_config(None, {"tracking.theta_window_deg": window})
    return dataclasses.replace(p, tracking=dataclasses.replace(p.tracking, reacquire_cost=reacquire))


@pytest.mark.parametrize("kind,seed", [("kite", 3), ("bottle", 4)])
def test_a_wrong_track_is_given_up_for_the_cheaper_global_line(kind: str, seed: int) -> None:
    c, th = (310.0, 235.0), 0.7
    img = render(kind, c, th, seed=seed)
    tt, _ = line_of(c, th, 640, 480)
    wrong = Prior(theta=tt + math.radians(60), cx=c[0], cy=c[1])
    held = analyse_image(img, PINHOLE, _params(10.0, None), wrong)
    assert abs(angle_err(held.theta, tt)) > 40          # the strict window keeps the wrong line
    free = analyse_image(img, PINHOLE, _params(10.0, 0.6), wrong)
    assert free.ok and abs(angle_err(free.theta, tt)) < 0.3
    assert free.cost < held.cost or not held.ok


def test_a_right_track_keeps_its_windowed_line() -> None:
    c, th = (330.0, 250.0), 1.1
    img = render("bottle", c, th, seed=5)
    tt, _ = line_of(c, th, 640, 480)
    prior = Prior(theta=tt + math.radians(2), cx=c[0], cy=c[1])
    held = analyse_image(img, PINHOLE, _params(10.0, None), prior)
    free = analyse_image(img, PINHOLE, _params(10.0, 0.6), prior)
    assert held.ok and held.cost <= 0.6               # the line is cheap: nothing to re-acquire
    assert (free.theta, free.r, free.cost) == (held.theta, held.r, held.cost)
    assert abs(angle_err(free.theta, tt)) < 0.3


@pytest.mark.parametrize("value,message", [(-0.5, "must be >= 0"), ("low", "reacquire_cost")])
def test_reacquire_cost_is_validated(tmp_path, value, message) -> None:
    cfg = tmp_path / "estimate.yaml"
    cfg.write_text(f"tracking:\n  reacquire_cost: {value}\n")
    with pytest.raises(ConfigError, match=message):
        load_estimate_config(cfg)
    cfg.write_text("tracking:\n  reacquire_cost: null\n")
    assert load_estimate_config(cfg).tracking.reacquire_cost is None
