"""``cgavs synth``: synthetic rigs, calibration board views and scenes with exact truth."""

from __future__ import annotations

import click

from cgavs.commands._common import quiet_option, summary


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
@click.argument("output", type=click.Path(dir_okay=False))
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--width", type=click.IntRange(16), default=640, show_default=True)
@click.option("--height", type=click.IntRange(16), default=480, show_default=True)
@quiet_option
def rig_cmd(output: str, seed: int, width: int, height: int, quiet: bool) -> None:
    """Write a plausible random stereo rig (calibration YAML) to OUTPUT.

    \b
    Example:
      cgavs synth rig rig.yaml --seed 1
    """
    from cgavs.io.calibration import read_calibration
    from cgavs.pipelines.synth import synth_rig

    synth_rig(output, seed=seed, width=width, height=height)
    calib = read_calibration(output)
    summary(f"wrote {output}: {width}x{height} rig, fx {calib.left.fx:.1f}/{calib.right.fx:.1f} px, "
            f"baseline {calib.baseline * 100:.1f} cm", quiet)
