"""Serial-chain robot models in the paper's form: joint-axis lines at q = 0 (eq. 20).

A model is a list of joints, each an *axis line* ``L_j`` given, in the base frame and at the
reference configuration q = 0, by a point ``a_j`` on it and its unit direction ``n_j``; the
end effector is a point ``x_p`` and a line ``L_p`` (point ``x_p``, unit direction ``d_p``) at
q = 0, plus the orientation ``R_0`` of the end-effector frame at q = 0 whose third column is
``d_p`` (so the 4x4 transform's z axis is the end-effector line).

Sign conventions (the same everywhere in :mod:`cgavs.robot`):
- a revolute joint turns by ``+q_j`` right-handedly about ``n_j`` (the motor
  ``M_j = exp(-q_j/2 L_j)`` of eq. 15 with ``L_j = n_j I3 + m_j einf``, ``m_j = a_j x n_j``);
- a prismatic joint translates by ``+q_j n_j`` (the translator ``T_j = 1 - q_j n_j einf / 2``);
- the forward kinematics is ``M(q) = M_1 M_2 ... M_n`` (eq. 16), every joint moving about its
  q = 0 axis, so joint j's current axis is ``L'_j = M_1...M_{j-1} L_j ~M_{j-1}...~M_1`` (eq. 20).

Units: every array is in metres, radians, m/s and rad/s; :func:`cgavs.io.robot_model.load_model`
converts a file's declared units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

JOINT_TYPES = ("revolute", "prismatic")


def _frozen_array(x: object, shape: tuple[int, ...], what: str = "") -> np.ndarray:
    """``x`` as a read-only float array of ``shape``; with ``what``, finite too (else a
    ``ValueError`` naming ``what``)."""
    a = np.array(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"expected shape {shape}, got {a.shape}")
    if what and not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


def unit_vector(v: object) -> np.ndarray | None:
    """``v / |v|`` for a finite 3-vector of length at least 1e-12, else ``None``.

    A vector with components near the float limit (``[1e300, 1e300, 0]``) is scaled by its
    largest component first, so its square does not overflow (numpy printed 'overflow
    encountered in dot' and the axis was then called zero): it is simply its unit vector.
    """
    d = np.array(v, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        return None
    with np.errstate(over="ignore", under="ignore"):
        norm = float(np.linalg.norm(d))
    if math.isinf(norm):
        d = d / np.max(np.abs(d))
        norm = float(np.linalg.norm(d))
    return None if norm < 1e-12 else d / norm


@dataclass(frozen=True, eq=False)
class Joint:
    """One joint: its axis line at q = 0 (``point``, unit ``direction``, base frame) and limits.

    ``lower``/``upper`` are position limits (rad or m), ``velocity`` the speed limit (rad/s or
    m/s); unlimited is ``-inf``/``inf``.
    """

    name: str
    type: str
    point: np.ndarray
    direction: np.ndarray
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf

    def __post_init__(self) -> None:
        if self.type not in JOINT_TYPES:
            raise ValueError(f"joint {self.name!r}: type must be one of {JOINT_TYPES}")
        point = _frozen_array(self.point, (3,), f"joint {self.name!r}: axis point")
        direction = unit_vector(self.direction)
        if direction is None:
            raise ValueError(f"joint {self.name!r}: axis direction must be a non-zero 3-vector")
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "direction", _frozen_array(direction, (3,)))
        for key in ("lower", "upper", "velocity"):
            object.__setattr__(self, key, float(getattr(self, key)))
        if not self.lower <= self.upper:
            raise ValueError(f"joint {self.name!r}: lower limit {self.lower} > upper {self.upper}")
        if not self.velocity > 0:
            raise ValueError(f"joint {self.name!r}: velocity limit must be > 0")

    @property
    def moment(self) -> np.ndarray:
        """Plücker moment ``m = a x n`` of the axis line (independent of the point chosen)."""
        return np.cross(self.point, self.direction)


def _frame_with_z(d: np.ndarray) -> np.ndarray:
    """A deterministic right-handed rotation whose third column is the unit vector ``d``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - d * (helper @ d)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial chain: ``joints`` in order from the base, and the end effector at q = 0.

    ``ee_point`` (3) is the end-effector point x_p, ``ee_direction`` (3, unit) the direction of
    its line L_p, ``ee_rotation`` (3x3) the end-effector frame at q = 0 (third column =
    ``ee_direction``; derived when not given). ``units`` records the SI units of the arrays,
    ``description`` free text (provenance of the numbers), ``source`` the file it came from.
    """

    name: str
    joints: tuple[Joint, ...]
    ee_point: np.ndarray
    ee_direction: np.ndarray
    ee_rotation: np.ndarray | None = None
    units: str = "m, rad, s"
    description: str = ""
    source: str = ""
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def cache(self) -> dict:
        """A memo of what is built from this model once (the generated kinematics kernels);
        not part of the model's value (left out of equality and repr)."""
        return self._cache

    def __post_init__(self) -> None:
        joints = tuple(self.joints)
        if not joints:
            raise ValueError("a robot model needs at least one joint")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "ee_point", _frozen_array(self.ee_point, (3,), "end-effector point"))
        d = unit_vector(self.ee_direction)
        if d is None:
            raise ValueError("end-effector direction must be a non-zero 3-vector")
        object.__setattr__(self, "ee_direction", _frozen_array(d, (3,)))
        if self.ee_rotation is None:
            rot = _frame_with_z(d)
        else:
            rot = np.array(self.ee_rotation, dtype=float)
            if rot.shape != (3, 3):
                raise ValueError("end-effector rotation must be 3x3")
            if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
                raise ValueError("end-effector rotation must be a proper rotation matrix")
            if not np.allclose(rot[:, 2], d, atol=1e-6):
                raise ValueError("end-effector rotation's third column must equal its direction")
            u, _, vt = np.linalg.svd(rot)  # re-orthonormalise typed-in decimals
            rot = u @ vt
        object.__setattr__(self, "ee_rotation", _frozen_array(rot, (3, 3)))

    @property
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""
        return len(self.joints)

    @cached_property
    def q_lower(self) -> np.ndarray:
        """Lower position limits (n,), read-only, in joint order: rad for revolute joints, m
        for prismatic ones; ``-inf`` where unlimited. Sign: ``q_j`` is the right-handed
        rotation angle about the joint's ``+direction`` (motor ``exp(-q_j/2 L_j)``, eq. 15)
        or the displacement along ``+direction``; ``q = 0`` is the configuration the joint
        lines and the end effector are given at."""
        return _frozen_array([j.lower for j in self.joints], (self.n,))

    @cached_property
    def q_upper(self) -> np.ndarray:
        """Upper position limits (n,), read-only, same units and sign as :attr:`q_lower`
        (``q_lower <= q <= q_upper``); ``+inf`` where unlimited."""
        return _frozen_array([j.upper for j in self.joints], (self.n,))

    @cached_property
    def qd_max(self) -> np.ndarray:
        """Speed limits (n,), read-only: symmetric, ``|qdot_j| <= qd_max_j`` (rad/s or m/s),
        positive; ``+inf`` where unlimited."""
        return _frozen_array([j.velocity for j in self.joints], (self.n,))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def revolute(self) -> np.ndarray:
        """Boolean mask of the revolute joints."""
        return np.array([j.type == "revolute" for j in self.joints])

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """True where every joint of ``q`` (..., n) lies inside its position limits."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.q_lower - tol) & (q <= self.q_upper + tol), axis=-1)
