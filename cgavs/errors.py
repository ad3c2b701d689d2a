"""Exceptions that the command line turns into one line ``cgavs: error: ...`` and exit 1.

The core (``cga``, ``vision``, ``robot``, ``control``) raises these (or ``ValueError`` for
programming errors); ``cgavs.cli`` catches every :class:`CgavsError` and prints
``str(exc)``, so a message must be one line that names the file (when there is one) and
what is wrong with it.
"""

from __future__ import annotations

from os import PathLike


class CgavsError(Exception):
    """Base class of every error a user can cause with bad input."""


class InputError(CgavsError):
    """A bad input file, folder, key or value.

    ``InputError(path, "missing key 'K'")`` renders as ``path: missing key 'K'``; with
    ``path=None`` only the message is shown.
    """

    def __init__(self, path: str | PathLike[str] | None, message: str) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class ConfigError(InputError):
    """A configuration file (YAML) with an unknown key, a wrong type or a bad value.

    ``ConfigError(path, "controller.K", "expected a number, got 'abc'")`` renders as
    ``path: controller.K: expected a number, got 'abc'``.
    """

    def __init__(self, path: str | PathLike[str] | None, key: str, message: str) -> None:
        self.key = key
        super().__init__(path, f"{key}: {message}" if key else message)


class GeometryError(CgavsError):
    """Degenerate geometry that makes a requested result meaningless (parallel planes, ...)."""
