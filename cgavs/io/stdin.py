"""``-`` as an input file: standard input, read whole.

The results readers (``triangulate -``, ``evaluate -``) and ``kinematics --q-file -`` take
``-`` for stdin, as the outputs take it for stdout (:func:`cgavs.io.atomic.atomic_open`). A
results file is read into memory anyway, so stdin is read to its end first: the readers then
tell its format by its content (:func:`cgavs.io.results.sniff_bytes`) and MCAP, which its
reader seeks through, is read from the bytes. Messages name it ``stdin`` (:func:`cgavs.text.input_name`).
"""

from __future__ import annotations

import os
import sys

from cgavs.errors import InputError

#: The path that names standard input.
STDIN = "-"
#: How messages name standard input.
STDIN_NAME = "stdin"


def is_stdin(path: str | os.PathLike[str] | None) -> bool:
    """True when ``path`` is ``-`` (standard input)."""
    return path is not None and str(path) == STDIN


#: How a command's ``-`` input is piped, for the message when stdin is a terminal (before,
#: ``evaluate -`` suggested triangulate's pipeline).
PIPE_EXAMPLES = {
    "triangulate": "cgavs estimate ... -o - | cgavs triangulate - --calib ...",
    "evaluate": "cgavs estimate ... -o - | cgavs evaluate - TRUTH",
    "kinematics": "printf '0.1,0.2\\n' | cgavs kinematics MODEL --q-file -",
}


def read_stdin_bytes(what: str = "a results file", example: str | None = PIPE_EXAMPLES["triangulate"]
                     ) -> bytes:
    """All of standard input, as bytes (a text stream without ``buffer`` is encoded as UTF-8).
    An empty input, a closed stdin, a read error or a terminal (nothing piped in: the read would
    wait for end-of-file) is an :class:`InputError` naming ``stdin``; the terminal's message
    says it is not ``what`` and how to pipe one (``example``, :data:`PIPE_EXAMPLES`)."""
    stream = sys.stdin
    if stream is None:
        raise InputError(STDIN_NAME, "no standard input")
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():  # '-' typed at a prompt: reading would wait for ^D
        how = f" ({example})" if example else ""
        raise InputError(STDIN_NAME, f"is a terminal, not {what}; pipe one into '-'{how}")
    try:
        data = getattr(stream, "buffer", stream).read()
    except (OSError, ValueError) as exc:  # ValueError: a closed stream
        raise InputError(STDIN_NAME, f"cannot read: {exc}") from None
    if isinstance(data, str):
        data = data.encode("utf-8")
    if not data:
        raise InputError(STDIN_NAME, "empty input")
    return data
