"""``cgavs estimate``: symmetry lines and mass centres in stereo images -> 3D references."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import click

from cgavs.commands._common import (
    check_format,
    check_outputs,
    check_source_options,
    check_writable,
    image_glob,
    no_stdout,
    output_option,
    pair_by_option,
    plane_test_options,
    progress,
    quiet_option,
    summary,
    warn,
)
from cgavs.io.source_types import FPS_RANGE, MAX_TIME_S

if TYPE_CHECKING:
    from cgavs.vision.params import EstimateParams

#: ``--tolerance`` at most an hour: a wider left/right pairing window pairs unrelated frames.
MAX_TOLERANCE_S = 3600.0
#: ``--track``'s window when the config sets none (degrees): ``python bench/tracking.py`` measured
#: it on smooth sequences (docs/estimate.md, "Tracking").
TRACK_WINDOW_DEG = 10.0


def _number(minimum: float | None = None, strict: bool = False,  # noqa: ANN202 - a click callback
            maximum: float | None = None, why: str = ""):
    """A click callback: the option, if given, must be a finite number (``> minimum`` when
    ``strict``, else ``>= minimum``; ``<= maximum``); otherwise a usage error (exit 2) that
    states the range (and ``why``, when given)."""
    def check(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
        if value is None:
            return value
        bad = not math.isfinite(value) or (minimum is not None and (
            value <= minimum if strict else value < minimum)) or (
            maximum is not None and value > maximum)
        if bad:
            need = "a finite number"
            if minimum is not None:
                need += f" {'>' if strict else '>='} {minimum:g}"
            if maximum is not None:
                need += f"{' and' if minimum is not None else ''} <= {maximum:g}"
            raise click.BadParameter(f"expected {need}{why}, got {value}")
        return value
    return check


def _load_params(config: str | None, overrides: dict, track: bool | None,
                 window: float | None) -> EstimateParams:
    """The estimate parameters of ``config`` with the ``--color``/``--hsv-*`` ``overrides`` and
    ``--track``/``--no-track``/``--track-window`` applied to ``tracking.theta_window_deg``:
    ``--track-window`` sets it; ``--track`` keeps the config's window, or :data:`TRACK_WINDOW_DEG`
    when it sets none; ``--no-track`` clears it; neither leaves the config's. The file is
    validated on its own first (its errors stay its own); a window that the vote's size limits
    then refuse (with the file's ``theta_step_deg``) is a usage error naming the flag."""
    import dataclasses

    from cgavs.errors import ConfigError
    from cgavs.pipelines.estimate import load_params

    try:
        params = load_params(config, overrides)
    except ConfigError as exc:
        if exc.path is None and exc.key.startswith("--"):  # a bad --color/--hsv-*: usage, exit 2
            raise click.UsageError(exc.message) from None
        raise
    if track is False:
        off = dataclasses.replace(params.tracking, theta_window_deg=None)
        return dataclasses.replace(params, tracking=off)
    value = window if window is not None else (
        TRACK_WINDOW_DEG if track and params.tracking.theta_window_deg is None else None)
    if value is None:
        return params
    try:
        return load_params(config, {**overrides, "tracking.theta_window_deg": float(value)})
    except ConfigError as exc:
        flag = "--track-window" if window is not None else "--track"
        raise click.UsageError(f"{flag}: {exc.message.partition(': ')[2] or exc.message}") from None


def _hsv(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """A click callback: a malformed ``--hsv-lower``/``--hsv-upper`` is a usage error naming
    the value, before the "give both" rule is looked at."""
    from cgavs.errors import ConfigError
    from cgavs.io.estimate_config import parse_hsv

    if value is not None:
        try:
            parse_hsv(value, f"--{param.name.replace('_', '-')}")
        except ConfigError as exc:
            raise click.UsageError(exc.message, ctx) from None
    return value


@click.command("estimate")
@click.argument("input", required=False, type=click.Path())
@click.option("--calib", "calib", required=True, type=click.Path(dir_okay=False),
              help="Stereo calibration YAML.")
@click.option("--config", type=click.Path(dir_okay=False), default=None,
              help="Estimate parameters YAML (default: built-in defaults, see configs/estimate.yaml).")
@click.option("--color", default=None, help="Object colour preset: red, orange, yellow, green, cyan, "
              "blue, magenta.")
@click.option("--hsv-lower", default=None, metavar="H,S,V", callback=_hsv,
              help="Lower HSV bound (OpenCV: H 0-179).")
@click.option("--hsv-upper", default=None, metavar="H,S,V", callback=_hsv,
              help="Upper HSV bound (a lower H above the upper H wraps through red).")
@click.option("--format", "fmt", type=click.Choice(["csv", "jsonl", "mcap"]), default=None,
              help="Output format (default: from the output's suffix, else csv).")
@click.option("--left", default=None, callback=image_glob,
              help="Glob (or folder) of left images, instead of INPUT.")
@click.option("--right", default=None, callback=image_glob,
              help="Glob (or folder) of right images, instead of INPUT.")
@click.option("--left-topic", default=None, help="MCAP topic of the left camera.")
@click.option("--right-topic", default=None, help="MCAP topic of the right camera.")
@click.option("--start", type=float, default=None,
              callback=_number(-MAX_TIME_S, maximum=MAX_TIME_S, why=" (s; MCAP log times are uint64 ns)"),
              help="Start time (s; MCAP: from the log start, or Unix time when >= 1e9, in the "
                   "--pair-by time; |value| <= 1.8e10).")
@click.option("--end", type=float, default=None,
              callback=_number(-MAX_TIME_S, maximum=MAX_TIME_S, why=" (s; MCAP log times are uint64 ns)"),
              help="End time (s, exclusive; |value| <= 1.8e10).")
@click.option("--fps", type=float, default=None, callback=_number(FPS_RANGE[0], maximum=FPS_RANGE[1]),
              help="Frame rate of image folders (sets the stamps; 0.001 to 1e6).")
@click.option("--tolerance", type=float, default=None, callback=_number(0, maximum=MAX_TOLERANCE_S),
              help="MCAP left/right pairing tolerance (s, 0 to 3600; default half the median frame "
                   "period).")
@pair_by_option("With 'header' the pairing, the tolerance, --start/--end (from the earliest "
                "header stamp) and the rows' stamp column are on header stamps (docs/estimate.md).")
@click.option("--jobs", "-j", type=click.IntRange(1), default=1, show_default=True,
              help="Processes: 2 runs the left and right cameras in parallel (same output bytes).")
@click.option("--overlay", type=click.Path(file_okay=False), default=None, callback=no_stdout,
              help="Folder for per-frame overlay PNGs (mask outline, detected and reprojected lines, "
                   "mass centre).")
@click.option("--track/--no-track", default=None,
              help="Tracking, for video (the authors' tracker): search each camera's line only "
                   f"within +-tracking.theta_window_deg ({TRACK_WINDOW_DEG:g} if the config sets "
                   "none) of its previous line, searching globally when that line fits poorly. "
                   "Default: the config's (off in the built-in defaults); faster on sequences, not "
                   "for unrelated pairs.")
@click.option("--track-window", type=float, default=None, metavar="DEG",
              callback=_number(0, strict=True, maximum=90),
              help="Tracking window (degrees, 0 < DEG <= 90); implies --track.")
@plane_test_options
@click.option("--redetect/--no-redetect", default=True, show_default=True,
              help="Search an 'inconsistent_planes' frame's lines again, each camera guided by the "
                   "other (theta window around the line the other camera predicts).")
@output_option(help="Results file ('-' for stdout, CSV/JSONL only).")
@quiet_option
def estimate(input: str | None, calib: str, config: str | None, color: str | None, hsv_lower: str | None,
             hsv_upper: str | None, fmt: str | None, left: str | None, right: str | None,
             left_topic: str | None, right_topic: str | None, start: float | None, end: float | None,
             fps: float | None, tolerance: float | None, pair_by: str | None, jobs: int,
             overlay: str | None, track: bool | None, track_window: float | None,
             min_plane_angle: float, max_plane_ratio: float, redetect: bool, output: str,
             quiet: bool) -> None:
    """3D symmetry references (x_Mref, L_Mref, L_Vref) of a coloured object in stereo images.

    INPUT is a folder with left/ and right/ (or leftNN/rightNN files), or an .mcap log
    (two image topics are found automatically); --left/--right globs instead of INPUT also work.
    INPUT cannot be '-' (stdin): save a piped log to a file first.
    One row per pair; a pair that fails keeps its row with a status (no_object_left, ...).

    \b
    Example:
      cgavs estimate scenes/ --calib calib.yaml --color red -o refs.csv
      cgavs estimate run.mcap --calib calib.yaml --format mcap -o refs.mcap --jobs 2
      cgavs estimate video.mcap --calib calib.yaml --track -o refs.csv
    """
    from cgavs.errors import InputError
    from cgavs.pipelines.estimate import EstimateTruncated, run_estimate
    from cgavs.vision.stereo import StereoParams

    if input is None and (left is None or right is None):
        raise click.UsageError("give INPUT (a folder or an .mcap log) or both --left and --right")
    if input is not None and (left is not None or right is not None):
        raise click.UsageError("give INPUT or --left/--right, not both")
    if input == "-":  # an MCAP log is read by seeking (its index), twice with --jobs 2
        raise click.UsageError("estimate reads images from a folder or an .mcap file; stdin "
                               "('-') is not supported (save the log to a file first)")
    if fmt == "mcap" and output == "-":
        raise click.UsageError("--format mcap needs a file for -o")
    check_format(fmt, output)
    check_source_options(input, left, left_topic=left_topic, right_topic=right_topic,
                         tolerance=tolerance, fps=fps, pair_by=pair_by)
    if track is False and track_window is not None:
        raise click.UsageError("--track-window implies --track: drop --no-track or --track-window")
    if start is not None and end is not None and end <= start:
        raise click.UsageError(f"--end ({end:g}) must be after --start ({start:g})")
    check_outputs({"-o": output, "--overlay": overlay},
                  {"calibration": calib, "estimate_config": config},
                  images=[("input", input), ("left input", left), ("right input", right)],
                  folders={"--overlay"})
    check_writable({"-o": output, "--overlay": overlay}, folders={"--overlay"})
    overrides = {k: v for k, v in (("color", color), ("hsv_lower", hsv_lower), ("hsv_upper", hsv_upper))
                 if v is not None}
    params = _load_params(config, overrides, track, track_window)

    def bar(items, total):
        return progress(items, total=total, desc="estimate", unit="pair", quiet=quiet)

    if jobs > 2:  # one worker per camera's prior chain (docs/estimate.md, "Jobs and priors")
        warn(f"--jobs {jobs}: estimate uses at most 2 worker processes (one per camera); using 2")
        jobs = 2

    try:
        result = run_estimate(input, calib, output, params=params, fmt=fmt, left=left, right=right,
                              left_topic=left_topic, right_topic=right_topic, start=start, end=end, fps=fps,
                              tolerance=tolerance, pair_by=pair_by, jobs=jobs, overlay=overlay,
                              stereo=StereoParams(math.radians(min_plane_angle), max_plane_ratio or None),
                              redetect=redetect, progress=bar)
    except EstimateTruncated as exc:
        for w in exc.summary.warnings:
            warn(w)
        summary(exc.summary.line(), quiet)
        raise InputError(None, str(exc)) from None
    for w in result.warnings:
        warn(w)
    summary(result.line(), quiet)
