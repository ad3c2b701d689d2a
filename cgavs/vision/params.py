"""The resolved settings of the per-image analysis (what :func:`cgavs.vision.features.analyse_image`
takes): frozen dataclasses of the vision layer. :mod:`cgavs.io.estimate_config` reads and
validates ``configs/estimate.yaml`` into them (the core does not read files)."""

from __future__ import annotations

from dataclasses import dataclass, field

from cgavs.vision.edges import EdgeParams
from cgavs.vision.occlusion import OcclusionParams
from cgavs.vision.plate import PlateParams
from cgavs.vision.segmentation import COLOR_PRESETS, HSV
from cgavs.vision.symmetry import SymmetryParams


@dataclass(frozen=True)
class SegmentationParams:
    """Resolved colour range (OpenCV HSV) and clean-up settings."""

    hsv_lower: HSV = COLOR_PRESETS["red"][0]
    hsv_upper: HSV = COLOR_PRESETS["red"][1]
    color: str | None = "red"
    open_px: int = 3
    close_px: int = 5
    min_area_px: int = 200
    component: str = "nearest"
    coarse_first: bool = True


@dataclass(frozen=True)
class TrackingParams:
    """The authors' tracking mode: search only +- ``theta_window_deg`` (degrees) around the
    previous frame's angle; with ``hold_window`` the result stays inside the window (to half an
    angle bin), without it the window only seeds the search and the refinement may leave it
    (what the stereo re-detection uses: its candidates are checked against the other camera).
    ``None``: the global search every frame. ``reacquire_cost`` (px, held windows only): when
    the line found in the window has a mirror cost above it (or none was found), the global
    search runs too and the line of lower cost wins, so a track that has locked onto a wrong
    line (an occluded start, a wrong re-detection) is given up as soon as the right line is
    clearly better; ``None`` never searches outside the window."""

    theta_window_deg: float | None = None
    hold_window: bool = True
    reacquire_cost: float | None = 0.6


@dataclass(frozen=True)
class EstimateParams:
    """Everything :func:`cgavs.vision.features.analyse_image` needs."""

    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    edges: EdgeParams = field(default_factory=EdgeParams)
    symmetry: SymmetryParams = field(default_factory=SymmetryParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    plate: PlateParams = field(default_factory=PlateParams)
    occlusion: OcclusionParams = field(default_factory=OcclusionParams)
    keep_mask: bool = True
