"""Atomic output: write to a temporary file beside the target, then ``os.replace``.

A crash or an error never leaves a half-written file that looks whole, and a file that
existed before is kept until the new one is complete.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import io
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from cgavs.errors import InputError


def check_output(path: str | os.PathLike[str], *, folder: bool = False,
                 expect: Iterable[str] = (), requires: Iterable[str] = ()) -> Path:
    """Raise :class:`InputError` unless ``path`` can become an output file (or ``folder``).

    The checks :func:`atomic_open` and :func:`atomic_dir` make before they write; a command
    that works a long time before writing calls it first, so a bad ``-o`` fails at once:
    a missing folder, a folder in which no file can be created (permissions, a read-only
    file system, ``/sys``), a folder where a file is wanted or the reverse.
    ``-`` (stdout) passes for a file and is refused for a folder. ``expect`` and
    ``requires``: see :func:`atomic_dir`.
    """
    if str(path) == "-":
        if folder:
            raise InputError("-", "an output folder cannot be stdout; give a folder name")
        return Path("-")
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(target, f"cannot write: folder {str(parent)!r} does not exist")
    if folder and target.is_dir():
        here, there = Path.cwd().resolve(), target.resolve()
        if there == here or there in here.parents:
            raise InputError(target, "is the current folder or one of its parents; "
                                     "give a new folder's name")
    if folder and target.exists() and not target.is_dir():
        raise InputError(target, "exists and is not a folder")
    if not folder and target.is_dir():
        raise InputError(target, "is a folder; give a file name")
    if folder or not _in_place(target):
        _check_writable(target)
    patterns = tuple(expect)
    if folder and patterns and target.is_dir():
        for entry in sorted(target.iterdir()):
            if not any(fnmatch.fnmatchcase(entry.name, p) for p in patterns):
                raise _not_replaced(target, entry.name)
    if folder and target.is_dir():
        unmarked = _unmarked(target, tuple(requires))
        if unmarked is not None:
            raise _not_replaced(target, unmarked)
    return target


def _check_writable(target: Path) -> None:
    """Raise :class:`InputError` unless a file can be created in the folder that will hold
    ``target`` (its link target's folder for a symbolic link). ``os.access`` answers yes
    for root in ``/sys`` or on a read-only mount it does not look at, so an empty probe
    file is made and removed: the one test that agrees with the write to come."""
    real = Path(os.path.realpath(target)) if target.is_symlink() else target
    parent = real.parent if str(real.parent) else Path(".")
    try:
        if not os.access(parent, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        fd, probe = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise InputError(target, f"cannot write in folder {str(parent)!r}: "
                                 f"{exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def _not_replaced(target: Path, entry: str) -> InputError:
    """The error of an existing folder that does not look like an earlier output."""
    return InputError(target, f"exists and holds {entry!r}, which this output would not "
                              "replace; remove the folder or choose a new one")


def _unmarked(folder: Path, requires: tuple[str, ...]) -> str | None:
    """With ``requires`` (names an earlier output always has, such as ``trajectory.csv``),
    the first entry of a non-empty ``folder`` that holds none of them, else ``None``."""
    if not requires:
        return None
    entries = sorted(folder.iterdir())
    if entries and not any(any(fnmatch.fnmatchcase(e.name, r) for r in requires) for e in entries):
        return entries[0].name
    return None


def _in_place(target: Path) -> bool:
    """True for outputs that must be written as they are, not renamed over (see atomic_open)."""
    if not os.path.lexists(target):
        return False
    if not target.is_file():  # a device, a FIFO, a socket (or a link to one)
        return True
    top = Path(os.path.abspath(target)).parts[1:2]
    return top in (("dev",), ("proc",))


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file for writing; on success rename it to ``path``.

    ``path == "-"`` writes to stdout (text or binary per ``mode``) instead, all at once on
    success (a run that fails part-way writes nothing there: a pipeline's next command would
    otherwise take the rows before the failure for a whole file). An existing path
    that is not a regular file (``/dev/null``, a FIFO) or lives in ``/dev`` or ``/proc``
    (``/dev/stdout``, ``/dev/fd/3``) is opened and written as it is, never replaced by a
    rename; a symbolic link elsewhere keeps pointing where it did (its target is replaced).
    On any exception the temporary file is removed and ``path`` is untouched. A folder that
    cannot be written in (permissions, a read-only file system), and a write that fails
    part-way (a full disk in the block, the final flush or fsync), are an
    :class:`InputError` naming ``path`` (``<file>: cannot write: No space left on device``).
    """
    if str(path) == "-":  # held until the end: a failed run writes nothing to the pipe either
        held: IO = io.BytesIO() if "b" in mode else io.StringIO()
        yield held
        stream = sys.stdout.buffer if "b" in mode else sys.stdout
        stream.write(held.getvalue())
        stream.flush()
        return
    target = check_output(path)
    if _in_place(target):
        try:
            special = open(target, mode, **kwargs)  # noqa: SIM115 - closed by _written
        except OSError as exc:
            raise InputError(target, f"cannot write: {exc.strerror or exc}") from None
        yield from _written(special, target, sync=False)
        return
    shown = target  # messages name the path given, also when it is a link
    if target.is_symlink():  # replace the file the link points to; the link stays
        target = Path(os.path.realpath(target))
    parent = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise InputError(target, f"cannot write in folder {str(parent)!r}: "
                                 f"{exc.strerror or exc}") from None
    try:
        yield from _written(os.fdopen(fd, mode, **kwargs), shown, sync=True)
        try:
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
        except OSError as exc:
            raise _cannot_write(shown, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


#: ``errno`` values of a write that failed for lack of room (a full disk, a quota, a file
#: size limit): raised in the middle of a command's work, they are the output's fault.
_NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


def _cannot_write(target: Path, exc: OSError) -> InputError:
    """The one-line error of an output that could not be written (``<file>: cannot write: ...``)."""
    return InputError(target, f"cannot write: {exc.strerror or exc}")


@contextlib.contextmanager
def full_disk_names(target: Path) -> Iterator[None]:
    """A full disk inside the block (an ``OSError`` of :data:`_NO_ROOM`) becomes
    :func:`_cannot_write` naming ``target``; other exceptions pass unchanged."""
    try:
        yield
    except OSError as exc:
        if exc.errno in _NO_ROOM:
            raise _cannot_write(target, exc) from None
        raise


def _written(fh: IO, target: Path, *, sync: bool) -> Iterator[IO]:
    """Yield the open output ``fh`` to the caller's block, then flush (and with ``sync``
    fsync) and close it. An error of the output itself (a full disk on a write in the block,
    any error of the final flush, fsync or close) becomes :func:`_cannot_write` naming
    ``target``; any other exception of the block passes unchanged. ``fh`` is always closed."""
    try:
        with full_disk_names(target):
            yield fh
        try:
            fh.flush()
            if sync:
                os.fsync(fh.fileno())
            fh.close()
        except BrokenPipeError:
            raise  # `-o /dev/stdout | head`: the reader left; the command line stops quietly
        except OSError as exc:
            raise _cannot_write(target, exc) from None
    finally:
        with contextlib.suppress(OSError):
            fh.close()  # after a failed flush: closes the descriptor (the data is discarded)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` newlines) atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str], expect: Iterable[str] = (),
               replaces: Iterable[str] = (), requires: Iterable[str] = ()) -> Iterator[Path]:
    """Build an output folder in a temporary sibling, then move it into place.

    An existing folder at ``path`` is replaced only once the new one is complete, and only
    when it looks like an earlier output of the same kind (see :func:`_foreign_entry`): a
    folder that holds anything else (``-o ~/project`` by mistake) is an :class:`InputError`
    and stays as it was, never deleted. ``expect`` (glob patterns such as ``"*.png"``) names
    every entry an earlier output can have; given, a folder with anything else fails at once,
    before any work is done. ``replaces``: more patterns of entries an earlier output of the
    same command may have had that this one lacks (plots turned off, other sweep folders).
    ``requires``: names (or patterns) of which an earlier output always holds at least one
    (simulate: ``trajectory.csv`` or ``comparison.csv``); a non-empty folder with none of
    them was not written by the command (a folder of the user's PNGs) and is refused at once.
    """
    requires = tuple(requires)
    target = check_output(path, folder=True, expect=expect, requires=requires)
    patterns = (*expect, *replaces)
    parent = target.parent if str(target.parent) else Path(".")
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise InputError(target, f"cannot write in folder {str(parent)!r}: "
                                 f"{exc.strerror or exc}") from None
    try:
        yield from _filled(tmp, target)
        try:
            os.chmod(tmp, 0o755)
            _move_into_place(tmp, target, requires, patterns)
        except OSError as exc:
            raise _cannot_write(target, exc) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _filled(tmp: Path, target: Path) -> Iterator[Path]:
    """Yield the temporary folder ``tmp`` to the caller's block. A full disk there (an
    ``OSError`` of :data:`_NO_ROOM`) becomes :func:`_cannot_write` naming ``target``; an
    :class:`InputError` of a file in ``tmp`` (``atomic_write_text(tmp / "x.csv", ...)``)
    names the file as it will be in ``target``, not the temporary folder."""
    try:
        with full_disk_names(target):
            yield tmp
    except InputError as exc:
        inner = Path(exc.path) if exc.path else None
        if inner is None or not (inner == tmp or tmp in inner.parents):
            raise
        raise InputError(target / inner.relative_to(tmp), exc.message) from None


def _move_into_place(tmp: Path, target: Path, requires: tuple[str, ...],
                     patterns: tuple[str, ...]) -> None:
    """Replace ``target`` (if it exists and looks like an earlier output) by ``tmp``; if the
    last rename fails, the earlier output is put back."""
    if not target.exists():
        os.replace(tmp, target)
        return
    foreign = _unmarked(target, requires) or _foreign_entry(target, tmp, patterns)
    if foreign is not None:
        raise _not_replaced(target, foreign)
    parent = target.parent if str(target.parent) else Path(".")
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
    os.replace(target, old / "x")
    try:
        os.replace(tmp, target)
    except OSError:
        os.replace(old / "x", target)
        os.rmdir(old)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _foreign_entry(old: Path, new: Path, patterns: tuple[str, ...] = ()) -> str | None:
    """The first entry of the existing folder ``old`` that the new output ``new`` would not
    account for (or the reason it does not look like an earlier output), else ``None``.

    An entry is accounted for when ``new`` has an entry of the same name, or its name matches
    one of ``patterns``; or when it is a file whose suffix (``.png``, ``.csv``, ...) some file
    of ``new`` has (an earlier run with other frame counts); or when it is a folder, ``new``
    has folders too and every file under it has such a suffix (an earlier sweep's runs). With
    ``patterns`` (the caller described its output), a non-empty ``old`` must also share at
    least one name or pattern with ``new``: a folder of CSV files is not an earlier simulate
    output just because simulate writes CSV files.
    """
    names = {p.name for p in new.iterdir()}
    files = [p for p in new.rglob("*") if p.is_file()]
    suffixes = {p.suffix for p in files if p.suffix}
    has_dirs = any(p.is_dir() for p in new.iterdir())

    def known_file(p: Path) -> bool:
        return p.is_file() and not p.is_symlink() and p.suffix in suffixes

    def named(p: Path) -> bool:
        return p.name in names or any(fnmatch.fnmatchcase(p.name, pat) for pat in patterns)

    entries = sorted(old.iterdir())
    for entry in entries:
        if named(entry) or known_file(entry):
            continue
        if (entry.is_dir() and not entry.is_symlink() and has_dirs
                and all(known_file(p) or (p.is_dir() and not p.is_symlink())
                        for p in entry.rglob("*"))):
            continue
        return entry.name
    if patterns and entries and not any(named(e) for e in entries):
        return entries[0].name
    return None
