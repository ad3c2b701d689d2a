"""``cgavs synth``: synthetic rigs, calibration board views and scenes with exact truth."""

from __future__ import annotations

import click

from cgavs.commands._common import FiniteFloat, check_file_name, check_outputs, quiet_option, summary
from cgavs.io.source_types import FPS_RANGE
from cgavs.text import counted

#: Bounds of the size and count options (usage errors, exit 2). Views are rendered in row
#: blocks, so memory is about 5 bytes a pixel a view (its uint8 image and masks) plus ~100 MB
#: whatever the size (docs/synth.md, "Memory"); 16384 px a side keeps a frame to minutes
#: (--width 1000000 wrote a rig that synth scenes then died on with 'unexpected MemoryError');
#: counts are capped where a run would take hours.
MIN_SIDE, MAX_SIDE = 16, 16384
MAX_COUNT = 100_000  # synth scenes --count (~50 pairs/s at 640 x 480: about half an hour)
MAX_VIEWS = 1000  # synth calibration --views
MAX_BOARD = 50  # synth calibration --cols/--rows (inner corners)
MAX_SQUARE = 1.0  # synth calibration --square (m)


def _output_option(folder: bool) -> click.Option:
    """``-o/--output``, the same as the positional OUTPUT (every other command takes ``-o``)."""
    return click.option("-o", "--output", "output_opt", default=None,
                        type=click.Path(file_okay=not folder, dir_okay=folder),
                        help="Same as the positional " + ("OUT_DIR." if folder else "OUTPUT."))


def _one_output(positional: str | None, option: str | None, name: str) -> str:
    """The output given either way (both only if they agree); a usage error otherwise.
    A folder output (``OUT_DIR``) cannot be ``-``."""
    if positional is None and option is None:
        raise click.UsageError(f"give the output: {name} or -o/--output")
    if positional is not None and option is not None and positional != option:
        raise click.UsageError(f"two outputs given: {name} {positional!r} and -o {option!r}")
    out = positional if positional is not None else option
    if name == "OUT_DIR" and out == "-":
        raise click.UsageError("OUT_DIR is a folder; '-' (stdout) is for tables only")
    if name != "OUT_DIR":
        check_file_name(name, out)
    return out


def _check_out_dir(out_dir: str, marker: str, rig: str) -> None:
    """OUT_DIR must not hold the ``rig`` it reads (a usage error: the folder is replaced as a
    whole, and a ``.yaml`` beside the rig.yaml it writes was taken for an earlier output and
    deleted); an existing non-empty OUT_DIR is replaced only when it holds ``marker`` (the
    truth file every earlier output of the command has): a folder of the user's images is
    refused (exit 1, before any rendering) instead of replaced."""
    from cgavs.io.atomic import check_output

    check_outputs({"OUT_DIR": out_dir}, {"rig": rig}, folders={"OUT_DIR"})
    check_output(out_dir, folder=True, requires=(marker,))


@click.group()
def synth() -> None:
    """Synthetic data with exact ground truth.

    \b
    Example:
      cgavs synth rig rig.yaml --seed 1
      cgavs synth calibration calib_views/ --rig rig.yaml --board chessboard --views 15
      cgavs synth scenes scenes/ --rig rig.yaml --count 20 --mcap
    """


@synth.command("rig")
@click.argument("output", required=False, type=click.Path(dir_okay=False))
@_output_option(folder=False)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Random seed (>= 0).")
@click.option("--width", type=click.IntRange(MIN_SIDE, MAX_SIDE), default=640, show_default=True,
              help="Image width (px, 16 to 16384).")
@click.option("--height", type=click.IntRange(MIN_SIDE, MAX_SIDE), default=480, show_default=True,
              help="Image height (px, 16 to 16384).")
@quiet_option
def rig_cmd(output: str | None, output_opt: str | None, seed: int, width: int, height: int,
            quiet: bool) -> None:
    """Write a plausible random stereo rig (calibration YAML) to OUTPUT ('-': stdout).

    \b
    Example:
      cgavs synth rig rig.yaml --seed 1
      cgavs synth rig -o rig.yaml --seed 1
    """
    from cgavs.pipelines.synth import synth_rig

    output = _one_output(output, output_opt, "OUTPUT")
    calib = synth_rig(output, seed=seed, width=width, height=height)
    summary(f"wrote {output}: {width}x{height} rig, fx {calib.left.fx:.1f}/{calib.right.fx:.1f} px, "
            f"baseline {calib.baseline * 100:.1f} cm", quiet)


@synth.command("scenes")
@click.argument("out_dir", required=False, type=click.Path(file_okay=False))
@_output_option(folder=True)
@click.option("--rig", "rig", required=True, type=click.Path(dir_okay=False),
              help="Rig calibration YAML (e.g. from 'cgavs synth rig').")
@click.option("--count", type=click.IntRange(1, MAX_COUNT), default=20, show_default=True,
              help="Stereo frames (1 to 100000).")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Random seed (>= 0).")
@click.option("--mcap", is_flag=True, help="Also write OUT_DIR/scenes.mcap (ROS 2 images).")
@click.option("--format", "fmt", type=click.Choice(["png", "jpg"]), default="png", show_default=True,
              help="Image file format.")
@click.option("--fps", type=FiniteFloat(*FPS_RANGE), default=10.0, show_default=True,
              help="Frame rate of the stamps (0.001 to 1e6).")
@click.option("--occlusion", type=FiniteFloat(0, 1), default=0.3, show_default=True,
              help="Probability of a distractor in front of the object.")
@click.option("--colour", "--color", "colour", default="red", show_default=True,
              type=click.Choice(["red", "orange", "yellow", "green", "cyan", "blue", "magenta", "random"]),
              help="Object colour (the estimate presets), or random per frame.")
@click.option("--motion", type=click.Choice(["none", "smooth"]), default="none", show_default=True,
              help="none: an independent random scene per frame; smooth: one scene whose object "
                   "moves smoothly from frame to frame (a sequence for tracking).")
@quiet_option
def scenes_cmd(out_dir: str | None, output_opt: str | None, rig: str, count: int, seed: int,
               mcap: bool, fmt: str, fps: float, occlusion: float, colour: str, motion: str,
               quiet: bool) -> None:
    """Render stereo frames of a coloured symmetric object with exact truth into OUT_DIR.

    Writes OUT_DIR/left/NNNN.png, OUT_DIR/right/NNNN.png, OUT_DIR/truth.json (one object
    per frame: axis_point, axis_dir, mass_centre, colour, hue, left_line, right_line, ...)
    and OUT_DIR/rig.yaml; with --mcap also OUT_DIR/scenes.mcap.

    \b
    Example:
      cgavs synth scenes scenes/ --rig rig.yaml --count 20 --seed 3 --mcap
      cgavs synth scenes --rig rig.yaml --count 5 -o scenes/
      cgavs synth scenes seq/ --rig rig.yaml --count 100 --motion smooth
    """
    import time

    from cgavs.commands._common import progress
    from cgavs.pipelines.synth import synth_scenes

    out_dir = _one_output(out_dir, output_opt, "OUT_DIR")
    _check_out_dir(out_dir, "truth.json", rig)

    t0 = time.perf_counter()
    truth = synth_scenes(out_dir, rig, count=count, seed=seed, mcap=mcap, fmt=fmt, fps=fps,
                         occlusion_prob=occlusion, colour=None if colour == "random" else colour,
                         motion=motion,
                         progress=lambda it: progress(it, total=count, desc="render", unit="pair",
                                                      quiet=quiet))
    dt = time.perf_counter() - t0
    # frames with more than 3 % of the object hidden by another body in either view (an object
    # that is not in front of both cameras is refused while placing it, so --occlusion 0 gives 0)
    occluded = sum(1 for r in truth if min(r["left_visible"], r["right_visible"]) < 0.97)
    summary(f"wrote {out_dir}: {counted(len(truth), 'stereo frame')} ({occluded} partly occluded), "
            f"{len(truth) / dt:.1f} pairs/s" + (", scenes.mcap" if mcap else ""), quiet)


@synth.command("calibration")
@click.argument("out_dir", required=False, type=click.Path(file_okay=False))
@_output_option(folder=True)
@click.option("--rig", "rig", required=True, type=click.Path(dir_okay=False),
              help="Rig calibration YAML (e.g. from 'cgavs synth rig').")
@click.option("--board", type=click.Choice(["chessboard", "charuco"]), default="chessboard",
              show_default=True)
@click.option("--views", type=click.IntRange(1, MAX_VIEWS), default=15, show_default=True,
              help="Stereo views (1 to 1000).")
@click.option("--cols", type=click.IntRange(2, MAX_BOARD), default=9, show_default=True,
              help="Inner corners per row (2 to 50).")
@click.option("--rows", type=click.IntRange(2, MAX_BOARD), default=6, show_default=True,
              help="Inner corners per column (2 to 50).")
@click.option("--square", type=FiniteFloat(1e-4, MAX_SQUARE), default=0.025, show_default=True,
              help="Square size (m, 0.0001 to 1).")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Random seed (>= 0).")
@click.option("--format", "fmt", type=click.Choice(["png", "jpg"]), default="png", show_default=True)
@quiet_option
def calibration_cmd(out_dir: str | None, output_opt: str | None, rig: str, board: str, views: int,
                    cols: int, rows: int, square: float, seed: int, fmt: str, quiet: bool) -> None:
    """Render stereo calibration-board views with exact truth into OUT_DIR.

    Boards at various distances, tilts and positions (about 20 % partly out of view), with
    the rig's lens distortion, blur, noise and uneven lighting. Writes OUT_DIR/left/NNNN.png,
    OUT_DIR/right/NNNN.png, OUT_DIR/rig.yaml and OUT_DIR/truth.yaml (the rig, the board and
    every board pose with its projected corners).

    \b
    Example:
      cgavs synth calibration views/ --rig rig.yaml --board chessboard --views 15
      cgavs calibrate views/ --cols 9 --rows 6 --square 0.025 -o calib.yaml
      cgavs synth calibration cviews/ --rig rig.yaml --board charuco --views 10
      cgavs calibrate cviews/ --board-config cviews/truth.yaml -o calib.yaml
    """
    from cgavs.commands._common import progress
    from cgavs.pipelines.synth import synth_calibration

    out_dir = _one_output(out_dir, output_opt, "OUT_DIR")
    _check_out_dir(out_dir, "truth.yaml", rig)

    truth = synth_calibration(out_dir, rig, board=board, views=views, seed=seed, cols=cols, rows=rows,
                              square=square, fmt=fmt,
                              progress=lambda it: progress(it, total=views, desc="render", unit="view",
                                                           quiet=quiet))
    partial = sum(1 for v in truth["views"] if v["partial"])
    summary(f"wrote {out_dir}: {views} stereo {board} views ({partial} partly out of view)", quiet)
