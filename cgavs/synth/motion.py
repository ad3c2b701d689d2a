"""Smooth object motion: stereo *sequences* with exact truth (``cgavs synth scenes --motion smooth``).

One random scene is drawn (:func:`cgavs.synth.scene.random_scene`); its object then moves on a
smooth path while everything else (distractors, the occluder if one was drawn, the wall, the
light) stays where it is, as in a video of a tracked object. At time ``t`` (seconds):

- centroid ``c(t) = c0 + s * (A_x sin(2 pi f_x t + phi_x), A_y sin(...), A_z sin(...))``, amplitudes
  ``A`` up to 5 / 3.5 / 6 cm (left camera ``x`` / ``y`` / depth), frequencies 0.04-0.12 Hz;
- axis ``a(t) = R_z(s * roll(t)) R_x(s * pitch(t)) a0`` with ``roll(t) = A_r sin(2 pi f_r t + phi_r)``
  (``A_r`` up to 20 deg, about the optical axis) and ``pitch(t)`` likewise (up to 15 deg, about the
  camera ``x`` axis); a solid of revolution turns with ``R(t) = R_z R_x R0``, a prism is re-aimed
  as in the random scenes (mirror plane through the rig's mid point, plate normal towards it);
- ``s`` = 1, or the largest of 0.9, 0.8, ..., 0 that keeps the axis ends and the centroid inside
  both images with the random scenes' margin (``s = 0`` is the drawn pose, which is inside).

At 10 fps the axis turns by at most ~1.6 deg and the centroid moves by at most ~4 mm per frame
(``max_step``), so the previous frame's line is a good prior (``tracking.theta_window_deg``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from cgavs.synth.render import Body
from cgavs.synth.scene import Scene, SceneObject, axis_rotation, edge_pad, in_view, prism_rotation
from cgavs.synth.shapes import Prism


@dataclass(frozen=True)
class MotionPath:
    """Amplitudes (m, rad), frequencies (Hz) and phases (rad) of the five sinusoids:
    index 0-2 centroid ``x, y, z``, 3 roll about the optical axis, 4 pitch about ``x``."""

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]

    def offsets(self, t: float) -> np.ndarray:
        """``(dx, dy, dz, roll, pitch)`` at time ``t``."""
        a, f, p = (np.asarray(v, float) for v in (self.amplitude, self.frequency, self.phase))
        return a * np.sin(2 * np.pi * f * t + p)

    def max_step(self, dt: float) -> tuple[float, float]:
        """Upper bounds of one frame's centroid move (m) and axis turn (rad) for frame time ``dt``:
        ``|d/dt A sin(2 pi f t)| <= 2 pi f A``."""
        rate = 2 * np.pi * np.asarray(self.frequency) * np.abs(self.amplitude)
        return float(np.linalg.norm(rate[:3]) * dt), float((rate[3] + rate[4]) * dt)


def random_path(rng: np.random.Generator) -> MotionPath:
    """A random :class:`MotionPath` (see the module docstring for the ranges)."""
    top = np.array([0.05, 0.035, 0.06, np.deg2rad(20), np.deg2rad(15)])
    amp = top * rng.uniform(0.5, 1.0, 5)
    freq = rng.uniform(0.04, 0.12, 5)
    phase = rng.uniform(0, 2 * np.pi, 5)
    return MotionPath(tuple(amp.tolist()), tuple(freq.tolist()), tuple(phase.tolist()))


def _pose(obj: SceneObject, mid: np.ndarray, d: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray,
                                                                            np.ndarray, np.ndarray]:
    """Rotation, centroid, axis and axis ends of ``obj`` moved by ``s`` times the offsets ``d``."""
    body = obj.body
    Q = axis_rotation(2, s * d[3]) @ axis_rotation(0, s * d[4])
    c = obj.mass_centre + s * d[:3]
    a = Q @ obj.axis_dir
    if isinstance(body.shape, Prism):
        R = prism_rotation(a, c, mid)
    else:
        R = Q @ body.R
    t = c - R @ body.shape.centroid()
    ends = body.shape.axis_ends() @ R.T + t
    return R, c, a, ends


def scene_at(base: Scene, path: MotionPath, t: float, cams: tuple, noise_seed: int | None = None) -> Scene:
    """``base`` with its object moved along ``path`` to time ``t`` (module docstring); with
    ``noise_seed`` the two views' sensor noise is drawn anew (a new frame of the same camera)."""
    obj = base.obj
    mid = cams[1].centre_left / 2
    d = path.offsets(t)
    shape = obj.body.shape
    _, rad = shape.bounding_sphere()
    for s in np.linspace(1.0, 0.0, 11):
        R, c, a, ends = _pose(obj, mid, d, float(s))
        depth = float(c[2])
        margin = 0.25 * rad * cams[0].K[0, 0] / depth + edge_pad(cams)
        if s == 0.0 or in_view(cams, np.vstack([ends, c]), margin=margin):
            break
    body = Body(shape, R, c - R @ shape.centroid(), obj.body.material)
    moved = dataclasses.replace(obj, body=body, mass_centre=c, axis_dir=a / np.linalg.norm(a), axis_ends=ends)
    effects = base.effects
    if noise_seed is not None:
        effects = tuple(dataclasses.replace(fx, noise_seed=int(noise_seed) + k)
                        for k, fx in enumerate(effects))
    return dataclasses.replace(base, obj=moved, bodies=(body, *base.bodies[1:]), effects=effects)

