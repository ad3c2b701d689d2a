"""Random stereo scenes of one coloured reflectionally symmetric object, with exact truth.

The object (body 0) is a solid of revolution (bottle, cup, cone, vase) or a mirror-symmetric
prism, placed with its volume centroid ``c`` 0.5-0.8 m in front of the rig and its axis
``a`` (object ``z``, base -> top) tilted from the image "up" ``(0, -1, 0)`` by a roll about
the optical axis and a pitch towards/away from the camera. A prism is a thick plate whose
cross-section is a convex polygon symmetric about its mirror line (object ``y`` = the axis);
its mirror plane contains the axis and the plate normal, and is turned to contain the rig's
mid point ``m`` (plate normal = ``m - c`` made perpendicular to ``a``), so both cameras see
it nearly face on (exactly symmetric images only for a camera in that plane; the truth line
is always the projection of the 3D axis). Around it:
distractor spheres, boxes and cylinders of hues at least 40 OpenCV-H units away, sometimes
one in front of the object (partial occlusion), and a tilted background wall carrying a
cluttered, mostly unsaturated texture.

Truth (``scene_truth``): ``axis_point`` (= the centroid, a point of the axis), unit
``axis_dir``, ``mass_centre``, ``axis_ends`` (base and top centre), ``axis_length``, and per
camera ``*_line = [theta, r]`` (projected axis in undistorted pixels, ARCHITECTURE.md
convention) and ``*_segment`` (the projected ends, undistorted pixels).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from cgavs.errors import GeometryError
from cgavs.synth.geometry import ViewCamera, line_through, make_view_camera, project, rotation_from_z
from cgavs.synth.render import (
    Background,
    Body,
    Effects,
    Lighting,
    Material,
    NoiseBank,
    RenderedView,
    render_view,
)
from cgavs.synth.shapes import Prism, Revolution, Sphere
from cgavs.vision.camera import StereoCalibration

#: colour name -> OpenCV hue (0..179), each inside ``cgavs estimate``'s preset of that name
HUES: dict[str, int] = {"red": 0, "orange": 17, "yellow": 30, "green": 60, "cyan": 92,
                        "blue": 115, "magenta": 155}
KINDS = ("bottle", "cup", "cone", "vase", "prism")
#: random poses tried per object before the scene is refused (the first 40 shrink the spread
#: of position and roll towards the image centre, the rest keep the last, narrowest spread)
PLACE_TRIES = 200


@dataclass(frozen=True)
class SceneObject:
    """The symmetric object and its truth in the left camera frame (metres)."""

    kind: str
    body: Body
    colour: str
    hue: int
    mass_centre: np.ndarray
    axis_dir: np.ndarray
    axis_ends: np.ndarray      # (2, 3) base centre, top centre
    axis_length: float


@dataclass(frozen=True)
class Scene:
    obj: SceneObject
    bodies: tuple[Body, ...]     # bodies[0] is obj.body
    background: Background
    light: Lighting
    effects: tuple[Effects, Effects]
    occluder: bool


def rig_cameras(calib: StereoCalibration, ss: int = 1) -> tuple[ViewCamera, ViewCamera]:
    """Left and right view cameras (with their rays) of a calibration."""
    left = make_view_camera(calib.left.K, calib.left.dist, calib.image_size, ss=ss)
    right = make_view_camera(calib.right.K, calib.right.dist, calib.image_size, calib.R, calib.T, ss=ss)
    return left, right


def hsv_to_bgr(h: float, s: float, v: float) -> tuple[float, float, float]:
    """OpenCV HSV (H 0..179, S, V 0..255) -> BGR in [0, 1]."""
    px = np.uint8([[[int(round(h)) % 180, int(round(s)), int(round(v))]]])
    b, g, r = cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0] / 255.0
    return float(b), float(g), float(r)


def _hue_dist(a: float, b: float) -> float:
    d = abs(a - b) % 180
    return min(d, 180 - d)


def _object_shape(kind: str, rng: np.random.Generator) -> Revolution | Prism:
    if kind == "bottle":
        R, H = rng.uniform(0.03, 0.045), rng.uniform(0.16, 0.24)
        rn, s = R * rng.uniform(0.35, 0.45), rng.uniform(0.55, 0.65)
        return Revolution((0.0, 0.03 * H, s * H, (s + 0.18) * H, H), (0.9 * R, R, R, rn, rn))
    if kind == "cup":
        rb, H = rng.uniform(0.024, 0.032), rng.uniform(0.10, 0.14)   # taller than wide
        return Revolution((0.0, H), (rb, rb * rng.uniform(1.2, 1.5)))
    if kind == "cone":
        R, H = rng.uniform(0.03, 0.045), rng.uniform(0.12, 0.18)     # far from equilateral
        return Revolution((0.0, H), (R, 0.0))
    if kind == "vase":
        R, H = rng.uniform(0.035, 0.05), rng.uniform(0.14, 0.22)
        return Revolution((0.0, 0.3 * H, 0.75 * H, H), (0.7 * R, R, 0.5 * R, 0.75 * R))
    # a thick plate: polygon symmetric about x = 0 in x-y, extruded along z
    w, hh, th = rng.uniform(0.03, 0.05), rng.uniform(0.05, 0.1), rng.uniform(0.015, 0.035)
    style = int(rng.integers(4))
    if style == 0:      # isosceles triangle
        poly = ((-w, -hh), (w, -hh), (0.0, hh))
    elif style == 1:    # trapezoid
        w2 = w * rng.uniform(0.35, 0.7)
        poly = ((-w, -hh), (w, -hh), (w2, hh), (-w2, hh))
    elif style == 2:    # "house" pentagon
        poly = ((-w, -hh), (w, -hh), (w, 0.3 * hh), (0.0, hh), (-w, 0.3 * hh))
    else:               # elongated hexagon
        poly = ((-0.5 * w, -hh), (0.5 * w, -hh), (w, -0.2 * hh), (0.6 * w, hh), (-0.6 * w, hh),
                (-w, -0.2 * hh))
    return Prism(poly, th)


def axis_rotation(axis: int, ang: float) -> np.ndarray:
    """The rotation by ``ang`` (rad, right-handed) about coordinate axis ``axis`` (0 x, 1 y, 2 z)."""
    c, s = np.cos(ang), np.sin(ang)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def view_problem(cams: tuple[ViewCamera, ViewCamera], pts: np.ndarray, margin: float) -> str | None:
    """Why the 3D points ``pts`` (N, 3) are not in view (``None`` if they are): ``"behind
    left"``/``"behind right"`` when one is less than 0.1 in front of that camera, ``"outside
    left"``/``"outside right"`` when one projects less than ``margin`` pixels inside that image."""
    for side, cam in zip(("left", "right"), cams, strict=True):
        X = pts @ cam.R.T + cam.t
        if np.any(X[:, 2] < 0.1):
            return f"behind {side}"
        px = project(cam, pts, distort=False)
        w, h = cam.size
        if np.any(px < margin) or np.any(px[:, 0] > w - 1 - margin) or np.any(px[:, 1] > h - 1 - margin):
            return f"outside {side}"
    return None


def in_view(cams: tuple[ViewCamera, ViewCamera], pts: np.ndarray, margin: float) -> bool:
    """Whether the 3D points ``pts`` (N, 3) are at least 0.1 in front of both cameras and project
    ``margin`` pixels inside both images."""
    return view_problem(cams, pts, margin) is None


def edge_pad(cams: tuple[ViewCamera, ViewCamera]) -> float:
    """The fixed part of the placement margin (px): 8, less in images under 48 px a side
    (a sixth of the smaller side), where 8 px on both sides left no room for the object."""
    return min(8.0, min(cams[0].size) / 6)


def prism_rotation(a: np.ndarray, c: np.ndarray, mid: np.ndarray) -> np.ndarray:
    """A plate's rotation (columns: object ``x``, ``y``, ``z``): object ``y`` = the axis ``a``
    (its mirror line), object ``z`` = the plate normal, ``mid - c`` made perpendicular to ``a``,
    so the mirror plane (normal object ``x``) contains the centroid ``c`` and the point ``mid``."""
    towards = (mid - c) - a * (a @ (mid - c))
    towards /= np.linalg.norm(towards)
    return np.stack([np.cross(a, towards), a, towards], axis=1)


def _place_object(rng: np.random.Generator, cams: tuple[ViewCamera, ViewCamera], mid: np.ndarray,
                  kind: str | None = None):
    """Shape, pose ``(R, t)``, centroid ``c``, unit axis ``a``, axis ends and length."""
    drawn = KINDS[int(rng.integers(len(KINDS)))]
    kind = drawn if kind is None else kind
    shape = _object_shape(kind, rng)
    ends_o = shape.axis_ends()
    length = float(np.linalg.norm(ends_o[1] - ends_o[0]))
    cen_o = shape.centroid()
    flip = rng.random() < 0.15
    problems: dict[str, int] = {}
    for attempt in range(PLACE_TRIES):
        shrink = 1.0 - min(attempt, 40) / 50
        depth = rng.uniform(0.5, 0.8)
        xn = rng.uniform(-0.2, 0.2) * shrink + mid[0] / depth
        yn = rng.uniform(-0.14, 0.14) * shrink
        c = depth * np.array([xn, yn, 1.0])
        roll = rng.uniform(-50, 50) * shrink
        pitch = rng.uniform(-35, 35)
        a = axis_rotation(2, np.deg2rad(roll)) @ axis_rotation(0, np.deg2rad(pitch)) \
            @ np.array([0.0, -1.0, 0.0])
        a = -a if flip else a
        if isinstance(shape, Prism):
            R = prism_rotation(a, c, mid)
        else:
            R = rotation_from_z(a, rng.normal(size=3))
        t = c - R @ cen_o
        ends = ends_o @ R.T + t
        _, rad = shape.bounding_sphere()
        problem = view_problem(cams, np.vstack([ends, c]),
                               margin=0.25 * rad * cams[0].K[0, 0] / depth + edge_pad(cams))
        if problem is None:
            return kind, shape, R, t, c, a, ends, length
        problems[problem] = problems.get(problem, 0) + 1
    raise GeometryError(_placement_failure(kind, length, cams, problems))


def _placement_failure(kind: str, length: float, cams: tuple[ViewCamera, ViewCamera],
                       problems: dict[str, int]) -> str:
    """The one-line reason no pose of :func:`_place_object` was in view of both cameras."""
    worst = max(problems, key=lambda k: problems[k])
    where, side = worst.split()
    cam = cams[0] if side == "left" else cams[1]
    w, h = cam.size
    head = (f"could not place the object (a {length * 100:.0f} cm {kind}, 0.5-0.8 m in front of "
            f"the left camera) in view of both cameras in {PLACE_TRIES} tries")
    if where == "behind":
        return (f"{head}: it was behind the {side} camera in {problems[worst]} of them "
                f"(does the {side} camera face the other way? check the rig's R and T)")
    span = length * float(cam.K[0, 0]) / 0.65
    if span > 0.7 * min(w, h):
        why = (f"fx {cam.K[0, 0]:.0f} px: its axis alone spans about {span:.0f} px at 0.65 m; "
               "focal length too long for the image size?")
    else:
        why = (f"the cameras share no view 0.5-0.8 m ahead: baseline {np.linalg.norm(cams[1].t):.3g} m; "
               "check the rig's R and T")
    return f"{head}: it fell outside the {side} {w}x{h} image in {problems[worst]} of them ({why})"


def _background_texture(rng: np.random.Generator, avoid: float, hues: list[int]) -> np.ndarray:
    """A 256x256 clutter texture: mostly unsaturated shapes, a few of the distractor hues.

    Nothing saturated lies within 35 OpenCV-H units of the object hue ``avoid``.
    """
    n, k = 256, int(rng.integers(30, 50))
    h = rng.uniform(0, 180, k)
    s = rng.uniform(0, 60, k)
    pick = (rng.random(k) < 0.12) & bool(hues)
    if hues:
        h = np.where(pick, np.asarray(hues, float)[rng.integers(len(hues), size=k)], h)
        s = np.where(pick, rng.uniform(120, 230, k), s)
    dh = np.abs(h - avoid) % 180
    s = np.where((np.minimum(dh, 180 - dh) < 35) & (s > 60), 40.0, s)
    hsv = np.stack([np.round(h) % 180, np.round(s), np.round(rng.uniform(50, 235, k))], -1)
    cols = cv2.cvtColor(hsv.astype(np.uint8)[None], cv2.COLOR_HSV2BGR)[0].tolist()
    geo = rng.integers(0, n, (k, 4))
    sizes = rng.integers(3, 60, (k, 2))
    kinds = rng.integers(4, size=k)
    angles = rng.uniform(0, 180, k)
    base = hsv_to_bgr(rng.uniform(0, 180), rng.uniform(0, 40), rng.uniform(110, 200))
    tex = np.empty((n, n, 3), np.uint8)
    tex[:] = np.round(np.asarray(base) * 255).astype(np.uint8)
    for col, (x, y, x2, y2), (a, b), kind, ang in zip(cols, geo.tolist(), sizes.tolist(), kinds, angles,
                                                      strict=True):
        col = tuple(int(c) for c in col)
        if kind == 0:
            cv2.rectangle(tex, (x, y), (x + a, y + b), col, -1)
        elif kind == 1:
            cv2.circle(tex, (x, y), a // 2 + 2, col, -1, cv2.LINE_AA)
        elif kind == 2:
            cv2.line(tex, (x, y), (x2, y2), col, 1 + b // 15, cv2.LINE_AA)
        else:
            cv2.ellipse(tex, (x, y), (a // 2 + 2, b // 2 + 2), float(ang), 0, 360, col, -1, cv2.LINE_AA)
    return tex


def _distractor(rng: np.random.Generator, hue: float, centre: np.ndarray, size: float) -> Body:
    col = hsv_to_bgr(hue, rng.uniform(170, 255), rng.uniform(140, 230))
    mat = Material(col, rng.uniform(0.1, 0.5), rng.uniform(10, 50))
    k = int(rng.integers(3))
    if k == 0:
        shape = Sphere(size)
        return Body(shape, np.eye(3), centre, mat)
    R = rotation_from_z(rng.normal(size=3), rng.normal(size=3))
    if k == 1:
        a, b = size * rng.uniform(0.6, 1.0, 2)
        shape = Prism(((-a, -b), (a, -b), (a, b), (-a, b)), 2 * size * rng.uniform(0.6, 1.0))
    else:
        shape = Revolution((0.0, 2 * size * rng.uniform(0.6, 1.0)), (size * 0.6, size * 0.6))
    return Body(shape, R, centre - R @ shape.centroid(), mat)


def _angular_radius(p: np.ndarray, rad: float) -> float:
    return float(np.arcsin(min(1.0, rad / max(np.linalg.norm(p), 1e-9))))


def _angle(p: np.ndarray, q: np.ndarray) -> float:
    return float(np.arccos(np.clip(p @ q / np.linalg.norm(p) / np.linalg.norm(q), -1, 1)))


def random_scene(calib: StereoCalibration, cams: tuple[ViewCamera, ViewCamera],
                 rng: np.random.Generator, occlusion_prob: float = 0.3,
                 kind: str | None = None, colour: str | None = None) -> Scene:
    """One random scene; all randomness comes from ``rng``.

    ``kind`` forces the object kind, ``colour`` (a :data:`HUES` name) its colour; the
    random draws are the same either way, so forcing one does not change the rest.
    """
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown object kind {kind!r}; expected one of {KINDS}")
    if colour is not None and colour not in HUES:
        raise ValueError(f"unknown colour {colour!r}; expected one of {tuple(HUES)}")
    mid = cams[1].centre_left / 2
    kind, shape, R, t, c, a, ends, length = _place_object(rng, cams, mid, kind)
    drawn = list(HUES)[int(rng.integers(len(HUES)))]
    colour = drawn if colour is None else colour
    hue = HUES[colour]
    mat = Material(hsv_to_bgr(hue, rng.uniform(200, 255), rng.uniform(170, 235)),
                   rng.uniform(0.25, 0.6), rng.uniform(15, 60))
    body = Body(shape, R, t, mat)
    obj = SceneObject(kind, body, colour, hue, c, a / np.linalg.norm(a), ends, length)
    other = [h for h in HUES.values() if _hue_dist(h, hue) >= 40]
    c_o, rad_o = shape.bounding_sphere()
    c_b = R @ c_o + t
    bodies: list[Body] = [body]
    occluder = bool(rng.random() < occlusion_prob)
    if occluder:
        size = rng.uniform(0.018, 0.032)
        view = c / np.linalg.norm(c)
        u = np.cross(view, rng.normal(size=3))
        u /= np.linalg.norm(u)
        half_width = (max(shape.rho) if isinstance(shape, Revolution)
                      else max(abs(p[0]) for p in shape.polygon))
        cp = c + u * (half_width + size) * rng.uniform(0.3, 0.8)
        cp *= (c[2] - rng.uniform(0.12, 0.25)) / c[2]
        bodies.append(_distractor(rng, other[int(rng.integers(len(other)))], cp, size))
    for _ in range(int(rng.integers(2, 6))):
        for _try in range(20):
            size = rng.uniform(0.02, 0.045)
            depth = rng.uniform(0.4, 1.25)
            p = depth * np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), 1.0])
            clear = all(
                _angle(p - cam.centre_left, c_b - cam.centre_left)
                > 1.1 * (_angular_radius(p - cam.centre_left, size * 1.8)
                         + _angular_radius(c_b - cam.centre_left, rad_o))
                for cam in cams)
            if clear:
                bodies.append(_distractor(rng, other[int(rng.integers(len(other)))], p, size))
                break
    dist_bg = rng.uniform(1.3, 2.2)
    Rb = axis_rotation(0, np.deg2rad(rng.uniform(-15, 15))) \
        @ axis_rotation(1, np.deg2rad(rng.uniform(-15, 15)))
    bg = Background(origin=np.array([0.0, 0.0, dist_bg]), e1=Rb[:, 0], e2=Rb[:, 1],
                    texture=_background_texture(rng, hue, other), texel_size=rng.uniform(0.006, 0.01))
    ldir = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-1.2, -0.3), rng.uniform(-1.0, -0.3)])
    light = Lighting(ldir / np.linalg.norm(ldir), rng.uniform(0.25, 0.4), rng.uniform(0.55, 0.8),
                     (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)), rng.uniform(0.0, 0.25))
    fx = tuple(Effects(rng.uniform(0.5, 1.1), rng.uniform(1.5, 3.5), int(rng.integers(2**31 - 1)))
               for _ in range(2))
    return Scene(obj, tuple(bodies), bg, light, fx, occluder)  # type: ignore[arg-type]


_POOL: ThreadPoolExecutor | None = None


def render_scene(scene: Scene, cams: tuple[ViewCamera, ViewCamera],
                 noise: NoiseBank | None = None, threads: bool = True) -> tuple[RenderedView, RenderedView]:
    """Render the left and right views of ``scene``.

    With ``threads`` the two views render in two threads (numpy and OpenCV release the
    GIL in their array loops); the views are independent, so the bytes are the same.
    """
    global _POOL
    args = [(cam, scene.bodies, scene.background, scene.light, fx, noise)
            for cam, fx in zip(cams, scene.effects, strict=True)]
    if not threads:
        return tuple(render_view(*a) for a in args)  # type: ignore[return-value]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="cgavs-synth")
    left = _POOL.submit(render_view, *args[0])
    right = render_view(*args[1])
    return left.result(), right


def scene_truth(scene: Scene, cams: tuple[ViewCamera, ViewCamera]) -> dict:
    """The truth record of ``scene`` (JSON-ready; see the module docstring)."""
    o = scene.obj
    rec: dict = {
        "kind": o.kind,
        "axis_point": [float(v) for v in o.mass_centre],
        "axis_dir": [float(v) for v in o.axis_dir],
        "mass_centre": [float(v) for v in o.mass_centre],
        "axis_ends": [[float(v) for v in p] for p in o.axis_ends],
        "axis_length": o.axis_length,
        "colour": o.colour,
        "hue": int(o.hue),
        "occluder": scene.occluder,
        "image_size": [int(cams[0].size[0]), int(cams[0].size[1])],
    }
    for side, cam in zip(("left", "right"), cams, strict=True):
        seg = project(cam, o.axis_ends, distort=False)
        rec[f"{side}_line"] = list(line_through(seg[0], seg[1], cam.size))
        rec[f"{side}_segment"] = [[float(v) for v in p] for p in seg]
    return rec


def view_visibility(view: RenderedView) -> float:
    """Fraction of the object's unoccluded pixels that are visible (1 = no occlusion)."""
    full = int(view.object_full.sum())
    return float(view.object_mask.sum()) / full if full else 0.0
