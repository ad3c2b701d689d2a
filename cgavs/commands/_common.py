"""Options and helpers that every subcommand shares: output, quiet, progress, summary."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import click

T = TypeVar("T")


def image_glob(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """click callback of ``--left``/``--right``: an empty pattern (an unset shell variable) is a
    usage error; a glob of ``''`` would be the current folder."""
    if value is not None and not value.strip():
        raise click.BadParameter("empty pattern (an unset shell variable?)")
    return value


def no_stdout(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """click callback of a folder option: ``-`` (stdout) is a usage error."""
    if value == "-":
        raise click.BadParameter("this output is a folder; '-' (stdout) is for tables only")
    return value


class FiniteFloat(click.FloatRange):
    """``click.FloatRange`` that also refuses ``nan`` and ``inf`` (a usage error, exit 2):
    ``nan`` passes every range comparison, so a plain range would let it through."""

    def convert(self, value, param, ctx):  # noqa: ANN001, ANN201 - click's signature
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"expected a finite number, got {rv}", param, ctx)
        return rv


def _is_glob(path: str) -> bool:
    import glob

    return glob.has_magic(path)


def _resolved(path: str | os.PathLike[str]) -> Path:
    """``path`` made absolute with symbolic links resolved (it need not exist)."""
    return Path(os.path.abspath(path)).resolve()


def _inside(path: Path, folder: Path) -> bool:
    """True when ``path`` is ``folder`` or lies anywhere below it (both resolved)."""
    return path == folder or folder in path.parents


def _image_folders(source: str) -> list[Path]:
    """The folders whose image files an image input reads: a folder's ``left/`` and
    ``right/`` (else the folder itself, the leftNN/rightNN layout), the folder a ``--left``
    folder names, or the folders of a glob's matches. A file (an ``.mcap`` log): none."""
    import glob

    if _is_glob(source):
        return sorted({_resolved(p).parent for p in glob.glob(source, recursive=True)
                       if os.path.isfile(p)})
    path = Path(source)
    if not path.is_dir():
        return []
    sides = [p for p in path.iterdir() if p.is_dir() and p.name.lower() in ("left", "right")]
    return [_resolved(p) for p in sides] if len(sides) == 2 else [_resolved(path)]


@dataclass(frozen=True)
class _Input:
    """One input of a command: ``role`` (for messages), its resolved ``path`` (``None`` for a
    glob), whether it is a folder, and the folders whose images it reads."""

    role: str
    given: str
    path: Path | None
    folder: bool
    image_dirs: tuple[Path, ...]


def _inputs(inputs: dict[str, str | None], images: Iterable[tuple[str, str | None]]) -> list[_Input]:
    """The inputs that exist (a missing one is the reader's error, exit 1, later)."""
    out = []
    for role, given, is_images in ([(r, g, False) for r, g in inputs.items()]
                                   + [(r, g, True) for r, g in images]):
        if not given or given == "-":
            continue
        dirs = tuple(_image_folders(given)) if is_images else ()
        if _is_glob(given) and is_images:
            out.append(_Input(role, given, None, False, dirs))
        elif os.path.exists(given):
            out.append(_Input(role, given, _resolved(given), os.path.isdir(given), dirs))
    return out


def _same_file(a: str, b: Path) -> bool:
    return os.path.exists(a) and (_resolved(a) == b or os.path.samefile(a, b))


def _file_clash(flag: str, given: str, inp: _Input) -> str | None:
    """Why the output file ``given`` would destroy the input ``inp`` (else ``None``)."""
    from cgavs.io.images import is_image_file

    role = inp.role.replace("_", " ")
    if inp.path is not None and not inp.folder and _same_file(given, inp.path):
        return f"{flag} {given!r} is also the {role}; write the output to another file"
    out = _resolved(given)
    for d in inp.image_dirs:
        if out.parent == d and is_image_file(out):
            what = "is also an input" if os.path.exists(given) else "would be read as an input"
            return f"{flag} {given!r} {what} (an image of the {role} {inp.given!r})"
    return None


def _folder_clash(flag: str, given: str, inp: _Input) -> str | None:
    """Why the output folder ``given`` (replaced as a whole) would destroy ``inp``."""
    out = _resolved(given)
    role = inp.role.replace("_", " ")
    if inp.path is not None and _inside(inp.path, out):
        what = "is also" if inp.path == out else "holds"
        return f"{flag} {given!r} {what} the {role} {inp.given!r}; give another folder"
    for d in inp.image_dirs:
        if out == d:
            return f"{flag} {given!r} is an image folder of the {role} {inp.given!r}; give another folder"
        if _inside(out, d) or _inside(d, out):
            what = "lies in" if _inside(out, d) else "holds"
            return (f"{flag} {given!r} {what} the image folder {_shown(d)!r} of the {role} "
                    f"{inp.given!r}; give another folder")
    return None


def _shown(path: Path) -> str:
    """``path`` relative to the current folder when it lies below it, else absolute."""
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def check_file_name(flag: str, path: str, folders: Iterable[str] = ()) -> None:
    """A usage error when a file output ends in a path separator (``-o results/``): the
    writer would make a *file* ``results`` (when no such folder exists), which then blocks
    ``mkdir results``. Folder outputs (``folders``) may end in one."""
    if flag not in set(folders) and str(path).endswith(("/", os.sep)):
        raise click.UsageError(f"{flag} {path!r} ends in '/', a folder name; {flag} is a file: give a "
                               "file name")


def check_outputs(outputs: dict[str, str | None], inputs: dict[str, str | None], *,
                  images: Iterable[tuple[str, str | None]] = (),
                  folders: Iterable[str] = ()) -> None:
    """A usage error (exit 2), before any work, when an output would destroy an input or
    another output.

    ``outputs``: flag (``"-o"``, ``"--overlay"``) -> path; the flags in ``folders`` are
    folders (replaced as a whole), the others files. ``inputs``: role -> a file or a folder
    the command reads. ``images``: ``(role, path)`` pairs of image inputs (a folder of pairs,
    a ``--left`` glob or folder, or an ``.mcap`` log) whose image folders are inputs too.
    Missing inputs are skipped (their reader reports them). Refused: two outputs on one path;
    a file output inside a folder output (``--report rep -o rep/c.yaml``);
    a file output that is an input file or an image file in an input image folder
    (``-o sc/left/0000.png``); a folder output that is or holds an input, or is or lies in an
    input image folder (``--overlay sc/left``). A file next to the image folders
    (``-o sc/refs.csv``) is fine.
    """
    folders = set(folders)
    given = {flag: path for flag, path in outputs.items() if path and path != "-"}
    for flag, path in given.items():
        check_file_name(flag, path, folders)
    seen: dict[Path, str] = {}
    for flag, path in given.items():
        key = _resolved(path)
        if key in seen:
            raise click.UsageError(f"{seen[key]} and {flag} are one path ({path!r}); "
                                   "give each output its own")
        seen[key] = flag
    _check_nested_outputs(given, folders)
    found = _inputs(inputs, images)
    for flag, path in given.items():
        for inp in found:
            problem = (_folder_clash if flag in folders else _file_clash)(flag, path, inp)
            if problem:
                raise click.UsageError(problem)


def _suffix_format(output: str) -> tuple[str, str] | None:
    """``(suffix, format)`` when the suffix of ``output`` names a results format, else ``None``."""
    from cgavs.io.results import guess_format

    suffix = Path(output).suffix
    implied = guess_format(output)
    if implied == "csv" and suffix.lower() != ".csv":
        return None  # no suffix, or one guess_format does not know: csv only by default
    return suffix, implied


#: compression suffixes of ``-o`` (cgavs writes none of them) -> the tool that would
_COMPRESSED = {".gz": "gzip", ".bz2": "bzip2", ".xz": "xz", ".zst": "zstd", ".lz4": "lz4", ".zip": "zip"}


def check_format(fmt: str | None, output: str | None) -> None:
    """A usage error (exit 2), before any work, when an explicit ``--format`` contradicts
    the results format the suffix of ``-o`` names (``--format csv -o o.mcap`` would write
    CSV text into a ``.mcap`` file). ``-o -`` (stdout) and unknown suffixes take any format.
    A compression suffix (``-o refs.csv.gz``) is a usage error too: the file would be plain
    text under a name that says gzip."""
    if not output or output == "-":
        return
    suffix = Path(output).suffix.lower()
    if suffix in _COMPRESSED:
        raise click.UsageError(f"-o {output!r}: compressed output ({suffix}) is not written; give a plain "
                               f"name, or pipe: -o - | {_COMPRESSED[suffix]} > {Path(output).name}")
    if fmt is None:
        return
    known = _suffix_format(output)
    if known is not None and known[1] != fmt:
        raise click.UsageError(f"--format {fmt} does not match the output suffix {known[0]} "
                               f"(-o {output!r}); drop --format or change the suffix")


def check_source_options(input: str | None, left: str | None = None, *,
                         left_topic: str | None = None, right_topic: str | None = None,
                         tolerance: float | None = None, fps: float | None = None,
                         pair_by: str | None = None) -> None:
    """A usage error (exit 2), before any work, for an option of the other kind of input
    than the one given (INPUT, else ``--left``): ``--left-topic``/``--right-topic``,
    ``--tolerance`` and ``--pair-by`` apply to MCAP logs only, ``--fps`` to image folders only. The rules of
    :func:`cgavs.io.sources.open_stereo_source`, which raises them as input errors
    (:func:`cgavs.io.sources.mismatched_option`)."""
    from cgavs.io.sources import is_mcap, mismatched_option

    where = input if input is not None else left
    if where is None:
        return
    reason = mismatched_option(input, left_topic=left_topic, right_topic=right_topic,
                               tolerance=tolerance, fps=fps, pair_by=pair_by)
    if reason is not None:
        kind = "is an MCAP log" if input is not None and is_mcap(input) else "is not one"
        raise click.UsageError(f"{reason}; {where!r} {kind}")


def capped_jobs(jobs: int, cpus: int | None = None) -> int:
    """``--jobs`` capped at the CPUs this process may use (``cpus``, default
    :func:`os.sched_getaffinity`), with a :func:`warn` line when it was above them: ``-j
    1000`` would start a worker process per item (up to 1000) for no gain. ``0``
    (automatic) and values within the CPUs pass unchanged."""
    if cpus is None:
        try:
            cpus = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            cpus = os.cpu_count() or 1
    cpus = max(1, cpus)
    if jobs > cpus:
        warn(f"--jobs {jobs} is more than the {cpus} CPU(s) this process may use; using {cpus}")
        return cpus
    return jobs


def check_writable(outputs: dict[str, str | None], folders: Iterable[str] = ()) -> None:
    """Each output (flag -> path, as for :func:`check_outputs`; ``-`` and ``None`` skipped)
    can be written (:func:`cgavs.io.atomic.check_output`: its folder exists and takes new
    files, a file is not a folder, ...), else an :class:`~cgavs.errors.InputError` naming
    it, exit 1: called after :func:`check_outputs`, before any work, by the commands that
    work before they open their outputs (estimate, triangulate)."""
    from cgavs.io.atomic import check_output

    folders = set(folders)
    for flag, path in outputs.items():
        if path and path != "-":
            check_output(path, folder=flag in folders)


def _check_nested_outputs(given: dict[str, str], folders: set[str]) -> None:
    """A usage error when a file output lies in a folder output: the folder is replaced as a
    whole, so the file would go with it, or (written after it) make the next run refuse the
    folder as not an earlier output (``calibrate --report rep -o rep/c.yaml``)."""
    for dflag in folders & set(given):
        folder = _resolved(given[dflag])
        for flag, path in given.items():
            if flag not in folders and _inside(_resolved(path), folder):
                raise click.UsageError(f"{flag} {path!r} lies in the {dflag} folder "
                                       f"{given[dflag]!r}, which is replaced as a whole; "
                                       "write it elsewhere")


def output_option(required: bool = True, help: str = "Output file ('-' for stdout).",
                  folder: bool = False) -> click.Option:
    """``-o/--output PATH``; tables accept ``-`` for stdout, a ``folder`` output refuses it
    (a usage error, exit 2)."""
    return click.option("-o", "--output", "output", required=required,
                        type=click.Path(file_okay=not folder), callback=no_stdout if folder else None,
                        help=help)


#: The one rule for every command: ``--quiet`` hides the progress bar, the summary line and
#: per-item notes (calibrate's ``skipped``/``dropped`` lines); ``cgavs: warning:`` lines
#: (:func:`warn`) and errors always go to stderr.
quiet_option = click.option("-q", "--quiet", is_flag=True,
                            help="No progress bar or summary (warnings are still printed).")


def progress(items: Iterable[T], *, total: int | None, desc: str, unit: str, quiet: bool) -> Iterator[T]:
    """Wrap ``items`` in a tqdm bar on stderr (nothing when ``quiet`` or when stderr is not a
    terminal: a log file or a pipe then gets only the summary and error lines, not the
    bar's carriage-return frames)."""
    if quiet:
        yield from items
        return
    from tqdm import tqdm

    with tqdm(items, total=total, desc=desc, unit=unit, file=sys.stderr,
              leave=False, dynamic_ncols=True, disable=None) as bar:
        yield from bar


def summary(message: str, quiet: bool = False) -> None:
    """The one summary line a command prints at the end, on stderr."""
    if not quiet:
        click.echo(message, err=True)


def warn(message: str) -> None:
    """A ``cgavs: warning: ...`` line on stderr, printed also with ``--quiet`` (see
    :data:`quiet_option`): a warning such as calibrate's left/right swap must not be lost."""
    click.echo(f"cgavs: warning: {message}", err=True)


def plane_test_options(func):  # noqa: ANN001, ANN201 - a click decorator
    """``--min-plane-angle`` and ``--max-plane-ratio`` (estimate and triangulate), with the
    defaults of :class:`cgavs.vision.stereo.StereoParams`."""
    from cgavs.vision.stereo import MAX_PLANE_RATIO, MIN_PLANE_ANGLE

    func = click.option(
        "--max-plane-ratio", type=FiniteFloat(0.0, 100.0), default=MAX_PLANE_RATIO, show_default=True,
        help="Largest ratio of the plane angle to the angle the baseline subtends at the mass "
             "centre; above it (a wrong line in one image) the frame is 'inconsistent_planes'. "
             "0 turns the test off; at most 100 (it also widens the re-detection window).")(func)
    return click.option(
        "--min-plane-angle", type=FiniteFloat(0.0, 90.0),
        default=round(math.degrees(MIN_PLANE_ANGLE), 9), show_default=True,
        help="Smallest angle (degrees) between the two interpretation planes; below it the "
             "frame is 'degenerate_planes'.")(func)


#: the start of ``--pair-by``'s help, shared by ``estimate`` and ``calibrate``
PAIR_BY_HELP = ("MCAP: the time that pairs left/right messages: 'log' (the recorder's receive "
                "time, default) or 'header' (the messages' capture stamps: header.stamp of ROS 2 "
                "images, timestamp of Foxglove ones; a zero stamp is 'not set').")


def pair_by_option(more: str = ""):  # noqa: ANN201 - a click decorator
    """``--pair-by log|header`` (MCAP logs only; ``None`` when not given, which is ``log``);
    ``more`` is appended to the help."""
    return click.option("--pair-by", "pair_by", type=click.Choice(["log", "header"]), default=None,
                        help=PAIR_BY_HELP + (" " + more if more else ""))
