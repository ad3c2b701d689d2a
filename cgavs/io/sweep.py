"""``--sweep KEY=V1,V2,...`` of ``cgavs simulate``: parsing and checking the sweeps, the folder
name of each combination, and the attribution of a config error to the swept value that caused it.
"""

from __future__ import annotations

import contextlib
import itertools
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from cgavs.errors import ConfigError, InputError

if TYPE_CHECKING:
    from cgavs.io.simulate_config import SimConfig


def problem_text(exc: InputError) -> str:
    """The message of ``exc`` without its file and key."""
    key = getattr(exc, "key", "")
    return exc.message.removeprefix(f"{key}: ") if key else exc.message


def sweep_text(value: Any) -> str:
    """A ``--sweep`` value written as on the command line: ``abc``, ``10``, ``[0,0.5,1]``."""
    if isinstance(value, list):
        return "[" + ",".join(map(sweep_text, value)) + "]"
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    return str(value)


def _caused_by(exc: InputError, key: str, paths: dict[str, Path | None]) -> bool:
    """True when the swept ``key`` is the cause of ``exc``: an error in the file a swept path
    key (``robot``, ``reference.file``) names, or an error of the config (not of those files)
    at the key, inside it (``reference.position[0]``) or at a section holding it (an unknown
    section)."""
    where = None if exc.path is None else Path(exc.path)
    named = paths.get(key)
    if named is not None and where == named:
        return True
    if not isinstance(exc, ConfigError) or where in {p for p in paths.values() if p is not None}:
        return False
    return (exc.key == key or exc.key.startswith((key + ".", key + "["))
            or key.startswith(exc.key + "."))


@contextlib.contextmanager
def swept(sweep: Sequence[tuple[str, Any] | tuple[str, Any, str]], paths: dict[str, Path | None] | None = None
          ) -> Iterator[None]:
    """Re-raise an :class:`InputError` that a ``--sweep`` value caused with
    ``(from --sweep KEY=VALUE)`` appended: the file is fine, the command line is not.
    ``sweep``: ``(key, value)`` or ``(key, value, text)`` items; ``VALUE`` is the text as typed
    when given (``yes``, not the parsed ``true``), else :func:`sweep_text` of the value.
    ``paths``: the files swept keys name (``{"robot": cfg.robot_path}``)."""
    try:
        yield
    except InputError as exc:
        if getattr(exc, "from_sweep", False):
            raise
        hit = next((kv for kv in sweep if _caused_by(exc, kv[0], paths or {})), None)
        if hit is None:
            raise
        note = f"(from --sweep {hit[0]}={hit[2] if len(hit) > 2 else sweep_text(hit[1])})"
        noted = (ConfigError(exc.path, exc.key, f"{problem_text(exc)} {note}")
                 if isinstance(exc, ConfigError) else InputError(exc.path, f"{exc.message} {note}"))
        noted.from_sweep = True
        raise noted from None


def swept_config(cfg: SimConfig) -> contextlib.AbstractContextManager[None]:
    """:func:`swept` for the values of one config (also the robot and reference files)."""
    return swept(cfg.sweep, {"robot": cfg.robot_path, "reference.file": cfg.reference_path})


#: keys whose closed set of words includes ``off``, which YAML 1.1 reads as false (the config
#: reader takes false as ``off`` there too: :mod:`cgavs.io.simulate_config`)
OFF_KEYS = frozenset({"limits.velocity"})


@dataclass(frozen=True)
class Sweep:
    """One ``--sweep KEY=V1,V2,...``: the dotted key, its values (YAML scalars) and the text
    of each value as typed (what an error quotes: ``1e999``, not the parsed ``inf``)."""

    key: str
    values: tuple[Any, ...]
    texts: tuple[str, ...]

    def items(self) -> list[tuple[str, Any, str]]:
        """``(key, value, text)`` of each value: the overrides of :func:`load_config`."""
        return [(self.key, v, t) for v, t in zip(self.values, self.texts, strict=True)]


def parse_sweeps(specs: Sequence[str]) -> list[Sweep]:
    """``["controller.epsilon=10,50", ...]`` -> ``[Sweep("controller.epsilon", (10, 50),
    ("10", "50")), ...]``.

    Values are read as YAML scalars; ``;`` separates values instead of ``,`` when a value is
    itself a list (``initial_q=[0,0,0];[0,1,0]``). Refused (``InputError``; the command makes
    it a usage error): an empty value (``1,,2`` was read as ``1,2``), a value given twice
    (``10,1e1``: two runs, one folder), a key swept twice or inside another swept key (the
    later ``--sweep`` overrode the earlier one under both labels), and two runs whose folder
    names (:func:`sweep_label`) would be the same.
    """
    from cgavs.io.config import parse_yaml

    out = []
    for spec in specs:
        if "=" not in spec:
            raise InputError(None, f"--sweep {spec!r}: expected KEY=V1,V2,...")
        key, values = spec.split("=", 1)
        key = key.strip()
        parts = values.split(";") if ";" in values else values.split(",")
        texts = tuple(v.strip() for v in parts)
        if not key or not any(texts):
            raise InputError(None, f"--sweep {spec!r}: expected KEY=V1,V2,...")
        if not all(texts):
            raise InputError(None, f"--sweep {key}: empty value at position "
                                   f"{texts.index('') + 1} in {values.strip()!r}")
        try:
            vals = tuple(parse_yaml(t) for t in texts)
        except yaml.YAMLError:
            raise InputError(None, f"--sweep {spec!r}: values must be YAML scalars") from None
        if key in OFF_KEYS:  # YAML 1.1 reads a bare 'off' as false (the run folder 'velocity=False')
            vals = tuple("off" if v is False else v for v in vals)
        sweep = Sweep(key, vals, texts)
        _check_repeats(sweep)
        out.append(sweep)
    _check_keys(out)
    _check_labels(out)
    return out


def _same_value(a: Any, b: Any) -> bool:
    """``a == b`` for swept values, with ``true`` not equal to ``1`` (Python's ``True == 1``)
    and lists compared item by item (``[0,0]`` and ``[0.0,0]`` are the same)."""
    if isinstance(a, list) or isinstance(b, list):
        return isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and \
            all(map(_same_value, a, b))
    return isinstance(a, bool) == isinstance(b, bool) and a == b


def _check_repeats(sweep: Sweep) -> None:
    """An ``InputError`` for a value of ``sweep`` given twice (compared parsed: ``10`` and
    ``1e1`` are one value); the message quotes both texts when they differ."""
    for j, (v, text) in enumerate(zip(sweep.values, sweep.texts, strict=True)):
        i = next((i for i in range(j) if _same_value(sweep.values[i], v)), None)
        if i is not None:
            first = sweep.texts[i]
            both = "" if first == text else f" (as {first} and {text})"
            raise InputError(None, f"--sweep {sweep.key}: value {first} given twice{both}")


def _check_keys(sweeps: Sequence[Sweep]) -> None:
    """An ``InputError`` for a key swept twice, or inside a swept section (``controller`` and
    ``controller.epsilon``): the later value would silently override the earlier one."""
    for j, b in enumerate(sweeps):
        for a in sweeps[:j]:
            if a.key == b.key:
                raise InputError(None, f"--sweep: {a.key} is swept twice")
            outer, inner = sorted((a.key, b.key), key=len)
            if inner.startswith((outer + ".", outer + "[")):
                raise InputError(None, f"--sweep: {inner} is swept twice (also as part of "
                                       f"{outer})")


def _check_labels(sweeps: Sequence[Sweep]) -> None:
    """An ``InputError`` when two combinations would get one folder name (``a/x.yaml`` and
    ``a-x.yaml`` are both ``robot=a-x.yaml``): the second could not be written."""
    seen: dict[str, tuple[tuple[str, Any, str], ...]] = {}
    for combo in itertools.product(*[sw.items() for sw in sweeps]):
        label = sweep_label(combo)
        if label in seen:
            def typed(c: Sequence[tuple[str, Any, str]]) -> str:
                return " ".join(f"{k}={t}" for k, _, t in c)

            raise InputError(None, f"--sweep: runs {typed(seen[label])} and {typed(combo)} would "
                                   f"share the folder {label!r}")
        seen[label] = combo


def sweep_label(items: Sequence[tuple[str, Any, str]]) -> str:
    """Folder name of one sweep combination: ``epsilon=10_K=3``, ``initial_q=0,0.5,1`` (from
    the parsed values: ``1e1`` names the folder ``epsilon=10.0``)."""
    def text(v: Any) -> str:
        return ",".join(map(text, v)) if isinstance(v, list) else str(v)

    label = "_".join(f"{k.split('.')[-1]}={text(v)}" for k, v, *_ in items)
    return "".join(ch if ch.isalnum() or ch in "=._-," else "-" for ch in label)
