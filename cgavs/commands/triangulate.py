"""``cgavs triangulate``: recompute the 3D reference columns from the 2D columns of a results file."""

from __future__ import annotations

import math

import click

from cgavs.commands._common import (
    check_format,
    check_outputs,
    check_writable,
    output_option,
    plane_test_options,
    quiet_option,
    summary,
    warn,
)


@click.command("triangulate")
@click.argument("features", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--calib", "calib", required=True, type=click.Path(dir_okay=False),
              help="Stereo calibration YAML (image_size, K, dist, R, T; the 3D uses image_size, K, R "
                   "and T, dist only places an MCAP output's image annotations).")
@click.option("--format", "fmt", type=click.Choice(["csv", "jsonl", "mcap"]), default=None,
              help="Output format (default: from the output's suffix, else csv).")
@plane_test_options
@output_option()
@quiet_option
def triangulate(features: str, calib: str, fmt: str | None, min_plane_angle: float, max_plane_ratio: float,
                output: str, quiet: bool) -> None:
    """Recompute x_Mref, L_Mref and L_Vref of every row of FEATURES (an estimate results file)
    from its 2D columns, e.g. with a new calibration. FEATURES '-' reads standard input
    (CSV, JSONL or MCAP, told by its content). Columns of your own are kept, after cgavs's.

    \b
    Example:
      cgavs triangulate refs.csv --calib new_calib.yaml -o refs_new.csv
      cgavs estimate scenes/ --calib a.yaml -q -o - | cgavs triangulate - --calib b.yaml -o refs_b.csv
    """
    from cgavs.errors import InputError
    from cgavs.pipelines.triangulate import TriangulateTruncated, run_triangulate
    from cgavs.vision.stereo import StereoParams

    if fmt == "mcap" and output == "-":
        raise click.UsageError("--format mcap needs a file for -o")
    check_format(fmt, output)
    check_outputs({"-o": output}, {"calibration": calib})  # -o FEATURES (in place) is fine
    check_writable({"-o": output})

    stereo = StereoParams(math.radians(min_plane_angle), max_plane_ratio or None)
    try:
        result = run_triangulate(features, calib, output, fmt=fmt, stereo=stereo)
    except TriangulateTruncated as exc:  # the rows before the damage are written: say so, exit 1
        for w in exc.summary.warnings:
            warn(w)
        summary(exc.summary.line(), quiet)
        raise InputError(None, str(exc)) from None
    for w in result.warnings:  # also with --quiet
        warn(w)
    summary(result.line(), quiet)
