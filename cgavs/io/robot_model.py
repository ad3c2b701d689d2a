"""Reading robot model files: the joint-axis YAML, DH tables as YAML, and URDF.

It lives in :mod:`cgavs.io` so that :mod:`cgavs.robot` stays pure (no file I/O); it validates
with :mod:`cgavs.io.config` so that every mistake is one line naming the file and the dotted key
(``joints[2].axis.direction: axis has zero length``).

Joint-axis YAML (the paper's form, eq. 20)::

    name: panda
    description: free text (where the numbers come from)
    units: {length: m, angle: rad}         # or mm / deg; converted to m and rad on load
    joints:
      - name: joint1
        type: revolute                     # revolute | prismatic
        axis: {point: [0, 0, 0.333], direction: [0, 0, 1]}   # the line L_j at q = 0
        limits: {lower: -2.8973, upper: 2.8973, velocity: 2.175}
    end_effector:
      point: [0.088, 0, 0.926]             # x_p at q = 0
      direction: [0, 0, -1]                # direction of the line L_p at q = 0
      rotation: [[1, 0, 0], [0, -1, 0], [0, 0, -1]]   # optional frame; 3rd column = direction

DH YAML: the same ``name``/``description``/``units`` plus ``dh:`` instead of ``joints``::

    dh:
      convention: modified                 # standard | modified (Craig)
      joints:
        - {a: 0, d: 0.333, alpha: 0, theta: 0, type: revolute, name: joint1,
           limits: {lower: -2.8973, upper: 2.8973, velocity: 2.175}}
      tool: {a: 0, d: 0.107, alpha: 0, theta: 0}     # optional fixed last link (same convention)
      base: {translation: [0, 0, 0], rotation: [[1,0,0],[0,1,0],[0,0,1]]}   # optional

URDF (``.urdf`` or ``.xml``): see :mod:`cgavs.robot.urdf`; ``base_link``/``tip_link`` choose the
chain.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from cgavs.errors import ConfigError, InputError
from cgavs.io.config import Field, finite_number, load_yaml, validate
from cgavs.robot.dh import CONVENTIONS, DHRow, dh_link, model_from_dh
from cgavs.robot.frames import homogeneous
from cgavs.robot.model import RobotModel, unit_vector
from cgavs.robot.urdf import model_from_urdf_string

_LENGTH = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_ANGLE = {"rad": 1.0, "deg": math.pi / 180.0}


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _vec3(v: Any) -> str | None:
    if not (isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)):
        return f"expected a list of 3 numbers, got {v!r}"
    if not all(finite_number(x) for x in v):  # also 10**400, beyond the float range
        return "values must be finite"
    return None


def _nonzero3(v: Any) -> str | None:
    problem = _vec3(v)
    if problem:
        return problem
    if unit_vector(v) is None:  # no squares of the values: 1e300 is a direction too
        return "axis has zero length"
    return None


def _mat3(v: Any) -> str | None:
    if not (isinstance(v, list) and len(v) == 3 and all(_vec3(r) is None for r in v)):
        return f"expected a 3x3 list of numbers, got {v!r}"
    R = np.array(v, dtype=float)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        return "not a rotation matrix (orthonormal, determinant +1, to 1e-6)"
    return None


def _one_of(*options: str):
    def check(v: Any) -> str | None:
        return None if v in options else f"must be one of {', '.join(options)}, got {v!r}"
    return check


def _num_or_inf(v: Any) -> str | None:
    return None if _is_num(v) and not math.isnan(v) else f"expected a number, got {v!r}"


_LIMITS = {
    "lower": Field(float, -math.inf, _num_or_inf, doc="lower position limit (rad or length)"),
    "upper": Field(float, math.inf, _num_or_inf, doc="upper position limit"),
    "velocity": Field(float, math.inf,
                      lambda v: None if v > 0 else "must be > 0", doc="speed limit per second"),
}
_UNITS = {
    "length": Field(str, "m", _one_of(*_LENGTH), doc="unit of lengths in this file"),
    "angle": Field(str, "rad", _one_of(*_ANGLE), doc="unit of angles in this file"),
}
_TOP = {
    "name": Field(str, required=True, doc="model name"),
    "description": Field(str, "", doc="provenance of the numbers"),
    "units": _UNITS,
}
_JOINT = {
    "name": Field(str, "", doc="joint name"),
    "type": Field(str, "revolute", _one_of("revolute", "prismatic")),
    "axis": {
        "point": Field(list, required=True, check=_vec3, doc="a point of the axis at q = 0"),
        "direction": Field(list, required=True, check=_nonzero3, doc="axis direction"),
    },
    "limits": _LIMITS,
}
_EE = {
    "point": Field(list, required=True, check=_vec3, doc="end-effector point at q = 0"),
    "direction": Field(list, required=True, check=_nonzero3, doc="its line's direction"),
    "rotation": Field((list, type(None)), None, lambda v: None if v is None else _mat3(v)),
}
_DH_JOINT = {
    "name": Field(str, ""),
    "type": Field(str, "revolute", _one_of("revolute", "prismatic")),
    "a": Field(float, 0.0, _num_or_inf), "d": Field(float, 0.0, _num_or_inf),
    "alpha": Field(float, 0.0, _num_or_inf), "theta": Field(float, 0.0, _num_or_inf),
    "limits": _LIMITS,
}
_DH_TOOL = {"a": Field(float, 0.0), "d": Field(float, 0.0), "alpha": Field(float, 0.0),
            "theta": Field(float, 0.0)}
_BASE = {"translation": Field(list, [0, 0, 0], _vec3),
         "rotation": Field(list, [[1, 0, 0], [0, 1, 0], [0, 0, 1]], _mat3)}


def _scale_limits(lim: dict, prismatic: bool, length: float, angle: float) -> dict:
    s = length if prismatic else angle
    return {"lower": lim["lower"] * s, "upper": lim["upper"] * s, "velocity": lim["velocity"] * s}


def _joint_list(data: dict, key: str, path: str) -> list:
    joints = data.get(key)
    if not isinstance(joints, list) or not joints:
        raise ConfigError(path, key, "expected a non-empty list of joints")
    return joints


def model_from_dict(data: Any, path: str | os.PathLike[str] | None = None) -> RobotModel:
    """Validate a parsed joint-axis or DH YAML document and build the model."""
    src = "" if path is None else str(path)
    if not isinstance(data, dict):
        raise ConfigError(path, "top level", "expected a mapping")
    if "dh" in data and "joints" in data:
        raise ConfigError(path, "dh", "give either 'joints' (axis form) or 'dh', not both")
    kind = "dh" if "dh" in data else "axes"
    schema = dict(_TOP)
    if kind == "dh":
        schema["dh"] = Field(dict, required=True)
    else:
        schema["joints"] = Field(list, required=True)
        schema["end_effector"] = Field(dict, required=True)
    top = validate(data, schema, path)
    length = _LENGTH[top["units"]["length"]]
    angle = _ANGLE[top["units"]["angle"]]
    if kind == "dh":
        return _dh_model(top, path, length, angle)
    joints_data = _joint_list(top, "joints", src)
    from cgavs.robot.model import Joint

    joints = []
    for i, jd in enumerate(joints_data):
        key = f"joints[{i}]"
        j = validate(jd, _JOINT, path, key + ".")
        lim = _scale_limits(j["limits"], j["type"] == "prismatic", length, angle)
        if not lim["lower"] <= lim["upper"]:
            raise ConfigError(path, key + ".limits", "lower limit is above the upper limit")
        joints.append(Joint(name=j["name"] or f"joint{i + 1}", type=j["type"],
                            point=np.array(j["axis"]["point"], float) * length,
                            direction=np.array(j["axis"]["direction"], float), **lim))
    _unique_names([j.name for j in joints], path, "joints")
    ee = validate(top["end_effector"], _EE, path, "end_effector.")
    try:
        return RobotModel(name=top["name"], joints=tuple(joints),
                          ee_point=np.array(ee["point"], float) * length,
                          ee_direction=np.array(ee["direction"], float),
                          ee_rotation=ee["rotation"], description=top["description"],
                          source=src)
    except ValueError as exc:
        raise ConfigError(path, "end_effector", str(exc)) from None


def _unique_names(names: list[str], path: Any, key: str) -> None:
    """Joint names must differ: ``--q-file`` columns and the plots are looked up by name."""
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            raise ConfigError(path, f"{key}[{i}].name",
                              f"duplicate joint name {name!r} (also {key}[{seen[name]}])")
        seen[name] = i


def _dh_model(top: dict, path: Any, length: float, angle: float) -> RobotModel:
    dh = validate(top["dh"], {
        "convention": Field(str, required=True, check=_one_of(*CONVENTIONS)),
        "joints": Field(list, required=True),
        "tool": Field((dict, type(None)), None),
        "base": Field((dict, type(None)), None),
    }, path, "dh.")
    rows = []
    for i, jd in enumerate(_joint_list(dh, "joints", str(path))):
        key = f"dh.joints[{i}]"
        j = validate(jd, _DH_JOINT, path, key + ".")
        lim = _scale_limits(j["limits"], j["type"] == "prismatic", length, angle)
        if not lim["lower"] <= lim["upper"]:
            raise ConfigError(path, key + ".limits", "lower limit is above the upper limit")
        rows.append(DHRow(a=j["a"] * length, d=j["d"] * length, alpha=j["alpha"] * angle,
                          theta=j["theta"] * angle, type=j["type"],
                          name=j["name"] or f"joint{i + 1}", **lim))
    _unique_names([r.name for r in rows], path, "dh.joints")
    tool = None
    if dh["tool"] is not None:
        t = validate(dh["tool"], _DH_TOOL, path, "dh.tool.")
        tool = dh_link(DHRow(a=t["a"] * length, d=t["d"] * length, alpha=t["alpha"] * angle,
                             theta=t["theta"] * angle), dh["convention"])
    base = None
    if dh["base"] is not None:
        b = validate(dh["base"], _BASE, path, "dh.base.")
        base = homogeneous(np.array(b["rotation"], float),
                           np.array(b["translation"], float) * length)
    try:  # numbers so large that the chain overflows: a bad file (one line), not a warning
        with np.errstate(over="ignore", invalid="ignore"):
            return model_from_dh(top["name"], rows, dh["convention"], base=base, tool=tool,
                                 description=top["description"], source=str(path or ""))
    except ValueError as exc:
        raise ConfigError(path, "dh", str(exc)) from None


def load_model(path: str | os.PathLike[str], base_link: str | None = None,
               tip_link: str | None = None) -> RobotModel:
    """Load a robot model: joint-axis YAML, DH YAML (``dh:`` key) or URDF (``.urdf``/``.xml``).

    Errors (missing file, bad YAML, unknown key, wrong type, zero-length axis, a URDF that is
    not a chain) raise :class:`cgavs.errors.InputError`/``ConfigError`` with one line naming
    the file and the key.
    """
    p = Path(path)
    if p.suffix.lower() in (".urdf", ".xml"):
        if not p.is_file():
            raise InputError(p, "no such file")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(p, f"cannot read: {exc}") from None
        return model_from_urdf_string(text, base_link, tip_link, source=p, name=None)
    if base_link is not None or tip_link is not None:
        raise InputError(p, "base_link/tip_link apply to URDF files only")
    return model_from_dict(load_yaml(p), p)


def model_to_dict(model: RobotModel) -> dict:
    """The joint-axis YAML document of ``model`` (metres, radians): what an imported DH table
    or URDF chain converts to; ``model_from_dict(model_to_dict(m))`` reproduces ``m``."""
    def limits(j) -> dict:
        out = {}
        for key in ("lower", "upper", "velocity"):
            v = getattr(j, key)
            if math.isfinite(v):
                out[key] = float(v)
        return out

    joints = []
    for j in model.joints:
        jd: dict = {"name": j.name, "type": j.type,
                    "axis": {"point": [float(x) for x in j.point],
                             "direction": [float(x) for x in j.direction]}}
        lim = limits(j)
        if lim:
            jd["limits"] = lim
        joints.append(jd)
    return {
        "name": model.name,
        "description": model.description or f"converted from {model.source or 'a model'}",
        "units": {"length": "m", "angle": "rad"},
        "joints": joints,
        "end_effector": {"point": [float(x) for x in model.ee_point],
                         "direction": [float(x) for x in model.ee_direction],
                         "rotation": [[float(x) for x in r] for r in model.ee_rotation]},
    }


def model_to_yaml(model: RobotModel) -> str:
    """:func:`model_to_dict` as YAML text (lists of numbers in flow style)."""
    import yaml

    class _Dumper(yaml.SafeDumper):
        pass

    def _list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
        flow = all(isinstance(v, (int, float, list)) for v in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)

    _Dumper.add_representer(list, _list)
    return yaml.dump(model_to_dict(model), Dumper=_Dumper, sort_keys=False, width=100)
