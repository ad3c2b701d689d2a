"""``cgavs synth`` pipelines: rig, calibration board views and symmetric-object scenes, to files."""

from __future__ import annotations

import os
from pathlib import Path

from cgavs.io.calibration import write_calibration
from cgavs.synth.rig import random_rig


def synth_rig(output: str | os.PathLike[str], *, seed: int = 0, width: int = 640,
              height: int = 480) -> Path:
    """Write a random plausible rig (calibration YAML) to ``output``."""
    write_calibration(output, random_rig(seed, width, height))
    return Path(output)
