"""configs/estimate.yaml: loading, defaults, command-line overrides, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cgavs.errors import ConfigError
from cgavs.io.estimate_config import SCHEMA, EstimateParams, load_estimate_config
from cgavs.vision.segmentation import COLOR_PRESETS

ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "est.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_shipped_config_is_the_defaults_and_documents_every_key() -> None:
    path = ROOT / "configs" / "estimate.yaml"
    assert load_estimate_config(path, {}) == load_estimate_config(None, {})
    data = yaml.safe_load(path.read_text())
    assert set(data) == set(SCHEMA)
    for sec, fields in SCHEMA.items():
        assert set(data[sec]) == set(fields), sec
    text = path.read_text()
    for fields in SCHEMA.values():
        for key in fields:
            line = next(ln for ln in text.splitlines() if ln.strip().startswith(key + ":"))
            assert "#" in line, key  # every key carries a comment


def test_every_numeric_key_has_a_documented_range() -> None:
    """The bounds are in the schema's doc strings and in configs/estimate.yaml's comments,
    and the shipped defaults lie inside them."""
    text = (ROOT / "configs" / "estimate.yaml").read_text()
    for sec, fields in SCHEMA.items():
        for key, spec in fields.items():
            types = spec.type if isinstance(spec.type, tuple) else (spec.type,)
            if not ({int, float} & set(types)):
                continue
            rng = spec.check.range_text
            assert spec.doc.endswith(rng), (sec, key)
            line = next(ln for ln in text.splitlines() if ln.strip().startswith(key + ":"))
            assert line.rstrip().endswith(rng), (sec, key, line)
            if spec.default is not None:
                assert spec.check(spec.default) is None, (sec, key)


def test_params_are_frozen() -> None:
    p = load_estimate_config(None, {})
    assert isinstance(p, EstimateParams)
    with pytest.raises(AttributeError):
        p.keep_mask = False  # type: ignore[misc]


@pytest.mark.parametrize("data,key", [
    ({"symmetry": {"theta_stepdeg": 1}}, "symmetry.theta_stepdeg"),
    ({"symetry": {}}, "symetry"),
    ({"symmetry": {"theta_step_deg": "fine"}}, "symmetry.theta_step_deg"),
    ({"symmetry": {"theta_step_deg": -1}}, "symmetry.theta_step_deg"),
    ({"edges": {"method": "laplace"}}, "edges.method"),
    ({"segmentation": {"hsv_lower": [0, 0], "hsv_upper": [10, 255, 255]}}, "segmentation.hsv_lower"),
    ({"segmentation": {"hsv_lower": [180, 0, 0], "hsv_upper": [10, 255, 255]}}, "segmentation.hsv_lower"),
    ({"segmentation": {"color": "mauve"}}, "segmentation.color"),
    ({"segmentation": {"open_px": True}}, "segmentation.open_px"),
    ({"symmetry": {"min_pair_dist": 50, "max_pair_dist": 40}}, "symmetry.min_pair_dist"),
    ({"edges": {"canny_low": 200, "canny_high": 100}}, "edges.canny_low"),
    ({"symmetry": {"min_score": 2}}, "symmetry.min_score"),
    ({"symmetry": {"min_edge_angle_deg": 95}}, "symmetry.min_edge_angle_deg"),
    ({"symmetry": {"theta_step_deg": 60}}, "symmetry.theta_step_deg"),
    ({"tracking": {"reacquire_cost": -1}}, "tracking.reacquire_cost"),
    # before: accepted, then OpenCV 'Insufficient memory', std::bad_alloc, MemoryError (17 TiB),
    # all memory, or minutes to hours per image
    ({"segmentation": {"open_px": 1000000000}}, "segmentation.open_px"),
    ({"segmentation": {"close_px": 100000}}, "segmentation.close_px"),
    ({"edges": {"subpixel_sigma": 1.0e+6}}, "edges.subpixel_sigma"),
    ({"symmetry": {"r_step": 1.0e-9}}, "symmetry.r_step"),
    ({"symmetry": {"theta_step_deg": 1.0e-9}}, "symmetry.theta_step_deg"),
    ({"symmetry": {"search_span_deg": 1.0e+6, "search_span_px": 1.0e+6, "search_min_cost": 0}},
     "symmetry.search_span_deg"),
    ({"symmetry": {"search_span_px": 1.0e+6}}, "symmetry.search_span_px"),
    ({"symmetry": {"blur_sigma": 1.0e+6}}, "symmetry.blur_sigma"),
    ({"symmetry": {"fine_window_deg": 1.0e+6}}, "symmetry.fine_window_deg"),
    ({"symmetry": {"row_width": 1.0e-9}}, "symmetry.row_width"),
    ({"symmetry": {"max_points": 10**9}}, "symmetry.max_points"),
    ({"symmetry": {"coarse_candidates": 10**6}}, "symmetry.coarse_candidates"),
    ({"tracking": {"theta_window_deg": 1.0e+6}}, "tracking.theta_window_deg"),
    ({"plate": {"rounds": 10**9}}, "plate.rounds"),
    # each key within its range, together too many angle bins or vote cells
    ({"symmetry": {"theta_step_deg": 0.01, "fine_window_deg": 90}}, "symmetry.fine_window_deg"),
    ({"symmetry": {"theta_step_deg": 0.05}, "tracking": {"theta_window_deg": 60}},
     "tracking.theta_window_deg"),
    ({"symmetry": {"coarse_theta_step_deg": 0.1, "coarse_max_points": 20000}},
     "symmetry.coarse_theta_step_deg"),
])
def test_bad_file_one_line_error(tmp_path: Path, data: dict, key: str) -> None:
    p = write(tmp_path, data)
    with pytest.raises(ConfigError) as exc:
        load_estimate_config(p, {})
    msg = str(exc.value)
    assert "\n" not in msg and str(p) in msg and key in msg


def test_colour_overrides(tmp_path: Path) -> None:
    p = write(tmp_path, {"segmentation": {"hsv_lower": [40, 10, 10], "hsv_upper": [80, 255, 255]}})
    assert load_estimate_config(p, {}).segmentation.hsv_lower == (40, 10, 10)
    blue = load_estimate_config(p, {"color": "blue"}).segmentation
    assert (blue.hsv_lower, blue.hsv_upper) == COLOR_PRESETS["blue"] and blue.color == "blue"
    wrap = load_estimate_config(p, {"hsv_lower": "170,80,50", "hsv_upper": "8,255,255"}).segmentation
    assert wrap.hsv_lower == (170, 80, 50) and wrap.hsv_upper == (8, 255, 255)
    fine = load_estimate_config(None, {"symmetry.theta_step_deg": 0.25})
    assert fine.symmetry.theta_step_deg == 0.25


@pytest.mark.parametrize("overrides,flag", [
    ({"color": "mauve"}, "--color"),
    ({"hsv_lower": "1,2", "hsv_upper": "3,4,5"}, "--hsv-lower"),
    ({"hsv_lower": "a,b,c", "hsv_upper": "3,4,5"}, "--hsv-lower"),
    ({"hsv_lower": "0,0,0", "hsv_upper": "180,255,255"}, "--hsv-upper"),
    ({"hsv_lower": "0,0,0"}, "--hsv-lower"),
    ({"symmetry.nope": 1}, "symmetry.nope"),
    ({"symmetry.r_step": "x"}, "symmetry.r_step"),
])
def test_bad_override_one_line_error(overrides: dict, flag: str) -> None:
    with pytest.raises(ConfigError) as exc:
        load_estimate_config(None, overrides)
    msg = str(exc.value)
    assert "\n" not in msg and flag in msg


def test_the_fast_preset_is_the_defaults_without_plates_and_occluders() -> None:
    """configs/estimate_fast.yaml loads, switches off exactly the two tail-mending steps and
    leaves every other setting at its default."""
    import dataclasses

    fast = load_estimate_config(ROOT / "configs" / "estimate_fast.yaml", {})
    default = load_estimate_config(None, {})
    assert not fast.plate.enabled and not fast.occlusion.enabled
    assert default.plate.enabled and default.occlusion.enabled
    back = dataclasses.replace(fast, plate=default.plate, occlusion=default.occlusion)
    assert back == default
