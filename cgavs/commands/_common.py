"""Options and helpers that every subcommand shares: output, quiet, progress, summary."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

import click

T = TypeVar("T")


def output_option(required: bool = True, help: str = "Output file ('-' for stdout).") -> click.Option:
    """``-o/--output PATH``; tables accept ``-`` for stdout."""
    return click.option("-o", "--output", "output", required=required, type=click.Path(), help=help)


quiet_option = click.option("-q", "--quiet", is_flag=True, help="No progress bar or summary.")


def progress(items: Iterable[T], *, total: int | None, desc: str, unit: str, quiet: bool) -> Iterator[T]:
    """Wrap ``items`` in a tqdm bar on stderr (nothing when ``quiet``)."""
    if quiet:
        yield from items
        return
    from tqdm import tqdm

    with tqdm(items, total=total, desc=desc, unit=unit, file=sys.stderr,
              leave=False, dynamic_ncols=True) as bar:
        yield from bar


def summary(message: str, quiet: bool = False) -> None:
    """The one summary line a command prints at the end, on stderr."""
    if not quiet:
        click.echo(message, err=True)
