"""Speed of ``cgavs synth scenes`` rendering: stereo pairs per second, with baselines.

    python bench/synth.py [--frames 40] [--seed 0]

Measured in one run on the same scenes (640x480, the default rig):

* ``render``    -- scene generation + ray casting of both views (what ``synth scenes`` does
  per frame before encoding; the two views in two threads); the target is 20+ pairs/s.
  Also per second of CPU time, which does not depend on what else the machine runs.
* ``no-cull``   -- the same scenes with every body intersected over the whole image instead
  of its projected box (the naive vectorised ray caster), for the culling's speed-up.
* ``png``/``jpg`` -- encoding the rendered pair (file output cost, not part of the target).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

import cgavs.synth.render as render_mod
from cgavs.synth.render import NoiseBank
from cgavs.synth.rig import random_rig
from cgavs.synth.scene import random_scene, render_scene, rig_cameras


def _timed(fn, n: int) -> float:
    """Pairs per second of wall time."""
    return _timed2(fn, n)[0]


def _timed2(fn, n: int) -> tuple[float, float]:
    """Pairs per second of wall time and per second of this process's CPU time (all threads)."""
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    calib = random_rig(args.seed)
    cams = rig_cameras(calib)
    noise = NoiseBank(calib.image_size, args.seed)
    n = args.frames

    def render(i: int):
        scene = random_scene(calib, cams, np.random.default_rng([args.seed, i]))
        return render_scene(scene, cams, noise)

    render(0)                                                   # warm up
    rate, rate_cpu = _timed2(render, n)
    views = [render(i) for i in range(min(n, 10))]

    full = (0, 0, cams[0].size[0], cams[0].size[1])
    original = render_mod.box_pixel_box
    render_mod.box_pixel_box = lambda *a, **k: full             # baseline: no culling
    try:
        rate_nocull = _timed(render, max(4, n // 4))
    finally:
        render_mod.box_pixel_box = original

    def encode(fmt: str):
        def run(i: int) -> None:
            left, right = views[i % len(views)]
            for v in (left, right):
                cv2.imencode(fmt, v.image)
        return run

    rate_png = _timed(encode(".png"), 10)
    rate_jpg = _timed(encode(".jpg"), 10)
    print(f"640x480 stereo pairs per second ({n} frames, seed {args.seed})")
    print(f"  render (generate + ray cast both views) {rate:8.1f} pairs/s   target 20  "
          f"{'PASS' if rate >= 20 else 'FAIL'}")
    print(f"    per CPU second (all threads)          {rate_cpu:8.1f} pairs/s   "
          f"({1000 / rate_cpu:.1f} ms CPU per pair; wall is lower than this on a busy machine)")
    print(f"  baseline no-cull (full-image rays)      {rate_nocull:8.1f} pairs/s   "
          f"culling speed-up x{rate / rate_nocull:.1f}")
    print(f"  encode png / jpg                        {rate_png:8.1f} / {rate_jpg:.1f} pairs/s")


if __name__ == "__main__":
    main()
