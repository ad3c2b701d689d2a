"""Safe arithmetic expressions of time ``t`` for references written in a YAML config.

``compile_expression("-0.3 + 0.1*cos(2*t)")`` returns a function of a numpy array ``t``.
The text is parsed with :mod:`ast` and only a whitelist of nodes is accepted: numbers,
the names ``t, pi, e, tau``, the operators ``+ - * / ** %`` (unary ``+ -`` too) and calls
of the functions in :data:`FUNCTIONS` with positional arguments. Anything else (attribute
access, subscripts, strings, lambdas, comprehensions, keyword arguments, unknown names)
raises :class:`ExpressionError`; nothing is ever passed to ``eval``. The tree is walked once
per evaluation on whole arrays, so a reference is computed for every sample at once.
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable

import numpy as np

#: Functions an expression may call, with their number of arguments.
FUNCTIONS: dict[str, tuple[Callable[..., np.ndarray], int]] = {
    "sin": (np.sin, 1), "cos": (np.cos, 1), "tan": (np.tan, 1),
    "asin": (np.arcsin, 1), "acos": (np.arccos, 1), "atan": (np.arctan, 1),
    "atan2": (np.arctan2, 2), "sinh": (np.sinh, 1), "cosh": (np.cosh, 1),
    "tanh": (np.tanh, 1), "exp": (np.exp, 1), "log": (np.log, 1), "sqrt": (np.sqrt, 1),
    "abs": (np.abs, 1), "sign": (np.sign, 1), "floor": (np.floor, 1), "ceil": (np.ceil, 1),
    "min": (np.minimum, 2), "max": (np.maximum, 2),
    "step": (lambda x: np.heaviside(x, 1.0), 1),
}
#: Constants an expression may name (besides ``t``).
CONSTANTS: dict[str, float] = {"pi": float(np.pi), "e": float(np.e), "tau": float(2 * np.pi)}

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod}
_UNOPS = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_MAX_LENGTH = 1000
_MAX_NODES = 300


class ExpressionError(ValueError):
    """An expression that does not parse or uses something outside the whitelist."""


def _as_float(value: int | float) -> float:
    """``float(value)``; an integer beyond the float range (``10**400``) is an
    :class:`ExpressionError` (not ``OverflowError``)."""
    try:
        return float(value)
    except OverflowError:
        raise ExpressionError(f"the number of {len(str(abs(value)))} digits is beyond the "
                              "float range (about 1.8e308)") from None


def _check(node: ast.AST) -> None:
    if isinstance(node, ast.Expression):
        _check(node.body)
    elif isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ExpressionError(f"only numbers are allowed, not {node.value!r}")
        _as_float(node.value)
    elif isinstance(node, ast.Name):
        if node.id != "t" and node.id not in CONSTANTS:
            raise ExpressionError(f"unknown name {node.id!r} (allowed: t, "
                                  f"{', '.join(CONSTANTS)} and functions {', '.join(FUNCTIONS)})")
    elif isinstance(node, ast.BinOp):
        if type(node.op) not in _BINOPS:
            raise ExpressionError(f"operator {type(node.op).__name__} is not allowed")
        _check(node.left)
        _check(node.right)
    elif isinstance(node, ast.UnaryOp):
        if type(node.op) not in _UNOPS:
            raise ExpressionError(f"operator {type(node.op).__name__} is not allowed")
        _check(node.operand)
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(f"function {name!r} is not allowed "
                                  f"(allowed: {', '.join(FUNCTIONS)})")
        if node.keywords:
            raise ExpressionError(f"{node.func.id}() takes no keyword arguments")
        nargs = FUNCTIONS[node.func.id][1]
        if len(node.args) != nargs:
            raise ExpressionError(f"{node.func.id}() takes {nargs} argument(s), "
                                  f"got {len(node.args)}")
        for a in node.args:
            if isinstance(a, ast.Starred):
                raise ExpressionError("starred arguments are not allowed")
            _check(a)
    else:
        raise ExpressionError(f"{type(node).__name__} is not allowed in an expression")


def _evaluate(node: ast.AST, t: np.ndarray) -> np.ndarray | float:
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return t if node.id == "t" else CONSTANTS[node.id]
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](np.asarray(_evaluate(node.left, t), dtype=float),
                                      _evaluate(node.right, t))
    if isinstance(node, ast.UnaryOp):
        return _UNOPS[type(node.op)](_evaluate(node.operand, t))
    assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    return FUNCTIONS[node.func.id][0](*(_evaluate(a, t) for a in node.args))


def compile_expression(text: str | int | float) -> Callable[[np.ndarray], np.ndarray]:
    """Parse ``text`` (or take a plain number) into ``f(t) -> array`` shaped like ``t``.

    Raises :class:`ExpressionError` for a syntax error or anything outside the whitelist.
    Values are not checked here (a ``log`` of a negative number gives NaN): callers check
    that the result is finite on the times they use.
    """
    if isinstance(text, bool):
        raise ExpressionError(f"expected a number or an expression of t, got {text!r}")
    if isinstance(text, (int, float)):
        value = _as_float(text)
        return lambda t: np.full(np.shape(t), value)
    if not isinstance(text, str):
        raise ExpressionError(f"expected a number or an expression of t, got {text!r}")
    if len(text) > _MAX_LENGTH:
        raise ExpressionError(f"expression longer than {_MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"syntax error in {text!r}: {exc.msg}") from None
    if sum(1 for _ in ast.walk(tree)) > _MAX_NODES:
        raise ExpressionError(f"expression has more than {_MAX_NODES} parts")
    _check(tree)
    body = tree.body

    def f(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):
            out = _evaluate(body, t)
        return np.broadcast_to(np.asarray(out, dtype=float), t.shape).copy()

    return f
