"""URDF serial chains converted to joint-axis models (parsed with ``xml.etree``).

The chain runs from ``base_link`` (default: the tree's root) to ``tip_link`` (default: the
only leaf; an error when the tree branches). Each joint's frame relative to its parent link is
``origin`` (``xyz``, and ``rpy`` as fixed-axis roll-pitch-yaw, ``R = Rz(y) Ry(p) Rx(r)``); a
``revolute``/``continuous`` joint turns about its ``axis`` (joint frame, default ``1 0 0``) and a
``prismatic`` one slides along it, with the child link frame = joint frame moved by q; a
``fixed`` joint only composes its origin. At q = 0 a moving joint's axis line passes through
its joint-frame origin with direction ``R_joint @ axis``, both in the base link's frame
(eq. 20's ``L_j``). ``continuous`` joints have no position limits. ``floating``/``planar``
joints and ``mimic`` couplings are rejected.

The end effector is the tip link's frame: its origin is ``x_p``, its z axis the line ``L_p``
and its orientation ``R_0``.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from cgavs.errors import InputError
from cgavs.robot.frames import clean, homogeneous, rpy_matrix
from cgavs.robot.model import Joint, RobotModel, unit_vector


@dataclass(frozen=True)
class _UJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float


def _floats(text: str | None, count: int, default: tuple[float, ...], where: str,
            source: str | None) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise InputError(source, f"{where}: expected {count} finite numbers, got {text!r}") from None
    if len(values) != count or not np.all(np.isfinite(values)):
        raise InputError(source, f"{where}: expected {count} finite numbers, got {text!r}")
    return np.array(values)


def _attr_float(el: ET.Element | None, key: str, default: float, where: str,
                source: str | None) -> float:
    if el is None or el.get(key) is None:
        return default
    try:
        value = float(el.get(key))  # type: ignore[arg-type]
    except ValueError:
        raise InputError(source, f"{where}: {key} is not a number: {el.get(key)!r}") from None
    if np.isnan(value):
        raise InputError(source, f"{where}: {key} is not a number: {el.get(key)!r}")
    return value


def _parse_joint(el: ET.Element, source: str | None) -> _UJoint:
    name = el.get("name") or "?"
    jtype = el.get("type") or ""
    where = f"joint {name!r}"
    if jtype not in ("revolute", "continuous", "prismatic", "fixed"):
        raise InputError(source, f"{where}: joint type {jtype!r} is not supported "
                         "(revolute, continuous, prismatic, fixed)")
    if el.find("mimic") is not None:
        raise InputError(source, f"{where}: mimic joints are not supported")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise InputError(source, f"{where}: needs <parent link=...> and <child link=...>")
    org = el.find("origin")
    xyz = _floats(None if org is None else org.get("xyz"), 3, (0, 0, 0), f"{where} origin xyz",
                  source)
    rpy = _floats(None if org is None else org.get("rpy"), 3, (0, 0, 0), f"{where} origin rpy",
                  source)
    ax = el.find("axis")
    axis = _floats(None if ax is None else ax.get("xyz"), 3, (1, 0, 0), f"{where} axis",
                   source)
    unit = unit_vector(axis)  # 1e300 components: scaled first, no overflow warning
    if jtype != "fixed" and unit is None:
        raise InputError(source, f"{where}: axis has zero length")
    lim = el.find("limit")
    if jtype in ("revolute", "prismatic") and lim is None:
        raise InputError(source, f"{where}: a {jtype} joint needs a <limit> element")
    inf = float("inf")
    lower = _attr_float(lim, "lower", 0.0 if jtype != "continuous" else -inf, where, source)
    upper = _attr_float(lim, "upper", 0.0 if jtype != "continuous" else inf, where, source)
    if jtype == "continuous":
        lower, upper = -inf, inf
    if lower > upper:
        raise InputError(source, f"{where}: limit lower {lower:g} is above upper {upper:g}")
    velocity = _attr_float(lim, "velocity", inf, where, source)
    if velocity < 0:
        raise InputError(source, f"{where}: limit velocity {velocity:g} is negative")
    if velocity == 0:  # CAD exporters write velocity="0" for "not given": no speed limit
        velocity = inf
    return _UJoint(name, jtype, parent.get("link"), child.get("link"),  # type: ignore[arg-type]
                   homogeneous(rpy_matrix(*rpy), xyz), axis if unit is None else unit,
                   lower, upper, velocity)


def model_from_urdf_string(text: str, base_link: str | None = None, tip_link: str | None = None,
                           source: str | os.PathLike[str] | None = None,
                           name: str | None = None) -> RobotModel:
    """Joint-axis model of the URDF chain ``base_link`` -> ``tip_link`` in ``text``."""
    src = None if source is None else str(source)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(src, f"invalid URDF XML: {exc}") from None
    if root.tag != "robot":
        raise InputError(src, f"not a URDF file: root element is <{root.tag}>, expected <robot>")
    links = [el.get("name") for el in root.findall("link")]
    joints = [_parse_joint(el, src) for el in root.findall("joint")]
    by_child = {}
    for j in joints:
        if j.child in by_child:
            raise InputError(src, f"link {j.child!r} has two parent joints")
        by_child[j.child] = j
    parents = {j.parent for j in joints}
    all_links = set(links) | parents | set(by_child)
    roots = sorted(all_links - set(by_child))
    if base_link is None:
        if len(roots) != 1:
            raise InputError(src, f"cannot tell the base link (roots: {roots}); "
                             "choose one with base_link (--base-link)")
        base_link = roots[0]
    if tip_link is None:
        leaves = sorted(all_links - parents)
        if len(leaves) != 1:
            raise InputError(src, f"the tree has several leaf links {leaves}; "
                             "choose one with tip_link (--tip-link)")
        tip_link = leaves[0]
    for label, link in (("base", base_link), ("tip", tip_link)):
        if link not in all_links:
            raise InputError(src, f"{label} link {link!r} is not in the URDF")
    chain: list[_UJoint] = []
    link = tip_link
    while link != base_link:
        j = by_child.get(link)
        if j is None:
            raise InputError(src, f"tip link {tip_link!r} is not below base link {base_link!r}")
        chain.append(j)
        link = j.parent
    chain.reverse()
    try:  # the checks of Joint and RobotModel (a ValueError there is a bad file, not a bug)
        return _chain_model(chain, src, name or root.get("name") or "robot", base_link, tip_link)
    except ValueError as exc:
        raise InputError(src, str(exc)) from None


def _chain_model(chain: list[_UJoint], src: str | None, name: str, base_link: str,
                 tip_link: str) -> RobotModel:
    """The joint-axis model of the joints ``chain`` (base to tip) of a URDF."""
    T = np.eye(4)
    out: list[Joint] = []
    for j in chain:
        T = T @ j.origin  # joint frame at q = 0 (the child frame when q = 0)
        if j.type != "fixed":
            out.append(Joint(
                name=j.name, type="prismatic" if j.type == "prismatic" else "revolute",
                point=clean(T[:3, 3]), direction=clean(T[:3, :3] @ j.axis),
                lower=j.lower, upper=j.upper, velocity=j.velocity))
    if not out:
        raise InputError(src, f"no moving joint between {base_link!r} and {tip_link!r}")
    return RobotModel(name=name, joints=tuple(out),
                      ee_point=clean(T[:3, 3]), ee_direction=clean(T[:3, 2]),
                      ee_rotation=clean(T[:3, :3]),
                      description=f"URDF chain {base_link} -> {tip_link}", source=src or "")
