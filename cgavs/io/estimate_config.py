"""``configs/estimate.yaml``: the per-image vision settings of ``cgavs estimate``.

:func:`load_estimate_config` reads the YAML (or only defaults with ``path=None``), applies
command-line overrides, validates everything with :func:`cgavs.io.config.validate` (unknown keys
and wrong types are one-line :class:`~cgavs.errors.ConfigError` s) and returns the frozen
:class:`EstimateParams`. The keys, their defaults and meanings are :data:`SCHEMA` (and the
commented ``configs/estimate.yaml``).

Overrides are a dict of dotted keys (``{"symmetry.theta_step_deg": 0.25}``) plus three
shorthands for the command line: ``color`` (a preset name: red, orange, yellow, green, cyan,
blue, magenta), ``hsv_lower`` and ``hsv_upper`` (``"H,S,V"`` strings or 3 numbers, OpenCV ranges:
H 0-179, S and V 0-255; a lower H above the upper H wraps through red). A ``color`` override
replaces the file's ``hsv_lower``/``hsv_upper``; ``hsv_lower``/``hsv_upper`` overrides (both
needed) replace any colour.
"""

from __future__ import annotations

import os
from dataclasses import fields
from typing import Any

from cgavs.errors import ConfigError
from cgavs.io.config import Field, load_yaml, validate
from cgavs.vision.edges import EdgeParams
from cgavs.vision.occlusion import OcclusionParams
from cgavs.vision.params import EstimateParams, SegmentationParams, TrackingParams
from cgavs.vision.plate import PlateParams
from cgavs.vision.segmentation import COLOR_PRESETS
from cgavs.vision.symmetry import MAX_VOTE_CELLS, SymmetryParams

__all__ = ["SCHEMA", "EstimateParams", "SegmentationParams", "TrackingParams", "load_estimate_config",
           "parse_hsv"]


def _one_of(*names: str):
    def check(v: Any) -> str | None:
        return None if v in names else f"must be one of {', '.join(names)}, got {v!r}"
    return check


def _hsv_check(v: Any) -> str | None:
    if v is None:
        return None
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in v)):
        return f"expected [H, S, V] (three integers), got {v!r}"
    if not 0 <= v[0] <= 179:
        return f"H must be in 0..179 (OpenCV hue), got {v[0]}"
    if not (0 <= v[1] <= 255 and 0 <= v[2] <= 255):
        return f"S and V must be in 0..255, got {v[1]}, {v[2]}"
    return None


_SYM_DOC = {
    "theta_step_deg": "fine angle bin (degrees)",
    "r_step": "r bin (pixels)",
    "row_width": "width of the rotated rows in which pixels are paired (pixels)",
    "min_pair_dist": "pairs closer than this are not voted (pixels)",
    "max_pair_dist": "pairs further apart than this are not voted (pixels)",
    "gradient_power": "exponent of the mirror weight of the gradient angles (0: off)",
    "min_edge_angle_deg": "a pixel pairs only across rows its edge crosses at least this steeply (deg)",
    "blur_sigma": "Gaussian blur of the accumulator before peak picking (bins)",
    "max_points": "more edge pixels than this: a uniform subsample is voted (and reported)",
    "coarse_theta_step_deg": "angle bin of the global coarse pass (degrees)",
    "coarse_row_width": "row width of the coarse pass (pixels)",
    "coarse_r_step": "r bin of the coarse pass (pixels)",
    "coarse_max_points": "at most this many pixels in the coarse pass (uniform subsample)",
    "coarse_min_points": "the coarse pass keeps 1/coarse_row_width of the pixels, but at least this many",
    "coarse_band": "coarse pass: only pairs with midpoints within this x rms radius of a line "
                   "through the centroid (0: all)",
    "coarse_candidates": "coarse peaks refined by a fine pass",
    "coarse_keep_ratio": "a further coarse peak is a candidate only with this fraction of the best votes",
    "fine_window_deg": "half width of each fine pass around a coarse peak (degrees)",
    "fine_band": "fine pass: only pairs with midpoints this close to the coarse line (px, 0: all)",
    "refine": "none | midpoints (line through the winning pairs' midpoints) | homology (then "
              "minimise the perspective mirror distance, see cgavs/vision/refine.py)",
    "rerank": "none | reflection | homology: pick the candidate line whose mirror map (plain or "
              "perspective) best maps the edges onto themselves",
    "rerank_cap": "distance cap of the mirror-map cost (pixels)",
    "search_span_deg": "refinement also starts from the best line of a grid +- this around the vote's "
                       "line (degrees, 0: off)",
    "search_span_px": "... and +- this shift of it (pixels)",
    "search_min_cost": "... only when the line refined from the vote costs more than this "
                       "(pixels, 0: always)",
    "polish_cap": "cost cap of a last, finer refinement (pixels, 0: off)",
    "min_score": "a peak with a lower normalised score gives status no_symmetry",
}


def _between(lo: float, hi: float, low_open: bool = False):
    """A check: ``lo <= v <= hi`` (``lo < v`` with ``low_open``)."""
    def check(v: Any) -> str | None:
        ok = (lo < v if low_open else lo <= v) and v <= hi
        return None if ok else f"must be {'>' if low_open else '>='} {lo:g} and <= {hi:g}, got {v:g}"
    check.range_text = _range_text(lo, hi, low_open)  # type: ignore[attr-defined]
    return check


def _range_text(lo: float, hi: float, low_open: bool = False) -> str:
    """``[lo, hi]`` (``(lo, hi]`` with ``low_open``), as the docs and configs/estimate.yaml show it."""
    return f"{'(' if low_open else '['}{lo:g}, {hi:g}]"


def _optional(check):
    """``check`` that also accepts ``None`` (null)."""
    def opt(v: Any) -> str | None:
        return None if v is None else check(v)
    opt.range_text = check.range_text + " or null"  # type: ignore[attr-defined]
    return opt


def _field(typ, default, check, doc: str) -> Field:
    """A :class:`Field` whose doc string ends with the range of its check (when it has one)."""
    rng = getattr(check, "range_text", None)
    return Field(typ, default, check, doc=f"{doc}; {rng}" if rng else doc)


#: Bounds of every numeric key (see :data:`SCHEMA`): what the vision code allocates or loops
#: over grows with these, so none may make one image take gigabytes or minutes.
#:
#: * segmentation kernels: an elliptical kernel of ``k`` px costs ~k^2 per pixel (k = 51:
#:   30 ms for 640 x 480; ``close_px: 100000`` ran for ever, ``open_px: 1e9`` was OpenCV's
#:   'Insufficient memory'); areas at most 10^10 px (a 100000 x 100000 image).
#: * ``edges.subpixel_sigma``: the blur's kernel and box margin are ~4 sigma (1e6 was
#:   std::bad_alloc); Canny thresholds above 2000 find nothing (the largest 3x3 Sobel L2
#:   magnitude of an 8-bit image is 4 * 255 * sqrt(2) = 1443).
#: * symmetry: the vote's arrays are (angle bins) x (pixels) (``theta_step_deg: 1e-9`` asked
#:   for 17 TiB), the accumulator has ``2 radius / r_step`` columns, the key packs
#:   ``2 radius / row_width`` rows, the blur's kernel is ~8 sigma bins, the grid search costs
#:   ``(2 span_deg / 1.5 + 1) (2 span_px / 2 + 1)`` lines; windows beyond 90 degrees are the whole
#:   half circle; ``r`` is quantised to 1/4 px, so finer r bins only cost. Across keys
#:   (:func:`_check_vote_sizes`): a pass has at most :data:`MAX_ANGLE_BINS` angle bins and
#:   (angle bins) x (its pixel limit) at most :data:`MAX_VOTE_CELLS` (the defaults: fine 9 x
#:   5000, coarse 60 x 600; 2e6 cells are ~100 MB of keys).
#: * caps and costs in pixels at most 100 (the mirror cost is a mean distance capped there).
MAX_ANGLE_BINS = 2001
_BOUNDS: dict[str, dict[str, Any]] = {
    "segmentation": {"open_px": _between(0, 51), "close_px": _between(0, 51),
                     "min_area_px": _between(1, 10**10)},
    "edges": {"canny_low": _between(0, 2000), "canny_high": _between(0, 2000),
              "sobel_threshold": _between(0, 1, low_open=True), "subpixel_sigma": _between(0, 10)},
    "symmetry": {
        "theta_step_deg": _between(0.01, 45), "r_step": _between(0.25, 100),
        "row_width": _between(0.1, 4), "min_pair_dist": _between(0, 100000),
        "max_pair_dist": _between(0, 100000, low_open=True), "gradient_power": _between(0, 10),
        "min_edge_angle_deg": _between(0, 90), "blur_sigma": _between(0, 10),
        "max_points": _between(10, 20000), "coarse_theta_step_deg": _between(0.1, 45),
        "coarse_row_width": _between(0.1, 4), "coarse_r_step": _between(0.25, 100),
        "coarse_max_points": _between(10, 20000), "coarse_min_points": _between(10, 20000),
        "coarse_band": _between(0, 10), "coarse_candidates": _between(1, 50),
        "coarse_keep_ratio": _between(0, 1, low_open=True), "fine_window_deg": _between(0, 90),
        "fine_band": _between(0, 1000), "rerank_cap": _between(0, 100, low_open=True),
        "search_span_deg": _between(0, 90), "search_span_px": _between(0, 100),
        "search_min_cost": _between(0, 100), "polish_cap": _between(0, 100),
        "min_score": _between(0, 1),
    },
    "tracking": {"theta_window_deg": _optional(_between(0, 90, low_open=True)),
                 "reacquire_cost": _optional(_between(0, 100))},
    "plate": {"min_face_share": _between(0, 1, low_open=True), "band_sigmas": _between(0, 100, low_open=True),
              "rounds": _between(1, 10), "cap": _between(0, 100, low_open=True)},
    "occlusion": {"min_cost": _between(0, 100), "min_field_cost": _between(0, 100),
                  "margin": _between(0, 100), "min_turn_deg": _between(0, 90)},
}


def _sym_field(f) -> Field:
    checks = {"refine": _one_of("none", "midpoints", "homology"),
              "rerank": _one_of("none", "reflection", "homology"), **_BOUNDS["symmetry"]}
    typ = {float: float, int: int, str: str}[type(f.default)]
    return _field(typ, f.default, checks[f.name], _SYM_DOC.get(f.name, ""))


_EDGE = EdgeParams()
_PLATE = PlateParams()
_OCC = OcclusionParams()

#: The schema of configs/estimate.yaml (section -> key -> Field).
SCHEMA: dict[str, Any] = {
    "segmentation": {
        "color": Field((str, type(None)), "red", None,
                       doc="preset: " + ", ".join(COLOR_PRESETS) + " (ignored if hsv_lower/upper set)"),
        "hsv_lower": Field((list, type(None)), None, _hsv_check, doc="[H, S, V] lower bound"),
        "hsv_upper": Field((list, type(None)), None, _hsv_check, doc="[H, S, V] upper bound"),
        "open_px": _field(int, 3, _BOUNDS["segmentation"]["open_px"], "opening kernel (pixels, 0: off)"),
        "close_px": _field(int, 5, _BOUNDS["segmentation"]["close_px"], "closing kernel (pixels, 0: off)"),
        "min_area_px": _field(int, 200, _BOUNDS["segmentation"]["min_area_px"],
                              "smallest component accepted (pixels)"),
        "component": Field(str, "nearest", _one_of("largest", "nearest"),
                           doc="largest, or nearest to the previous frame's centre "
                               "(among those of >= 10 % of its area)"),
        "coarse_first": Field(bool, True, None,
                              doc="find the object at half resolution, then segment its box"),
    },
    "edges": {
        "method": Field(str, _EDGE.method, _one_of("canny", "sobel"), doc="edge operator"),
        "source": Field(str, _EDGE.source, _one_of("mask", "image"),
                        doc="edges of the binary mask, or of the masked grey image"),
        "canny_low": _field(float, _EDGE.canny_low, _BOUNDS["edges"]["canny_low"], "Canny low threshold"),
        "canny_high": _field(float, _EDGE.canny_high, _BOUNDS["edges"]["canny_high"], "Canny high threshold"),
        "sobel_threshold": _field(float, _EDGE.sobel_threshold, _BOUNDS["edges"]["sobel_threshold"],
                                  "Sobel: fraction of the largest gradient magnitude"),
        "subpixel": Field(bool, _EDGE.subpixel, None,
                          doc="move edge pixels to the colour-gradient maximum across the edge"),
        "subpixel_sigma": _field(float, _EDGE.subpixel_sigma, _BOUNDS["edges"]["subpixel_sigma"],
                                 "Gaussian smoothing before the sub-pixel search (pixels)"),
    },
    "symmetry": {f.name: _sym_field(f) for f in fields(SymmetryParams)},
    "tracking": {
        "theta_window_deg": _field((float, type(None)), None, _BOUNDS["tracking"]["theta_window_deg"],
                                   "search only +- this around the previous frame's angle (degrees)"),
        "hold_window": Field(bool, True, None,
                             doc="keep the result inside the window (false: the window only seeds "
                                 "the search)"),
        "reacquire_cost": _field((float, type(None)), 0.6, _BOUNDS["tracking"]["reacquire_cost"],
                                 "held window: above this mirror cost (px) search globally too, "
                                 "keep the cheaper line (null: never)"),
    },
    "plate": {
        "enabled": Field(bool, _PLATE.enabled, None,
                         doc="find a thick plate's flat face and refit both lines on its outline "
                             "under one mirror plane (docs/vision.md, plates)"),
        "min_face_share": _field(float, _PLATE.min_face_share, _BOUNDS["plate"]["min_face_share"],
                                 "the face covers at least this share of the object in both images"),
        "band_sigmas": _field(float, _PLATE.band_sigmas, _BOUNDS["plate"]["band_sigmas"],
                              "the face's brightness band around its fitted plane, in noise sigmas"),
        "rounds": _field(int, _PLATE.rounds, _BOUNDS["plate"]["rounds"],
                         "refits of the two lines, each under the mirror plane of the lines before"),
        "cap": _field(float, _PLATE.cap, _BOUNDS["plate"]["cap"], "cap of the face's mirror cost (pixels)"),
    },
    "occlusion": {
        "enabled": Field(bool, _OCC.enabled, None,
                         doc="second search on an occluder-aware mirror cost when the line is poorly "
                             "matched (cgavs/vision/occlusion.py)"),
        "min_cost": _field(float, _OCC.min_cost, _BOUNDS["occlusion"]["min_cost"],
                           "look for an occluder only above this mirror cost of the line (pixels)"),
        "min_field_cost": _field(float, _OCC.min_field_cost, _BOUNDS["occlusion"]["min_field_cost"],
                                 "search again only if the line costs more than this on the "
                                 "occluder-aware field (pixels)"),
        "margin": _field(float, _OCC.margin, _BOUNDS["occlusion"]["margin"],
                         "keep the second line if it is cheaper by more than this there (pixels)"),
        "min_turn_deg": _field(float, _OCC.min_turn_deg, _BOUNDS["occlusion"]["min_turn_deg"],
                               "... and turned by at least this from the first line (degrees)"),
    },
    "diagnostics": {
        "keep_mask": Field(bool, True, None, doc="return the component mask (for overlays)"),
    },
}


_SHORTHAND = {"color": "segmentation.color", "hsv_lower": "segmentation.hsv_lower",
              "hsv_upper": "segmentation.hsv_upper"}
_FLAG = {"color": "--color", "hsv_lower": "--hsv-lower", "hsv_upper": "--hsv-upper"}


def parse_hsv(text: Any, flag: str = "--hsv") -> list[int]:
    """``"H,S,V"`` (or 3 numbers) -> ``[H, S, V]``, checked against OpenCV's ranges."""
    if isinstance(text, str):
        parts = [p.strip() for p in text.split(",")]
        try:
            vals = [int(p) for p in parts]
        except ValueError:
            raise ConfigError(None, flag, f"expected H,S,V (three integers), got {text!r}") from None
    else:
        try:
            vals = [int(v) for v in text]
        except (TypeError, ValueError):
            raise ConfigError(None, flag, f"expected H,S,V (three integers), got {text!r}") from None
    problem = _hsv_check(vals)
    if problem:
        raise ConfigError(None, flag, problem)
    return vals


def _apply_overrides(cfg: dict, overrides: dict[str, Any]) -> None:
    if "color" in overrides and not ({"hsv_lower", "hsv_upper"} & set(overrides)):
        cfg["segmentation"]["hsv_lower"] = cfg["segmentation"]["hsv_upper"] = None
    if ("hsv_lower" in overrides) != ("hsv_upper" in overrides):
        raise ConfigError(None, "--hsv-lower/--hsv-upper", "give both or neither")
    for key, value in overrides.items():
        if value is None:
            continue
        flag = _FLAG.get(key, key)
        dotted = _SHORTHAND.get(key, key)
        if key in ("hsv_lower", "hsv_upper"):
            value = parse_hsv(value, flag)
        section, _, name = dotted.partition(".")
        spec = SCHEMA.get(section, {}).get(name) if name else None
        if not isinstance(spec, Field):
            raise ConfigError(None, flag, "unknown setting")
        try:
            validate({name: value}, {name: spec}, None)
        except ConfigError as exc:
            raise ConfigError(None, flag, exc.message.partition(": ")[2]) from None
        cfg[section][name] = float(value) if spec.type is float and isinstance(value, int) else value


def _check_vote_sizes(cfg: dict, path: str | os.PathLike[str] | None) -> None:
    """The sizes of the detector's votes that several keys set together (see :data:`_BOUNDS`):
    the fine pass (``2 fine_window_deg / theta_step_deg + 1`` angle bins, also the tracking
    window's) on up to ``max_points`` pixels, the coarse pass (``180 / coarse_theta_step_deg``
    bins) on up to ``coarse_max_points``. A ``ConfigError`` naming the window or step key."""
    sym, trk = cfg["symmetry"], cfg["tracking"]
    step = sym["theta_step_deg"]
    fine = 2 * round(sym["fine_window_deg"] / step) + 1
    if sym["rerank"] == "none":  # no ranking: every coarse candidate gets its fine window
        fine = min(sym["coarse_candidates"] * fine, round(180.0 / step) + fine)
    passes = [("symmetry.fine_window_deg", fine, sym["max_points"], "max_points", "symmetry.theta_step_deg")]
    if trk["theta_window_deg"] is not None:
        passes.append(("tracking.theta_window_deg", 2 * max(round(trk["theta_window_deg"] / step), 1) + 1,
                       sym["max_points"], "max_points", "symmetry.theta_step_deg"))
    passes.append(("symmetry.coarse_theta_step_deg", max(round(180.0 / sym["coarse_theta_step_deg"]), 1),
                   sym["coarse_max_points"], "coarse_max_points", "symmetry.coarse_theta_step_deg"))
    for key, bins, points, pname, step_key in passes:
        if bins > MAX_ANGLE_BINS:
            raise ConfigError(path, key, f"{bins} angle bins of {step_key} in one vote, more than "
                                         f"{MAX_ANGLE_BINS}: use a coarser step or a narrower window")
        if bins * points > MAX_VOTE_CELLS:
            raise ConfigError(path, key, f"{bins} angle bins x symmetry.{pname} {points} = "
                                         f"{bins * points} vote cells, more than {MAX_VOTE_CELLS}: use a "
                                         f"coarser step, a narrower window or fewer points")


def load_estimate_config(path: str | os.PathLike[str] | None,
                         overrides: dict[str, Any] | None = None) -> EstimateParams:
    """Read ``path`` (None: defaults only), apply ``overrides`` and validate; see the module
    docstring. Raises :class:`ConfigError` (one line, naming the file and the key)."""
    data = load_yaml(path) if path is not None else {}
    cfg = validate(data, SCHEMA, path)
    _apply_overrides(cfg, dict(overrides or {}))
    seg = cfg["segmentation"]
    lo, hi = seg["hsv_lower"], seg["hsv_upper"]
    if (lo is None) != (hi is None):
        raise ConfigError(path, "segmentation.hsv_lower", "hsv_lower and hsv_upper go together")
    if lo is not None:
        if lo[1] > hi[1] or lo[2] > hi[2]:
            given = "hsv_lower" in (overrides or {})  # from --hsv-lower/--hsv-upper: a usage error
            raise ConfigError(None if given else path,
                              "--hsv-lower/--hsv-upper" if given else "segmentation.hsv_lower",
                              f"S and V lower bounds ({lo[1]}, {lo[2]}) above the upper ones "
                              f"({hi[1]}, {hi[2]})")
        lower, upper, color = tuple(lo), tuple(hi), None
    else:
        color = seg["color"]
        if color not in COLOR_PRESETS:
            where = "--color" if "color" in (overrides or {}) else "segmentation.color"
            what = "no colour (null)" if color is None else f"unknown colour {color!r}"
            raise ConfigError(None if where == "--color" else path, where,
                              f"{what} (presets: {', '.join(COLOR_PRESETS)}; or give hsv_lower and "
                              "hsv_upper)")
        lower, upper = COLOR_PRESETS[color]
    sym = cfg["symmetry"]
    if not sym["min_pair_dist"] < sym["max_pair_dist"]:
        raise ConfigError(path, "symmetry.min_pair_dist",
                          f"must be below symmetry.max_pair_dist ({sym['min_pair_dist']:g} >= "
                          f"{sym['max_pair_dist']:g}: no pair could vote)")
    _check_vote_sizes(cfg, path)
    edges = cfg["edges"]
    if edges["canny_low"] > edges["canny_high"]:
        raise ConfigError(path, "edges.canny_low", f"must not exceed edges.canny_high "
                                                   f"({edges['canny_low']:g} > {edges['canny_high']:g})")
    return EstimateParams(
        segmentation=SegmentationParams(hsv_lower=lower, hsv_upper=upper, color=color,
                                        open_px=seg["open_px"], close_px=seg["close_px"],
                                        min_area_px=seg["min_area_px"], component=seg["component"],
                                        coarse_first=seg["coarse_first"]),
        edges=EdgeParams(**cfg["edges"]),
        symmetry=SymmetryParams(**sym),
        tracking=TrackingParams(**cfg["tracking"]),
        plate=PlateParams(**cfg["plate"]),
        occlusion=OcclusionParams(**cfg["occlusion"]),
        keep_mask=cfg["diagnostics"]["keep_mask"],
    )
