"""Small helpers for the one-line messages of the commands."""

from __future__ import annotations


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``"1 pair"``, ``"3 pairs"``: ``n`` and the noun in the matching number (``plural``
    defaults to ``noun + "s"``)."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


def output_name(path: object) -> str:
    """How a message names an output: ``"stdout"`` for ``-``, else the path."""
    return "stdout" if str(path) == "-" else str(path)


def input_name(path: object) -> str:
    """How a message names an input: ``"stdin"`` for ``-``, else the path."""
    return "stdin" if str(path) == "-" else str(path)


def exception_text(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (its first line: OpenCV's and other
    libraries' messages span several), or ``Type`` when it has no message."""
    first = (str(exc).strip().splitlines() or [""])[0].strip()
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type name when it has none)."""
    return (str(exc).splitlines() or [type(exc).__name__])[0]
