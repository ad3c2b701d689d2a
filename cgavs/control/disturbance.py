"""The disturbance ``lambda(t)`` of the plant ``xdot = J u + lambda`` (eq. 32).

``lambda`` is a 6-vector in task space (position rate, direction rate), sampled on the
integrator's time grid before the run. Kinds:

* ``none``: zero;
* ``constant``: ``lambda = a``;
* ``sinusoidal``: ``lambda_i = a_i sin(2 pi f t + phi_i)``;
* ``random``: bounded, ``lambda_i`` uniform in ``[-a_i, a_i]``, drawn every ``hold`` seconds
  from ``numpy.random.default_rng(seed)`` and held (piecewise constant), so the same seed
  gives the same disturbance whatever the step.

The simulator realises it in joint space as ``qdot = u + J^+ lambda``, which gives
``xdot = J u + lambda`` exactly whenever ``J`` has full row rank (and its least-squares
part otherwise). :attr:`Disturbance.bound` is ``max_t ||lambda(t)||`` (2-norm), the
``||lambda||`` of the stability condition (38).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = ("none", "constant", "sinusoidal", "random")


@dataclass(frozen=True)
class Disturbance:
    """Parameters of ``lambda(t)``; ``amplitude`` and ``phase`` are 6-vectors."""

    kind: str = "none"
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(6))
    frequency: float = 1.0
    phase: np.ndarray = field(default_factory=lambda: np.zeros(6))
    seed: int = 0
    hold: float = 0.01

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown disturbance kind {self.kind!r} (one of {', '.join(KINDS)})")
        object.__setattr__(self, "amplitude", np.broadcast_to(
            np.asarray(self.amplitude, dtype=float), (6,)).copy())
        object.__setattr__(self, "phase", np.broadcast_to(
            np.asarray(self.phase, dtype=float), (6,)).copy())
        if not (self.hold > 0 and np.isfinite(self.hold)):
            raise ValueError(f"hold must be a positive number of seconds, got {self.hold!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0 (numpy.random.default_rng), got {self.seed}")

    @property
    def bound(self) -> float:
        """An upper bound of ``||lambda(t)||`` over all ``t`` (exact for constant/random
        corners and for a sinusoid whose components share a phase)."""
        if self.kind == "none":
            return 0.0
        return float(np.linalg.norm(self.amplitude))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """``lambda`` at times ``t`` (T,): an array (T, 6)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "none":
            return np.zeros((t.size, 6))
        if self.kind == "constant":
            return np.broadcast_to(self.amplitude, (t.size, 6)).copy()
        if self.kind == "sinusoidal":
            return self.amplitude * np.sin(2 * np.pi * self.frequency * t[:, None] + self.phase)
        idx = np.floor(t / self.hold + 1e-9).astype(int)
        rng = np.random.default_rng(self.seed)
        draws = rng.uniform(-1.0, 1.0, size=(int(idx.max(initial=0)) + 1, 6))
        return draws[idx] * self.amplitude
