"""Loading and validating YAML configuration files with one-line errors.

A schema is a plain dict ``key -> Field``; nested sections are dicts too. Unknown keys
and wrong types raise :class:`cgavs.errors.ConfigError` naming the file and the dotted key.

    schema = {"threshold": Field(float, 0.5), "hsv": {"lower": Field(list, [0, 0, 0])}}
    cfg = validate(load_yaml(path), schema, path)
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from cgavs.errors import ConfigError, InputError

_MISSING = object()


@dataclass(frozen=True)
class Field:
    """One key: its type (``float`` accepts ints, not NaN, infinities or ints beyond the float
    range such as ``10**400``; ``bool`` is never a number), default, an optional check
    returning an error message or ``None``, and whether it is required."""

    type: type | tuple[type, ...]
    default: Any = None
    check: Callable[[Any], str | None] | None = None
    required: bool = False
    doc: str = ""


#: libyaml's parser under PyYAML's safe constructor when PyYAML was built with it (~10x faster
#: on a calibration file), else the pure-Python one; both accept the same documents.
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SAFE_LOADER):
    """PyYAML's safe loader, except that a key given twice in one mapping is an error (plain
    PyYAML keeps the last value silently, so an edited config can ignore the line you see)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: let PyYAML report it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads a number in exponent form as a number only with a dot and a signed
# exponent (1.0e-3); 1e-3, 2E5 and 1.5e3 were strings, and "dt: expected a number, got '1e-3'"
# then blamed a value that reads as a number everywhere else (YAML 1.2, JSON, Python).
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_yaml(path: str | os.PathLike[str]) -> Any:
    """Parse a YAML file; missing, unreadable or malformed files, and a key given twice in one
    mapping, raise ``InputError``."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    if p.is_dir():
        raise InputError(p, "is a folder, expected a YAML file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read: {exc}") from None
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(p, f"invalid YAML{where}: {problem}") from None


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the reader of :func:`load_yaml` (``1e-3`` is a number); a
    ``yaml.YAMLError`` propagates."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def _type_ok(value: Any, typ: type | tuple[type, ...]) -> bool:
    types = typ if isinstance(typ, tuple) else (typ,)
    if isinstance(value, bool):
        return bool in types
    if float in types and isinstance(value, int):
        return True
    return isinstance(value, types)


def _type_name(typ: type | tuple[type, ...]) -> str:
    types = typ if isinstance(typ, tuple) else (typ,)
    names = {float: "a number", int: "an integer", str: "a string", bool: "true/false",
             list: "a list", dict: "a mapping", type(None): "null"}
    return " or ".join(names.get(t, t.__name__) for t in types)


def number_text(value: Any) -> str:
    """``repr(value)`` for a message, except that an integer of more than 20 digits (one a
    float cannot hold, ``10**400``) is described by its length, not printed in full."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 20:
        return f"an integer of {len(str(abs(value)))} digits"
    return repr(value)


def finite_number(value: Any) -> bool:
    """True for an int or float (not a bool) that is a finite float: not NaN, not an
    infinity, and not an integer too large for a float (``10**400``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond the float range
        return False


def validate(data: Any, schema: dict, path: str | os.PathLike[str] | None, prefix: str = "") -> dict:
    """Check ``data`` against ``schema``; return a new dict with defaults filled in."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, prefix.rstrip(".") or "top level",
                          f"expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - set(schema))
    if unknown:
        known = ", ".join(sorted(schema))
        raise ConfigError(path, prefix + unknown[0], f"unknown key (known keys: {known})")
    out: dict = {}
    for key, spec in schema.items():
        dotted = prefix + key
        if isinstance(spec, dict):
            out[key] = validate(data.get(key), spec, path, dotted + ".")
            continue
        value = data.get(key, _MISSING)
        if value is _MISSING:
            if spec.required:
                raise ConfigError(path, dotted, "missing required key")
            out[key] = spec.default
            continue
        if not _type_ok(value, spec.type):
            raise ConfigError(path, dotted, f"expected {_type_name(spec.type)}, got {value!r}")
        if isinstance(value, int) and not isinstance(value, bool) and spec.type is float:
            try:
                value = float(value)
            except OverflowError:  # 10**400: a finite int, but beyond any float
                raise ConfigError(path, dotted, "expected a finite number, got "
                                                f"{number_text(value)}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(path, dotted, f"expected a finite number, got {value}")
        if spec.check is not None:
            problem = spec.check(value)
            if problem:
                raise ConfigError(path, dotted, problem)
        out[key] = value
    return out
