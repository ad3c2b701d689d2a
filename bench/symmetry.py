"""Speed and accuracy of the per-image vision (cgavs/vision), against a baseline run in the same process.

    python bench/symmetry.py                 # edge sets of ~1.5k/3k/5k pixels + rendered images
    python bench/symmetry.py --scenes 20     # also 20 `cgavs synth scenes` frames (needs cgavs.synth)
    python bench/symmetry.py --quick         # fewer repetitions
    python bench/symmetry.py --against /work/main   # also: this tree vs another, same process

Printed, per edge-set size:
* vote: the whole detector (``detect_symmetry``: coarse pass, candidates ranked by the mirror
  cost of the edge set, one band-limited fine pass, midpoint fit; the edge field of the mirror
  cost built inside the timed call) in ms per image (wall, median/min), and the baseline: a
  straightforward per-angle loop of the same vote (180 bins of 1 degree over [0, pi), rows of
  1 px, every pixel, ``np.lexsort`` per angle, pairs by offsets within rows) followed by the same
  peak picking; the ratio baseline/ours;
* CPU ms (``time.process_time``, min of the repetitions) of ``detect_symmetry`` with ``verify``
  alone (edge field built beforehand, as ``analyse_image`` does) and of its two ``vote`` calls
  (coarse + fine), i.e. the issue's "vote";
* angle error: median |d theta| (degrees) over many axis angles, ours and the baseline's;
* the baseline's own work (one full 180-bin vote of all pixels) done by the vectorised
  ``vote``: the speed-up of the implementation alone, same pairs and votes.
Then full ``analyse_image`` time (segmentation, edges, undistortion, detection, homology
re-ranking and refinement) on 640x480 renders, and optionally per-camera 2D line errors on
``cgavs synth scenes`` (perspective, shading, occlusion), plain detector vs the defaults.
Edge sets: the rasterised outline of a symmetric bottle with outline normals as gradients, plus
unrelated clutter segments (random position and direction) up to the wanted count.

``--against TREE``: ``cgavs/vision/symmetry.py`` and ``refine.py`` of another checkout are
loaded as separate modules and timed against this tree's in the same process, alternating
calls (on a shared machine separate runs differ by more than the changes being measured):
CPU ms (min and median) of ``detect_symmetry`` with ``verify``, of its two ``vote`` calls and
of ``search_line`` (homology, grid forced) on the same edge sets; the results of both trees
must be equal (``repr``), else the bench stops.

The process first allocates and frees one 8 MB block: glibc then serves the vote's temporary
arrays (0.1-1 MB) from its heap instead of fresh ``mmap`` pages. A running ``cgavs estimate`` is
in that state after its first image (``analyse_image`` in steady state: 0 minor page faults per
image); without it this bench alone measured ~1500 page faults (~1.5 ms) per detector call,
an artefact of timing the detector in an otherwise idle process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from vision_render import line_of, outline_pixels, render  # noqa: E402

import cgavs.vision.symmetry as symmetry_module  # noqa: E402
from cgavs.io.calibration import CameraIntrinsics  # noqa: E402
from cgavs.io.estimate_config import load_estimate_config  # noqa: E402
from cgavs.vision.features import analyse_image  # noqa: E402
from cgavs.vision.refine import edge_field, rank_lines  # noqa: E402
from cgavs.vision.symmetry import SymmetryParams, detect_symmetry, fold_line, peaks, r_bins, vote  # noqa: E402

W, H = 640, 480
U0, V0 = (W - 1) / 2, (H - 1) / 2


def cpu_recorded(fn, spent: list[float]):
    """``fn`` wrapped to append the CPU seconds of every call to ``spent``."""

    def wrapper(*args, **kwargs):
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        spent.append(time.process_time() - t0)
        return out

    return wrapper

def edge_set(n_target: int, theta: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
    """(X, Y, psi, truth) about the image centre; see the module docstring."""
    rng = np.random.default_rng(seed)
    c = (U0 + rng.uniform(-30, 30), V0 + rng.uniform(-20, 20))
    size = 1.25 if n_target < 2500 else 1.45
    pts = outline_pixels("bottle", c, theta, size=size)
    dense = np.concatenate([np.linspace(pts[i], pts[(i + 1) % len(pts)], 6, endpoint=False)
                            for i in range(len(pts))])
    tang = np.roll(dense, -1, 0) - np.roll(dense, 1, 0)
    area2 = np.sum(dense[:, 0] * np.roll(dense[:, 1], -1) - np.roll(dense[:, 0], -1) * dense[:, 1])
    normal = np.stack([tang[:, 1], -tang[:, 0]], 1) * np.sign(area2)
    pix, first = np.unique(np.round(dense).astype(int), axis=0, return_index=True)
    psi = list(np.arctan2(normal[first, 1], normal[first, 0]))
    xs, ys = list(pix[:, 0]), list(pix[:, 1])
    lo, hi = pts.min(0), pts.max(0)
    seen = set(zip(xs, ys, strict=True))
    while len(xs) < n_target:  # clutter: short straight segments
        p0 = rng.uniform(lo, hi)
        ang = rng.uniform(0, np.pi)
        d = np.array([math.cos(ang), math.sin(ang)])
        nrm = ang + math.pi / 2 + (math.pi if rng.random() < 0.5 else 0)
        for s in np.arange(0, rng.uniform(8, 40)):
            q = tuple(np.round(p0 + s * d).astype(int))
            if q not in seen:
                seen.add(q)
                xs.append(q[0])
                ys.append(q[1])
                psi.append(nrm)
    X = np.array(xs[:n_target], float) - U0
    Y = np.array(ys[:n_target], float) - V0
    return X, Y, np.array(psi[:n_target], np.float32), line_of(c, theta, W, H)


def baseline_detect(X: np.ndarray, Y: np.ndarray, psi: np.ndarray, p: SymmetryParams
                    ) -> tuple[float, float]:
    """Per-angle loop reference of the same vote (see the module docstring)."""
    n_theta = 180
    rho = int(math.ceil(float(np.hypot(X, Y).max()))) + 1
    nr = r_bins(rho, 1.0)
    acc = np.zeros((n_theta, nr))
    cpsi, spsi = np.cos(psi), np.sin(psi)
    edge_cos = math.sin(math.radians(p.min_edge_angle_deg))
    for k in range(n_theta):
        th = k * math.pi / n_theta
        c, s = math.cos(th), math.sin(th)
        keep = np.abs(c * cpsi + s * spsi) >= edge_cos
        a = (c * X + s * Y)[keep]
        b = (-s * X + c * Y)[keep]
        ps = psi[keep]
        row = np.floor(b).astype(int)
        order = np.lexsort((a, row))
        a, row, ps = a[order], row[order], ps[order]
        o = 1
        while True:
            same = row[o:] == row[:-o]
            if not same.any():
                break
            d = a[o:] - a[:-o]
            good = same & (d >= p.min_pair_dist) & (d <= p.max_pair_dist)
            i = np.flatnonzero(good)
            j = i + o
            mid = 0.5 * (a[i] + a[j])
            w = (0.5 * (1 - np.cos(ps[i] + ps[j] - 2 * th))) ** p.gradient_power
            np.add.at(acc[k], np.floor(mid + 0.5).astype(int) + (nr - 1) // 2, w)
            o += 1
    pk = peaks(acc, 1, wrap=True, sigma=p.blur_sigma)
    k, j, _, dk, dj = pk[0]
    return fold_line((k + dk) * math.pi / n_theta, j + dj - (nr - 1) // 2)


def ours_detect(X: np.ndarray, Y: np.ndarray, psi: np.ndarray, p: SymmetryParams):
    """The detector as analyse_image runs it on an edge set: coarse candidates ranked by the
    mirror cost of the edge set (plain reflection: these edge sets have no camera)."""
    field = edge_field(X + U0, Y + V0)
    return detect_symmetry(X, Y, psi, p, verify=lambda lines: rank_lines(field, lines, None, (W, H), 5.0))


def cpu_min(fn, reps: int) -> float:
    """Minimum CPU time (``time.process_time``) of ``fn`` over ``reps`` calls, ms."""
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return float(np.min(ts)) * 1e3


def detect_and_vote_cpu(X: np.ndarray, Y: np.ndarray, psi: np.ndarray, p: SymmetryParams, reps: int
                        ) -> tuple[float, float]:
    """CPU ms (min over ``reps``) of ``detect_symmetry`` with ``verify`` (edge field prebuilt) and
    of the ``vote`` calls inside it (each call timed with ``process_time``, summed per detection)."""
    field = edge_field(X + U0, Y + V0)

    def run() -> None:
        detect_symmetry(X, Y, psi, p, verify=lambda lines: rank_lines(field, lines, None, (W, H), 5.0))

    det = cpu_min(run, reps)
    inner = symmetry_module.vote
    spent: list[float] = []
    symmetry_module.vote = cpu_recorded(inner, spent)
    try:
        totals = []
        for _ in range(reps):
            spent.clear()
            run()
            totals.append(sum(spent))
    finally:
        symmetry_module.vote = inner
    return det, float(np.min(totals)) * 1e3


def err_deg(theta: float, truth: float) -> float:
    return abs(math.degrees((theta - truth + math.pi / 2) % math.pi - math.pi / 2))


def best_time(fn, reps: int) -> float:
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3, float(np.min(ts)) * 1e3


def bench_votes(quick: bool) -> None:
    p = SymmetryParams()
    reps = 5 if quick else 15
    angles = np.linspace(0.01, math.pi - 0.01, 8 if quick else 24)
    print("edge pixels | ours ms (median/min) | baseline ms (median/min) | speed-up | "
          "angle err ours / baseline (median deg) | subsampled | same full vote vectorised ms (x) | "
          "CPU ms: detect / its vote")
    for n in (1500, 3000, 5000):
        sets = [edge_set(n, th, seed=i) for i, th in enumerate(angles)]
        X0, Y0, psi0, _ = sets[0]
        ours = best_time(lambda: ours_detect(X0, Y0, psi0, p), reps)  # noqa: B023
        base = best_time(lambda: baseline_detect(X0, Y0, psi0, p), max(reps // 3, 2))  # noqa: B023
        full_thetas = np.arange(180) * (math.pi / 180)
        same = best_time(lambda: vote(X0, Y0, psi0, full_thetas, r_step=1.0, r_max=1e4,  # noqa: B023
                                      row_width=1.0, min_dist=p.min_pair_dist, max_dist=p.max_pair_dist,
                                      gradient_power=p.gradient_power,
                                      min_edge_angle=p.min_edge_angle_deg), reps)
        cpu_det, cpu_vote = detect_and_vote_cpu(X0, Y0, psi0, p, reps)
        e_ours, e_base, sub = [], [], False
        for X, Y, psi, (tt, _) in sets:
            res = ours_detect(X, Y, psi, p)
            sub |= res.subsampled
            e_ours.append(err_deg(res.theta, tt))
            e_base.append(err_deg(baseline_detect(X, Y, psi, p)[0], tt))
        print(f"{n:11d} | {ours[0]:7.2f} / {ours[1]:6.2f} | {base[0]:8.2f} / {base[1]:7.2f} | "
              f"{base[0] / ours[0]:6.1f}x | {np.median(e_ours):.3f} / {np.median(e_base):.3f} "
              f"({np.median(e_base) / max(np.median(e_ours), 1e-9):.1f}x) | {sub} | "
              f"{same[0]:.2f} ({base[0] / same[0]:.1f}x) | {cpu_det:.2f} / {cpu_vote:.2f}")


def bench_images(quick: bool) -> None:
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    cam = CameraIntrinsics(K, np.array([-0.12, 0.03, 0.0, 0.0, 0.0]))
    params = load_estimate_config(None, {})
    plain = load_estimate_config(None, {"symmetry.refine": "none", "symmetry.rerank": "none"})
    imgs = []
    for i, th in enumerate(np.linspace(0, math.pi, 6 if quick else 16, endpoint=False)):
        c = (U0 + 40 * math.cos(i), V0 + 30 * math.sin(2 * i))
        imgs.append((render("bottle", c, th, size=1.0 + 0.5 * math.sin(i), seed=i), line_of(c, th, W, H)))
    analyse_image(imgs[0][0], cam, params)  # build the undistortion table once
    times, tplain, errs, eplain, nedge = [], [], [], [], []
    for img, (tt, _) in imgs:
        f = analyse_image(img, cam, params)
        times.append(best_time(lambda img=img: analyse_image(img, cam, params), 3 if quick else 7)[0])
        tplain.append(best_time(lambda img=img: analyse_image(img, cam, plain), 3 if quick else 7)[0])
        g = analyse_image(img, cam, plain)
        errs.append(err_deg(f.theta, tt))
        eplain.append(err_deg(g.theta, tt))
        nedge.append(f.n_edges)
    print(f"analyse_image on 640x480 renders ({len(imgs)} images, {int(np.median(nedge))} edge px median, "
          f"lens distortion k1=-0.12): {np.median(times):.2f} ms/image with the defaults, "
          f"{np.median(tplain):.2f} ms without re-ranking/refinement; angle error median "
          f"{np.median(errs):.3f} deg (plain peak {np.median(eplain):.3f} deg); "
          f"=> {1000 / (2 * np.median(times)):.0f} stereo pairs/s on one core for this step")


def bench_scenes(count: int) -> None:
    try:
        import cv2

        from cgavs.io.calibration import read_calibration
    except ImportError:  # pragma: no cover
        return
    with tempfile.TemporaryDirectory() as tmp:
        for cmd in (["synth", "rig", f"{tmp}/rig.yaml", "--seed", "1"],
                    ["synth", "scenes", f"{tmp}/s", "--rig", f"{tmp}/rig.yaml", "--count", str(count),
                     "--seed", "5", "--colour", "random", "-q"]):
            res = subprocess.run([sys.executable, "-m", "cgavs.cli", *cmd], capture_output=True, text=True)
            if res.returncode != 0:
                print("synth scenes unavailable:", res.stderr.strip().splitlines()[-1:])
                return
        cal = read_calibration(f"{tmp}/s/rig.yaml")
        truth = json.loads(Path(f"{tmp}/s/truth.json").read_text())
        rows = {"defaults": {}, "plain (midpoints, no re-rank)": {"symmetry.refine": "midpoints",
                                                                  "symmetry.rerank": "none"}}
        for name, ov in rows.items():
            errs, ms, fails = [], [], 0
            for fr in truth:
                p = load_estimate_config(None, dict(ov, color=fr["colour"]))
                for side in ("left", "right"):
                    img = cv2.imread(f"{tmp}/s/{fr[side + '_image']}")
                    t0 = time.perf_counter()
                    f = analyse_image(img, getattr(cal, side), p)
                    ms.append((time.perf_counter() - t0) * 1e3)
                    if not f.ok:
                        fails += 1
                        continue
                    errs.append(err_deg(f.theta, fr[side + "_line"][0]))
            e = np.array(errs)
            print(f"synth scenes, {name:30s}: {len(e)} views ok, {fails} not; 2D angle error median "
                  f"{np.median(e):.3f} deg, p90 {np.percentile(e, 90):.2f}, > 2 deg: {np.mean(e > 2):.1%}; "
                  f"{np.median(ms):.1f} ms/image")


def _load_tree(tree: str) -> tuple:
    """symmetry.py and refine.py of another checkout as modules (refine's own import of
    cgavs.vision.symmetry resolves to this tree's; it only uses ``subsample`` from it)."""
    import importlib.util

    mods = []
    for name in ("symmetry", "refine"):
        spec = importlib.util.spec_from_file_location(f"_against_{name}", f"{tree}/cgavs/vision/{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up
        spec.loader.exec_module(mod)
        mods.append(mod)
    return tuple(mods)


def bench_against(tree: str, quick: bool) -> None:
    import cgavs.vision.refine as refine_module

    other_sym, other_ref = _load_tree(tree)
    trees = {"other": (other_sym, other_ref), "this": (symmetry_module, refine_module)}
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    reps = 6 if quick else 30
    print(f"this tree vs {tree} (same process, alternating; CPU ms min / median of {reps}):")
    print("edge px | detect_symmetry other -> this | its votes other -> this | search_line other -> this")
    for n in (1500, 3000, 5000):
        X, Y, psi, (tt, rt) = edge_set(n, 0.01, seed=0)
        t = {k: {"det": [], "vote": [], "search": []} for k in trees}
        out = {}
        for rep in range(reps + 1):
            for name in (("other", "this") if rep % 2 else ("this", "other")):
                sym, ref = trees[name]
                field = ref.edge_field(X + U0, Y + V0)
                verify = lambda lines, ref=ref, field=field: ref.rank_lines(field, lines, None, (W, H), 5.0)  # noqa: E731
                spent: list[float] = []
                inner = sym.vote
                sym.vote = cpu_recorded(inner, spent)
                try:
                    t0 = time.process_time()
                    res = sym.detect_symmetry(X, Y, psi, sym.SymmetryParams(), verify=verify)
                    t1 = time.process_time()
                finally:
                    sym.vote = inner
                line = ref.search_line(field, res.theta, res.r, K, (W, H), 2.0, min_cost=0.0)
                t2 = time.process_time()
                # the coarse candidates' costs come from the (float32) mirror cost: compared apart
                out.setdefault(name, (repr(dataclasses.replace(res, coarse=())), line,
                                      np.array(res.coarse, dtype=float).reshape(-1)))
                if rep:  # the first round warms up
                    t[name]["det"].append(t1 - t0)
                    t[name]["vote"].append(sum(spent))
                    t[name]["search"].append(t2 - t1)
        # the detector must agree exactly; the refined line to float32 rounding (the mirror
        # costs are float32 since 2026-12-13: lines move by < 1e-6 rad and < 1e-4 px)
        (det_a, line_a, co_a), (det_b, line_b, co_b) = out["this"], out["other"]
        if (det_a != det_b or not np.allclose(line_a[:2], line_b[:2], rtol=0, atol=1e-4)
                or co_a.shape != co_b.shape or not np.allclose(co_a, co_b, rtol=0, atol=1e-4)):
            raise SystemExit(f"results differ at {n} px: {out}")

        def col(key: str, t: dict = t) -> str:
            o, s_ = (np.array(t[k][key]) * 1e3 for k in ("other", "this"))
            return f"{o.min():.2f} / {np.median(o):.2f} -> {s_.min():.2f} / {np.median(s_):.2f}"
        print(f"{n:7d} | {col('det')} | {col('vote')} | {col('search')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", type=int, default=0, help="also evaluate N synth scenes")
    ap.add_argument("--against", metavar="TREE", help="also time this tree against another checkout")
    args = ap.parse_args()
    import cv2

    cv2.setNumThreads(1)  # as cgavs estimate runs it (its thread pool costs more CPU than it saves)
    warm = np.ones(8 << 20, np.uint8)  # raise glibc's mmap threshold, see the module docstring
    del warm
    if args.against:
        bench_against(args.against, args.quick)
    bench_votes(args.quick)
    bench_images(args.quick)
    if args.scenes:
        bench_scenes(args.scenes)


if __name__ == "__main__":
    main()
