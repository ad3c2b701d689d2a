"""``cgavs calibrate``: stereo calibration from chessboard or ChArUco pairs."""

from __future__ import annotations

import click

from cgavs.commands._common import (
    FiniteFloat,
    capped_jobs,
    check_outputs,
    check_source_options,
    image_glob,
    output_option,
    pair_by_option,
    progress,
    quiet_option,
    summary,
    warn,
)
from cgavs.errors import ConfigError
from cgavs.io.board_config import read_board_config

_BOARD_SCHEMA_DOC = ("type, cols, rows, square, marker, dictionary, legacy, detector, min_corners; "
                     "a calibration's or synth truth.yaml's board: section")


#: Square and marker sizes a board can have (in the unit of T, usually metres): outside,
#: OpenCV's float32 board points overflow or vanish and the fit fails with a misleading
#: "degenerate board poses" message after all the detection work.
BOARD_SIZE_RANGE = (1e-6, 1e6)


def _check_board_sizes(board: dict) -> None:
    """``square`` and ``marker`` within :data:`BOARD_SIZE_RANGE`, else a ``ConfigError``."""
    lo, hi = BOARD_SIZE_RANGE
    for key in ("square", "marker"):
        value = board.get(key)
        if value is not None and not lo <= value <= hi:
            raise ConfigError(None, key, f"must be between {lo:g} and {hi:g} (the unit of T, "
                                         f"usually metres), got {value:g}")


def _check_inputs(inputs: tuple[str, ...], left: str | None, right: str | None) -> None:
    """One INPUT, or both --left and --right, never both kinds: else a usage error (exit 2),
    as in ``cgavs estimate``."""
    if len(inputs) > 1:
        raise click.UsageError(f"give one INPUT (a folder of pairs or an .mcap log), got "
                               f"{len(inputs)}: {', '.join(map(repr, inputs))}")
    if not inputs and (left is None or right is None):
        raise click.UsageError("give INPUT (a folder or an .mcap log) or both --left and --right")
    if inputs and (left is not None or right is not None):
        raise click.UsageError("give INPUT or --left/--right, not both")


@click.command("calibrate")
@click.argument("inputs", nargs=-1, type=click.Path())
@click.option("--left", "left_glob", callback=image_glob,
              help="Glob (or folder) of left images, with --right.")
@click.option("--right", "right_glob", callback=image_glob,
              help="Glob (or folder) of right images, with --left.")
@click.option("--left-topic", help="MCAP: the left image topic.")
@click.option("--right-topic", help="MCAP: the right image topic.")
@pair_by_option("With 'header' the views are paired on header stamps.")
@click.option("--board", "board_type", type=click.Choice(["chessboard", "charuco"]),
              default=None, help="Board type [default: chessboard].")
@click.option("--cols", type=int, help="Inner corners across (chessboard) or squares (ChArUco).")
@click.option("--rows", type=int, help="Inner corners down (chessboard) or squares (ChArUco).")
@click.option("--square", type=FiniteFloat(0, min_open=True),
              help="Square side, metres (sets the unit of T).")
@click.option("--marker", type=FiniteFloat(0, min_open=True), help="ChArUco marker side, metres.")
@click.option("--dictionary", help="ChArUco ArUco dictionary [default: DICT_4X4_50].")
@click.option("--legacy", is_flag=True, default=None,
              help="ChArUco board in OpenCV's pre-4.6 layout.")
@click.option("--detector", type=click.Choice(["classic", "sb"]), default=None,
              help="Chessboard detector tried first; the other is the fallback "
                   "[default: classic].")
@click.option("--board-config", type=click.Path(),
              help=f"YAML file with the board ({_BOARD_SCHEMA_DOC}).")
@click.option("--dist-model", type=click.Choice(["5", "rational"]), default="5",
              show_default=True, help="Distortion: 5 coefficients or the rational 8.")
@click.option("--min-pairs", type=click.IntRange(3), default=5, show_default=True,
              help="Fewest usable pairs to calibrate from (at least 3).")
@click.option("--max-pairs", type=click.IntRange(0), default=100, show_default=True,
              help="Solve from at most this many usable pairs, evenly spaced (the solve grows "
                   "with the cube of the number of views: 100 ~15 s, 200 ~1 min); 0 = all.")
@click.option("--outlier-factor", type=FiniteFloat(1, min_open=True), default=3.0, show_default=True,
              help="Drop views whose error exceeds this times the median.")
@click.option("--max-rms", type=FiniteFloat(0, min_open=True), default=2.0, show_default=True,
              help="Refuse a calibration whose stereo RMS (px) is above this.")
@click.option("--jobs", "-j", type=click.IntRange(0), default=0, show_default=True,
              help="Worker processes for corner detection; 0 = all CPUs when it pays off.")
@click.option("--report", "report_dir", type=click.Path(),
              help="Folder for PNG plots: per-view errors, coverage, rectified pair.")
@output_option(help="Calibration YAML to write.")
@quiet_option
def calibrate(inputs: tuple[str, ...], left_glob: str | None, right_glob: str | None,
              left_topic: str | None, right_topic: str | None, pair_by: str | None,
              board_type: str | None,
              cols: int | None, rows: int | None, square: float | None, marker: float | None,
              dictionary: str | None, legacy: bool | None, detector: str | None,
              board_config: str | None, dist_model: str, min_pairs: int, max_pairs: int,
              outlier_factor: float, max_rms: float, jobs: int, report_dir: str | None, output: str,
              quiet: bool) -> None:
    """Calibrate a stereo rig from chessboard or ChArUco image pairs.

    INPUT is a folder with left/ and right/ (or leftNN/rightNN files), or an MCAP log with
    two image topics; or give --left and --right globs. Writes K, distortion, R, T
    (OpenCV: X_right = R X_left + T), RMS, per-view errors and the motor relating the
    cameras. Views with an error over 3x the median are dropped and the fit is redone.

    \b
    Examples:
      cgavs calibrate pairs/ --board chessboard --cols 9 --rows 6 --square 0.025 -o calib.yaml
      cgavs calibrate --left 'cam0/*.png' --right 'cam1/*.png' --cols 9 --rows 6 \\
          --square 0.025 --report report/ -o calib.yaml
      cgavs calibrate log.mcap --left-topic /left/image --right-topic /right/image \\
          --board charuco --cols 7 --rows 5 --square 0.04 --marker 0.03 -o calib.yaml
    """
    from cgavs.errors import InputError
    from cgavs.io.atomic import check_output
    from cgavs.io.calibration import write_calibration
    from cgavs.pipelines.calibrate import CalibrateOptions
    from cgavs.pipelines.calibrate import calibrate as run
    from cgavs.vision.board import BoardSpec

    _check_inputs(inputs, left_glob, right_glob)
    check_source_options(inputs[0] if inputs else None, left_glob, left_topic=left_topic,
                         right_topic=right_topic, pair_by=pair_by)
    cli_board = {"type": board_type, "cols": cols, "rows": rows, "square": square,
                 "marker": marker, "dictionary": dictionary, "legacy": legacy,
                 "detector": detector}
    if board_config:
        board = read_board_config(board_config, cli_board)
    else:
        for key in ("cols", "rows", "square"):
            if cli_board[key] is None:
                raise click.UsageError(f"--{key} is required (or give --board-config)")
        board = {k: v for k, v in cli_board.items() if v is not None}
    spec_args = {"kind": board.pop("type", "chessboard"), **board}
    if "detector" not in spec_args:
        spec_args["detector"] = "classic"
    try:
        _check_board_sizes(spec_args)
        spec = BoardSpec(**spec_args)
    except ConfigError as exc:
        if board_config:  # name the file the bad value came from
            raise InputError(board_config, exc.message) from None
        # every value came from the command line: a usage error (exit 2) naming the option
        raise click.UsageError(f"--{exc.message}") from None
    check_outputs({"-o": output, "--report": report_dir}, {"board_config": board_config},
                  images=[*(("input", i) for i in inputs), ("left input", left_glob),
                          ("right input", right_glob)],
                  folders={"--report"})
    check_output(output)  # a bad -o fails now, not after the detection
    if report_dir:
        from cgavs.pipelines.calibrate_report import REPORT_FILES

        check_output(report_dir, folder=True, expect=REPORT_FILES)
    options = CalibrateOptions(dist_model=dist_model, min_pairs=min_pairs, max_pairs=max_pairs,
                               outlier_factor=outlier_factor, jobs=capped_jobs(jobs), max_rms=max_rms)

    def bar(items, total):
        return progress(items, total=total, desc="detecting", unit="pair", quiet=quiet)

    result = run(inputs, spec, options, left=left_glob, right=right_glob,
                 left_topic=left_topic, right_topic=right_topic, pair_by=pair_by, progress=bar)
    if report_dir:
        from cgavs.pipelines.calibrate_report import write_report

        write_report(report_dir, result)
    write_calibration(output, result.calibration)
    for name, reason in result.skipped:
        if not quiet:
            click.echo(f"cgavs: skipped {name}: {reason}", err=True)
    for d in result.solution.dropped:
        if not quiet:
            click.echo(f"cgavs: dropped {d.name}: {d.reason}", err=True)
    for warning in result.warnings:
        warn(warning)  # also with --quiet
    summary(result.summary(), quiet)
