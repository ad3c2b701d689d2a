"""Plots: no process-wide matplotlib side effect, and byte-identical output run to run."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from cgavs.control import plots

_CHILD = """
import sys
import matplotlib
matplotlib.use("svg")
import numpy as np
import cgavs.control.plots as P
t = np.linspace(0, 1, 50)
x = np.stack([np.sin(t * k) for k in range(1, 7)], -1)
png = P.figure_png(P.pose_figure(t, x, x))
assert png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_no_global_backend_switch_and_no_pyplot():
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["svg", "False"]


def _render() -> list[bytes]:
    t = np.linspace(0, 2, 4001)                     # > max_points: the envelope is drawn
    x = np.stack([np.sin(t * k) for k in range(1, 7)], -1)
    u = np.stack([np.cos(t * k) for k in range(1, 8)], -1)
    figs = [plots.pose_figure(t, x, 0.9 * x), plots.joint_velocity_figure(t, u, np.full(7, 1.5)),
            plots.joint_angle_figure(t, u, -np.ones(7), np.full(7, np.inf)),
            plots.error_figure(t, np.abs(x[:, 0]) + 1e-6, np.abs(x[:, 1]) + 1e-4)]
    return [plots.figure_png(f) for f in figs]


def test_png_bytes_are_deterministic():
    a, b = _render(), _render()
    assert all(p[:8] == b"\x89PNG\r\n\x1a\n" and len(p) > 10_000 for p in a)
    assert a == b
