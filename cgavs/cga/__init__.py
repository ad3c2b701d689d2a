"""cgavs.cga — Conformal Geometric Algebra G(4,1) over numpy (no other dependency).

Basis ``e1 e2 e3 e4 e5`` with ``e4² = +1``, ``e5² = -1``; ``einf = e4 + e5``,
``e0 = (e5 - e4)/2`` (``einf|e0 = -1``); ``I = e12345`` (``I² = -1``), ``Ie = e123``.
Operators: ``*`` geometric, ``^`` outer, ``|`` symmetric inner ("fat dot"), ``~`` reverse,
``M(X) = M X ~M``. Duals: ``A.dual() = A I^-1``, ``A.undual() = A I``; OPNS = dual(IPNS).
Full API and conventions table: docs/cga.md. Fast batched motor kernels: ``cgavs.cga.motors``.
"""

from __future__ import annotations

from . import entities as _entities
from ._alloc import tune_allocator
from ._tables import BLADE_INDEX, BLADES
from .entities import (
    CircleParams,
    PlaneHesse,
    Plucker,
    PointPairPoints,
    SphereParams,
    circle,
    circle_center_normal_radius,
    down,
    line,
    line_from_points,
    line_plucker,
    line_point,
    line_through,
    meet_planes,
    plane,
    plane_from_points,
    plane_normal_distance,
    point_pair,
    point_pair_points,
    point_weight,
    project_line_onto_plane,
    sphere,
    sphere_center_radius,
    sphere_from_points,
    up,
)
from .motors import (
    IDENTITY_MOTOR,
    MOTOR_BLADES,
    RigidTransform,
    apply_motor_to_lines,
    apply_motor_to_lines_cm,
    apply_motor_to_planes,
    apply_motor_to_planes_cm,
    apply_motor_to_points,
    apply_motor_to_points_cm,
    bivector_exp,
    line_motor,
    motor_array,
    motor_array_from_rt,
    motor_array_to_rt,
    motor_cumprod,
    motor_log,
    motor_multivector,
    motor_normalize,
    motor_product,
    motor_product_cm,
    motor_reverse,
)
from .multivector import Multivector, basis_blade
from .versors import (
    apply,
    exp_bivector,
    log_motor,
    motor_from_line,
    motor_from_rt,
    motor_to_rt,
    rotor,
    translator,
)

e1 = basis_blade("e1")
e2 = basis_blade("e2")
e3 = basis_blade("e3")
e4 = basis_blade("e4")
e5 = basis_blade("e5")
einf = _entities.einf  # e4 + e5
e0 = _entities.e0  # (e5 - e4) / 2
I = basis_blade("e12345")  # noqa: E741
Ie = basis_blade("e123")
# every module constant (these, the tables, IDENTITY_MOTOR) has read-only values: an in-place
# edit would change the algebra for every user (basis_blade returns read-only blades too)

__all__ = [
    "BLADES", "BLADE_INDEX", "Multivector", "basis_blade",
    "e1", "e2", "e3", "e4", "e5", "einf", "e0", "I", "Ie",
    "up", "down", "point_weight", "sphere", "sphere_from_points", "sphere_center_radius",
    "plane", "plane_from_points", "plane_normal_distance", "line", "line_through",
    "line_from_points", "line_plucker", "line_point", "point_pair", "point_pair_points",
    "circle", "circle_center_normal_radius", "meet_planes", "project_line_onto_plane",
    "translator", "rotor", "motor_from_line", "motor_from_rt", "motor_to_rt", "exp_bivector",
    "log_motor", "apply",
    "MOTOR_BLADES", "IDENTITY_MOTOR", "motor_array", "motor_multivector", "motor_product",
    "motor_reverse", "motor_normalize", "motor_cumprod", "apply_motor_to_points",
    "apply_motor_to_lines", "apply_motor_to_planes", "motor_array_from_rt", "motor_array_to_rt",
    "bivector_exp", "motor_log", "line_motor",
    "motor_product_cm", "apply_motor_to_points_cm", "apply_motor_to_lines_cm",
    "apply_motor_to_planes_cm",
    "tune_allocator",
    "Plucker", "PlaneHesse", "SphereParams", "CircleParams", "PointPairPoints", "RigidTransform",
]
