"""Options and helpers that every subcommand shares: output, quiet, progress, summary."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

import click

T = TypeVar("T")


def no_stdout(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """click callback of a folder option: ``-`` (stdout) is a usage error."""
    if value == "-":
        raise click.BadParameter("this output is a folder; '-' (stdout) is for tables only")
    return value


def distinct_output(output: str | None, **inputs: str | None) -> None:
    """A usage error when ``output`` is the same file as one of ``inputs`` (``role=path``):
    ``-o calib.yaml`` next to ``--calib calib.yaml`` would replace the calibration."""
    import os

    if output is None or output == "-" or not os.path.exists(output):
        return
    for role, path in inputs.items():
        if path and path != "-" and os.path.exists(path) and os.path.samefile(output, path):
            raise click.UsageError(f"-o {output!r} is also the {role.replace('_', ' ')}; "
                                   "write the output to another file")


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
    import math

    from cgavs.vision.stereo import MAX_PLANE_RATIO, MIN_PLANE_ANGLE

    func = click.option(
        "--max-plane-ratio", type=click.FloatRange(0.0), default=MAX_PLANE_RATIO, show_default=True,
        help="Largest ratio of the plane angle to the angle the baseline subtends at the mass "
             "centre; above it (a wrong line in one image) the frame is 'inconsistent_planes'. "
             "0 turns the test off.")(func)
    return click.option(
        "--min-plane-angle", type=click.FloatRange(0.0, 90.0),
        default=round(math.degrees(MIN_PLANE_ANGLE), 9), show_default=True,
        help="Smallest angle (degrees) between the two interpretation planes; below it the "
             "frame is 'degenerate_planes'.")(func)
