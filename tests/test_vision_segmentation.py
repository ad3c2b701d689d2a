"""HSV segmentation, component choice, mass centre, edge pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from vision_render import outline_pixels, render

from cgavs.vision.edges import EdgeParams, edge_pixels
from cgavs.vision.lens import get_lut
from cgavs.vision.segmentation import (
    COLOR_PRESETS,
    clean_mask,
    hsv_mask,
    mass_centre,
    segment,
    select_component,
)


def bgr_of_hue(h: int, s: int = 220, v: int = 200) -> tuple[int, int, int]:
    px = cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(px[0]), int(px[1]), int(px[2])


def hue_strip() -> np.ndarray:
    """One pixel column per OpenCV hue 0..179, saturated and bright."""
    hsv = np.stack([np.arange(180), np.full(180, 220), np.full(180, 200)], 1).astype(np.uint8)
    return cv2.cvtColor(hsv[None], cv2.COLOR_HSV2BGR)


def test_red_range_wraps_through_zero() -> None:
    strip = hue_strip()
    m = hsv_mask(strip, (170, 100, 60), (10, 255, 255))[0] > 0
    hues = np.flatnonzero(m)
    # the round trip HSV->BGR->HSV may move a hue by one step; the band must wrap
    assert set(range(0, 9)) | set(range(172, 180)) <= set(hues)
    assert not (set(range(20, 160)) & set(hues))
    straight = hsv_mask(strip, (10, 100, 60), (170, 255, 255))[0] > 0  # not wrapping
    assert straight[30:150].all() and not straight[:5].any() and not straight[-3:].any()


@pytest.mark.parametrize("name", list(COLOR_PRESETS))
def test_presets_pick_their_colour(name: str) -> None:
    lo, hi = COLOR_PRESETS[name]
    centre = (lo[0] + hi[0]) / 2 if lo[0] <= hi[0] else ((lo[0] + hi[0] + 180) / 2) % 180
    img = render("bottle", (320, 240), 0.4, color=bgr_of_hue(int(round(centre))), clutter=0)
    comp = segment(img, lo, hi, 3, 5, 200)
    assert comp is not None and comp.area > 10000
    others = [n for n in COLOR_PRESETS if n != name]
    for other in others:
        c2 = segment(img, *COLOR_PRESETS[other], 3, 5, 200)
        assert c2 is None or c2.area < 0.2 * comp.area, (name, other)


def test_largest_or_nearest_component() -> None:
    big = outline_pixels("bottle", (200, 240), 0.0, size=1.2)
    small = outline_pixels("bottle", (500, 240), 0.0, size=0.6)
    img = render(outline=[big, small], seed=1)
    lo, hi = COLOR_PRESETS["red"]
    mask = clean_mask(hsv_mask(img, lo, hi), 3, 5)
    largest = select_component(mask, 200)
    assert abs(largest.bbox[0] + largest.bbox[2] / 2 - 200) < 20
    near = select_component(mask, 200, near=(510.0, 250.0))
    assert abs(near.bbox[0] + near.bbox[2] / 2 - 500) < 20
    for coarse in (True, False):  # the half-resolution search finds the same objects
        a = segment(img, lo, hi, 3, 5, 200, coarse_first=coarse)
        b = segment(img, lo, hi, 3, 5, 200, near=(510.0, 250.0), coarse_first=coarse)
        assert a.bbox == largest.bbox and a.area == largest.area
        assert b.bbox == near.bbox and b.area == near.area
    assert segment(img, lo, hi, 3, 5, 10 ** 6) is None


def test_mass_centre_undistorted() -> None:
    K = np.array([[500.0, 0, 330], [0, 500.0, 230], [0, 0, 1]])
    dist = np.array([-0.3, 0.1, 0.0, 0.0, 0.0])
    c = (470.0, 120.0)  # near a corner, where barrel distortion shifts the raw centroid
    img = render("ellipse", c, 0.5, size=0.8, camera=(K, dist), clutter=0)
    lut = get_lut(K, dist, img.shape[:2])
    comp = segment(img, *COLOR_PRESETS["red"], 3, 5, 200, lut=lut)
    cx, cy = mass_centre(comp, lut)
    assert abs(cx - c[0]) < 0.3 and abs(cy - c[1]) < 0.3  # an ellipse's centroid is its centre
    rx, ry = mass_centre(comp, None)  # raw centroid: visibly elsewhere
    assert np.hypot(rx - c[0], ry - c[1]) > 3


@pytest.mark.parametrize("method,source", [("canny", "mask"), ("canny", "image"), ("sobel", "mask")])
def test_edge_pixels_lie_on_the_outline(method: str, source: str) -> None:
    outline = outline_pixels("kite", (320, 240), 0.3)
    img = render(outline=outline, clutter=0)
    comp = segment(img, *COLOR_PRESETS["red"], 3, 5, 200)
    e = edge_pixels(img, comp, EdgeParams(method=method, source=source))
    assert e.count > 400
    poly = outline.astype(np.float32).reshape(-1, 1, 2)
    d = np.array([abs(cv2.pointPolygonTest(poly, (float(x), float(y)), True))
                  for x, y in zip(e.x[::7], e.y[::7], strict=True)])
    assert np.median(d) < 1.0 and d.max() < 3.0
    # the gradient points into the object for the mask source (0 outside, 255 inside)
    inward = np.array([cv2.pointPolygonTest(poly, (float(x + 3 * np.cos(p)), float(y + 3 * np.sin(p))),
                                            False) for x, y, p in zip(e.x[::7], e.y[::7], e.psi[::7],
                                                                      strict=True)])
    assert np.mean(inward > 0) > 0.9


def test_nearest_ignores_specks_next_to_the_prior() -> None:
    """A speck of the object's colour next to the previous centre must not win over the object
    (it did: the coarse search chose it and the full-resolution check then found nothing)."""
    big = outline_pixels("bottle", (200, 240), 0.0, size=1.2)
    speck = outline_pixels("ellipse", (500, 240), 0.0, size=0.12)
    img = render(outline=[big, speck], seed=1, clutter=0)
    lo, hi = COLOR_PRESETS["red"]
    mask = clean_mask(hsv_mask(img, lo, hi), 3, 5)
    areas = sorted(int(a) for a in cv2.connectedComponentsWithStats(mask)[2][1:, cv2.CC_STAT_AREA])
    assert areas[0] >= 200 and areas[0] < 0.1 * areas[-1]  # the speck qualifies by min_area alone
    for coarse in (True, False):
        comp = segment(img, lo, hi, 3, 5, 200, near=(500.0, 240.0), coarse_first=coarse)
        assert comp is not None and abs(comp.bbox[0] + comp.bbox[2] / 2 - 200) < 20, coarse


def _speckle(rng: np.random.Generator, shape: tuple[int, int], density: float) -> np.ndarray:
    return np.where(rng.random(shape) < density, 255, 0).astype(np.uint8)


@pytest.mark.parametrize("seed", range(6))
def test_fast_labelling_equals_opencv_on_the_whole_mask(seed: int) -> None:
    """``_label`` (labelled inside the box of the non-zero pixels, 16-bit labels when they fit)
    gives OpenCV's labels, stats and centroids of the whole mask, in the same numbering; so does
    ``_labels`` (the labels without statistics)."""
    from cgavs.vision.segmentation import _label, _labels

    rng = np.random.default_rng(seed)
    h, w = (240, 320) if seed % 2 else (241, 317)  # odd sizes too
    mask = np.zeros((h, w), np.uint8)
    y0, x0 = int(rng.integers(0, 60)) | 1, int(rng.integers(0, 80)) | 1  # odd box origin
    mask[y0:y0 + 90, x0:x0 + 150] = _speckle(rng, (90, 150), 0.1 + 0.05 * seed)
    if seed >= 3:  # a second cluster far away, and a pixel on the last row/column
        mask[200:230, 250:300] = _speckle(rng, (30, 50), 0.5)
        mask[h - 1, w - 1] = 255
    n0, lab0, st0, c0 = cv2.connectedComponentsWithStats(mask, connectivity=8)
    n1, lab1, st1, c1 = _label(mask)
    assert n0 > 20 and n1 == n0
    assert np.array_equal(lab1.astype(np.int64), lab0.astype(np.int64))
    assert np.array_equal(st1[1:], st0[1:])
    np.testing.assert_allclose(c1[1:], c0[1:], rtol=0, atol=1e-9)
    n2, lab2 = _labels(mask)  # the labels alone, same numbering
    assert n2 == n0 and np.array_equal(lab2.astype(np.int64), lab0.astype(np.int64))


def test_fast_labelling_many_components_and_empty() -> None:
    """More components than 16 bits hold (isolated pixels every other pixel of 640x480): 32-bit
    labels; an empty mask: background only."""
    from cgavs.vision.segmentation import _label, _labels

    mask = np.zeros((480, 640), np.uint8)
    mask[::2, ::2] = 255
    n, lab, st, _ = _label(mask)
    assert n == 240 * 320 + 1 and lab.dtype == np.int32 and lab.max() == 240 * 320
    n2, lab2 = _labels(mask)
    assert n2 == n and lab2.dtype == np.int32 and np.array_equal(lab2, lab)
    assert np.all(st[1:, cv2.CC_STAT_AREA] == 1)
    n, lab, st, _ = _label(np.zeros((48, 64), np.uint8))
    assert n == 1 and lab.shape == (48, 64) and not lab.any()


def test_coarse_first_keeps_parts_lost_at_half_resolution() -> None:
    """A part of the object whose every even-coordinate pixel is off (a fine dither: red except at
    (even x, even y)) is invisible at half resolution but solid after the full-resolution clean-up.
    When it sticks out of the coarse box the box is not allowed to cut the component: the result
    is that of the full-resolution path."""
    img = np.full((240, 320, 3), 90, np.uint8)
    red = bgr_of_hue(0)
    cv2.circle(img, (100, 120), 40, red, -1)
    arm = np.zeros((240, 320), bool)
    arm[110:131, 139:230] = True  # 90 px to the right of the disc, 21 px tall
    yy, xx = np.mgrid[:240, :320]
    arm &= ~((yy % 2 == 0) & (xx % 2 == 0))
    img[arm] = red
    lo, hi = COLOR_PRESETS["red"]
    small = clean_mask(hsv_mask(np.ascontiguousarray(img[::2, ::2]), lo, hi), 1, 2)
    assert not small[55:65, 75:115].any()  # the arm is invisible at half resolution
    full = segment(img, lo, hi, 3, 5, 200, coarse_first=False)
    coarse = segment(img, lo, hi, 3, 5, 200, coarse_first=True)
    assert full is not None and full.bbox[0] + full.bbox[2] > 220  # the arm is part of it
    assert coarse is not None and coarse.bbox == full.bbox and coarse.area == full.area
    assert np.array_equal(coarse.roi_mask, full.roi_mask)


def test_mass_centre_matches_the_definition() -> None:
    """The undistorted centroid, summed over the mask pixels by hand (float64), matches."""
    from cgavs.vision.segmentation import Component

    K = np.array([[500.0, 0, 160], [0, 500, 120], [0, 0, 1]])
    lut = get_lut(K, np.array([-0.3, 0.1, 0.001, -0.002, 0.0]), (240, 320))
    rng = np.random.default_rng(3)
    roi = np.where(rng.random((50, 70)) < 0.6, 255, 0).astype(np.uint8)
    comp = Component(bbox=(200, 150, 70, 50), area=int(np.count_nonzero(roi)), roi_mask=roi)
    ys, xs = np.nonzero(roi)
    ys, xs = ys + 150, xs + 200
    j = lut.jac[ys, xs].astype(np.float64)
    want = ((lut.ux[ys, xs] * j).sum() / j.sum(), (lut.uy[ys, xs] * j).sum() / j.sum())
    got = mass_centre(comp, lut)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-3)


def test_nearest_keeps_a_small_tracked_object_next_to_a_big_one() -> None:
    """With the previous frame's area the share rule is relative to the tracked object: a small
    bottle at the prior wins over a same-colour object ten times larger further away (relative
    to the largest component, it lost)."""
    small = outline_pixels("bottle", (520, 240), 0.0, size=0.45)
    big = outline_pixels("ellipse", (200, 240), 0.0, size=1.6)
    img = render(outline=[small, big], seed=2, clutter=0)
    lo, hi = COLOR_PRESETS["red"]
    for coarse in (True, False):
        alone = segment(img, lo, hi, 3, 5, 200, near=(520.0, 240.0), coarse_first=coarse)
        assert abs(alone.bbox[0] + alone.bbox[2] / 2 - 200) < 30  # no prior area: the big one
        area = cv2.contourArea(small.astype(np.float32))  # the tracked object's area, closed form
        assert alone.area > 10 * area
        comp = segment(img, lo, hi, 3, 5, 200, near=(520.0, 240.0), coarse_first=coarse, near_area=area)
        assert comp is not None and abs(comp.bbox[0] + comp.bbox[2] / 2 - 520) < 20, coarse


@pytest.mark.parametrize("step", [2, 3, 4, 8])
def test_subsampling_is_every_kth_pixel(step: int) -> None:
    """``_subsample(image, k)`` (``_halve`` for k = 2) is ``image[::k, ::k]`` for widths that are
    and are not multiples of k, crops (rows not contiguous, odd origin) and grey images."""
    from cgavs.vision.segmentation import _halve, _subsample

    rng = np.random.default_rng(7)
    big = rng.integers(0, 256, (121, 163, 3), dtype=np.uint8)
    for img in (big[:120, :160], big, big[:120, :161], big[1:118, 3:151], big[:, :, 0],
                np.ascontiguousarray(big[:120, :160]), big[:, :156]):
        out = _subsample(img, step)
        assert out.flags.c_contiguous and np.array_equal(out, img[::step, ::step]), img.shape
        if step == 2:
            assert np.array_equal(_halve(img), img[::2, ::2])


@pytest.mark.parametrize("seed", range(4))
def test_coarse_first_equals_the_full_resolution_path(seed: int) -> None:
    """On cluttered views (specks and blobs of the object's colour around it; even and odd image
    sizes), with and without a prior position: the coarse-first component is the
    full-resolution one."""
    kind = ("bottle", "kite", "ellipse", "bottle")[seed]
    outline = outline_pixels(kind, (300.0 + 7 * seed, 230.0), 0.3 * seed)
    img = render(outline=outline, clutter=25, seed=seed)
    rng = np.random.default_rng(seed)
    centres = [(int(rng.integers(0, 640)), int(rng.integers(0, 480))) for _ in range(12)]
    for c in centres:  # blobs of the object's colour, some touching the border
        cv2.circle(img, c, int(rng.integers(2, 26)), bgr_of_hue(2), -1)
    if seed % 2:
        img = np.ascontiguousarray(img[:479, :637])
    lo, hi = COLOR_PRESETS["red"]
    boxes = set()
    for near in [None] + [(float(x), float(y)) for x, y in centres[:6]]:
        full = segment(img, lo, hi, 3, 5, 200, near=near, coarse_first=False, near_area=400.0)
        coarse = segment(img, lo, hi, 3, 5, 200, near=near, coarse_first=True, near_area=400.0)
        assert full is not None and coarse is not None
        assert coarse.bbox == full.bbox and coarse.area == full.area, (near, coarse.bbox, full.bbox)
        assert np.array_equal(coarse.roi_mask, full.roi_mask)
        boxes.add(full.bbox)
    assert len(boxes) >= 3  # the object and blobs were picked


def test_an_object_thinner_than_the_coarse_grid_is_still_found() -> None:
    """A 3-pixel-wide red bar whose columns all fall between the coarse pass's sampled columns
    (x = 1..3 mod 4) is invisible at the coarse resolution; the full-resolution path finds it,
    and so must the default (coarse-first) segmentation."""
    from cgavs.vision.segmentation import COARSE_STEP

    assert COARSE_STEP == 4
    img = np.full((240, 320, 3), 90, np.uint8)
    img[40:200, 161:164] = bgr_of_hue(0)                   # columns 161, 162, 163: none is 0 mod 4
    lo, hi = COLOR_PRESETS["red"]
    small = hsv_mask(np.ascontiguousarray(img[::4, ::4]), lo, hi)
    assert not small.any()
    full = segment(img, lo, hi, 1, 1, 200, coarse_first=False)
    coarse = segment(img, lo, hi, 1, 1, 200, coarse_first=True)
    assert full is not None and full.area == 3 * 160
    assert coarse is not None and coarse.bbox == full.bbox and np.array_equal(coarse.roi_mask, full.roi_mask)


@pytest.mark.parametrize("step", [2, 4, 8])
def test_subsample_for_hsv_gives_the_hsv_mask_of_every_kth_pixel(step: int) -> None:
    """``_subsample_for_hsv(image, k)`` (4-channel words where it can) has ``image[::k, ::k]`` in
    its first three channels, and its HSV mask is that of ``image[::k, ::k]``, for every hue
    range (wrapping or not), crops (rows not contiguous, unaligned origin) and widths that are
    and are not multiples of k."""
    from cgavs.vision.segmentation import _subsample_for_hsv, hsv_mask

    rng = np.random.default_rng(11)
    big = rng.integers(0, 256, (123, 171, 3), dtype=np.uint8)
    big[::3] = rng.integers(0, 256, 3, dtype=np.uint8)  # some rows of one colour (H, S, V ties)
    for img in (big[:120, :160], big, big[:120, :161], big[1:118, 3:163], big[:, :, 0],
                np.ascontiguousarray(big[:120, :160]), big[2:, 1:169]):
        out = _subsample_for_hsv(img, step)
        ref = img[::step, ::step]
        assert out.flags.c_contiguous and out.shape[:2] == ref.shape[:2]
        assert np.array_equal(out[..., :3] if out.ndim == 3 else out, ref), img.shape
        for lo, hi in [((170, 80, 30), (10, 255, 255)), ((40, 20, 10), (85, 250, 255)),
                       ((0, 0, 0), (179, 255, 255))]:
            assert np.array_equal(hsv_mask(out, lo, hi), hsv_mask(np.ascontiguousarray(ref), lo, hi))
    assert _subsample_for_hsv(big[:120, :160], 4).shape == (30, 40, 4)  # the 4-channel path ran
