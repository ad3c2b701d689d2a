"""The rows of ``cgavs estimate`` (and ``cgavs triangulate``): per chunk, the statuses of both
sides joined (``no_object_left+corrupt_right``), the 2D columns, the batched CGA triangulation
(:func:`cgavs.vision.stereo.triangulate`), the thick plates' refit lines
(:func:`cgavs.vision.plate.fit_plates`) and the 3D columns of ``ok`` rows; after a re-detection
only the changed rows are built again (:func:`rebuild_rows`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from cgavs.pipelines.estimate_analysis import SideResult
from cgavs.vision.stereo import StereoParams, StereoRig, triangulate


def _side_errors(error: str | None) -> tuple[str | None, str | None]:
    """Split a source error (``corrupt_left``, ``corrupt_both``, ``a_left+b_right``) per side."""
    left = right = None
    for part in (error or "").split("+"):
        if not part:
            continue
        reason, _, side = part.rpartition("_")
        if side == "left":
            left = reason
        elif side == "right":
            right = reason
        elif side == "both":
            left = right = reason
        else:
            left = right = part
    return left, right


def _combine(left: str | None, right: str | None) -> str:
    if left is None and right is None:
        return "ok"
    if left == right:
        return f"{left}_both"
    parts = [f"{left}_left"] if left else []
    parts += [f"{right}_right"] if right else []
    return "+".join(parts)


def _feature_values(side: str, res: SideResult | None) -> dict[str, float | None]:
    def v(x: float) -> float | None:
        return None if res is None or not math.isfinite(x) else x

    if res is None:
        return {f"{side}_{k}": None for k in ("theta", "r", "score", "cx", "cy")}
    return {f"{side}_theta": v(res.theta), f"{side}_r": v(res.r), f"{side}_score": v(res.score),
            f"{side}_cx": v(res.cx), f"{side}_cy": v(res.cy)}


def geometry_values(ref: Any, i: int) -> dict[str, float | None]:
    """The 3D and diagnostic columns of frame ``i`` of :class:`StereoReferences` (None when NaN)."""

    def f(x: Any) -> float | None:
        x = float(x)
        return x if math.isfinite(x) else None

    deg = 180.0 / math.pi
    out = {
        "mass_x": f(ref.mass[i, 0]), "mass_y": f(ref.mass[i, 1]), "mass_z": f(ref.mass[i, 2]),
        "axis_dx": f(ref.axis[i, 0]), "axis_dy": f(ref.axis[i, 1]), "axis_dz": f(ref.axis[i, 2]),
        "view_dx": f(ref.view[i, 0]), "view_dy": f(ref.view[i, 1]), "view_dz": f(ref.view[i, 2]),
        "left_reproj_theta": f(ref.left_reproj[i, 0]), "left_reproj_r": f(ref.left_reproj[i, 1]),
        "right_reproj_theta": f(ref.right_reproj[i, 0]), "right_reproj_r": f(ref.right_reproj[i, 1]),
        "left_reproj_angle_deg": f(ref.left_angle[i] * deg), "left_reproj_offset_px": f(ref.left_offset[i]),
        "right_reproj_angle_deg": f(ref.right_angle[i] * deg),
        "right_reproj_offset_px": f(ref.right_offset[i]),
        "plane_angle_deg": f(ref.plane_angle[i] * deg), "baseline_angle_deg": f(ref.baseline_angle[i] * deg),
        "ray_gap": f(ref.ray_gap[i]),
        "mass_offset": f(ref.mass_offset[i]),
    }
    return out


def failed_geometry_values(ref: Any, i: int) -> dict[str, float | None]:
    """The diagnostics kept on a ``degenerate_planes`` / ``inconsistent_planes`` row."""
    g = geometry_values(ref, i)
    keep = ("plane_angle_deg", "baseline_angle_deg", "ray_gap")
    out = {k: g[k] for k in keep}
    out["plane_angle_deg"] = float(ref.plane_angle[i]) * 180.0 / math.pi
    return out


def _is_complete(res: SideResult | None) -> bool:
    return res is not None and res.status == "ok" and all(
        math.isfinite(v) for v in (res.theta, res.r, res.cx, res.cy))


def _plate_lines(lefts: list[SideResult | None], rights: list[SideResult | None], idx: np.ndarray, ref: Any,
                 ll: np.ndarray, rl: np.ndarray, lc: np.ndarray, rc: np.ndarray, rig: StereoRig,
                 stereo: StereoParams, plate: Any) -> tuple[Any, np.ndarray]:
    """The chunk's triangulation after :func:`cgavs.vision.plate.fit_plates` on the ``ok`` pairs
    whose two images both have a plate face; a pair keeps its refitted lines only if they
    triangulate ``ok`` (with the full consistency test) as well. ``lefts``/``rights`` get the
    refitted lines (in place). Returns the references and which rows of ``idx`` were refitted."""
    from cgavs.vision.plate import face_field, fit_plates

    cand = [k for k, i in enumerate(idx) if ref.status[k] == "ok"
            and lefts[i].face is not None and rights[i].face is not None]
    done = np.zeros(idx.size, dtype=bool)
    if not cand:
        return ref, done
    c = np.array(cand)
    fields = [(face_field(lefts[idx[k]].face), face_field(rights[idx[k]].face)) for k in cand]
    nl, nr, fitted = fit_plates(rig, fields, ll[c], rl[c], plate, stereo.min_plane_angle)
    if not fitted.any():
        return ref, done
    new_l, new_r = ll.copy(), rl.copy()
    new_l[c[fitted]], new_r[c[fitted]] = nl[fitted], nr[fitted]
    # one call for the chunk (a call costs ~2 ms whatever its size); a refit that does not
    # triangulate ok (rare) goes back to the detector's lines, which did
    new = triangulate(rig, new_l, new_r, lc, rc, min_plane_angle=stereo.min_plane_angle,
                      max_plane_ratio=stereo.max_plane_ratio)
    done[c[fitted]] = True
    bad = done & (new.status != "ok")
    if bad.any():
        done &= ~bad
        new_l[bad], new_r[bad] = ll[bad], rl[bad]
        new = triangulate(rig, new_l, new_r, lc, rc, min_plane_angle=stereo.min_plane_angle,
                          max_plane_ratio=stereo.max_plane_ratio)
    for k in np.flatnonzero(done):
        i = idx[k]
        lefts[i] = dataclasses.replace(lefts[i], theta=float(new_l[k, 0]), r=float(new_l[k, 1]))
        rights[i] = dataclasses.replace(rights[i], theta=float(new_r[k, 0]), r=float(new_r[k, 1]))
    return new, done


def build_rows(frames: list, lefts: list[SideResult | None], rights: list[SideResult | None],
               rig: StereoRig, stereo: StereoParams,
               redetected: dict[int, int] | None = None, plate: Any = None
               ) -> tuple[list[dict], Any, np.ndarray]:
    """Rows of one chunk; also the batched :class:`StereoReferences` and which frames it covers.

    ``redetected`` maps chunk positions to the camera re-detected (1 left, 2 right); ``plate``
    (:class:`cgavs.vision.plate.PlateParams`, or None: off) refits the lines of thick plates
    (:func:`_plate_lines`; the lists then hold the refitted lines)."""
    rows = []
    both = np.array([_is_complete(a) and _is_complete(b) for a, b in zip(lefts, rights, strict=True)],
                    dtype=bool)
    idx = np.flatnonzero(both)
    ref = None
    plated = np.zeros(idx.size, dtype=bool)
    if idx.size:
        ll = np.array([[lefts[i].theta, lefts[i].r] for i in idx])
        rl = np.array([[rights[i].theta, rights[i].r] for i in idx])
        lc = np.array([[lefts[i].cx, lefts[i].cy] for i in idx])
        rc = np.array([[rights[i].cx, rights[i].cy] for i in idx])
        ref = triangulate(rig, ll, rl, lc, rc, min_plane_angle=stereo.min_plane_angle,
                          max_plane_ratio=stereo.max_plane_ratio)
        if plate is not None and getattr(plate, "enabled", False):
            ref, plated = _plate_lines(lefts, rights, idx, ref, ll, rl, lc, rc, rig, stereo, plate)
    pos = {int(j): k for k, j in enumerate(idx)}
    for i, fr in enumerate(frames):
        err_l, err_r = _side_errors(fr.error)
        a, b = lefts[i], rights[i]
        rl_ = err_l or (None if a is None or a.status == "ok" else a.status)
        rr_ = err_r or (None if b is None or b.status == "ok" else b.status)
        if rl_ is None and a is None:
            rl_ = "missing"
        if rr_ is None and b is None:
            rr_ = "missing"
        status = _combine(rl_, rr_)
        row: dict[str, Any] = {"frame": int(fr.index), "stamp": float(fr.stamp)}
        row.update(_feature_values("left", a))
        row.update(_feature_values("right", b))
        if i in pos:
            k = pos[i]
            status = str(ref.status[k])
            row["redetected"] = float((redetected or {}).get(i, 0))
            row["plate"] = float(plated[k])
            if status == "ok":
                row.update(geometry_values(ref, k))
            else:
                row.update(failed_geometry_values(ref, k))
        elif status == "ok":  # analyser said ok but a number is missing
            status = "incomplete_features"
        row["status"] = status
        rows.append(row)
    return rows, ref, idx


def rebuild_rows(rows: list[dict], frames: list, lefts: list[SideResult | None],
                 rights: list[SideResult | None], rig: StereoRig, stereo: StereoParams,
                 redetected: dict[int, int], plate: Any = None) -> list[dict]:
    """``rows`` with the rows of the ``redetected`` chunk positions built again from the new
    ``lefts``/``rights`` (the others kept): the same rows as :func:`build_rows` of the whole
    chunk, since a row depends only on its own frame (triangulation is batch-exact). Plate
    refits (``plate``) are written back into ``lefts``/``rights``."""
    pos = sorted(redetected)
    sub_l, sub_r = [lefts[i] for i in pos], [rights[i] for i in pos]
    new, _ref, _idx = build_rows([frames[i] for i in pos], sub_l, sub_r,
                                 rig, stereo, {k: redetected[i] for k, i in enumerate(pos)}, plate)
    out = list(rows)
    for k, i in enumerate(pos):
        out[i] = new[k]
        lefts[i], rights[i] = sub_l[k], sub_r[k]
    return out
