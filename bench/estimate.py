"""Speed and memory of ``cgavs estimate`` on 640x480 stereo scenes.

    python bench/estimate.py                 # full run (~3-5 min on 2 cores)
    python bench/estimate.py --quick         # fewer frames, 300-frame log
    python bench/estimate.py --against ../old-checkout   # also an A/B of two trees (ratio)
    python bench/estimate.py --config configs/estimate_fast.yaml   # every run with that config

Measured in the same run, as ratios against baselines:

1. throughput of the whole estimate (decode + per-image analysis + re-detection + CGA
   triangulation + CSV writing), ``--jobs 1`` and ``--jobs 2``, in pairs/s (wall) and pairs per
   CPU-second (this process + the reaped ``--jobs`` workers: on a shared machine the wall time
   depends on the other load, CPU time much less), for two inputs of the same scenes, each
   against a decode-only loop over the same input (``open_stereo_source`` iterated, nothing
   else):
   (a) the folder of PNG pairs (PNG decoding is part of the cost),
   (b) an MCAP log of raw ``sensor_msgs/msg/Image`` ``bgr8`` messages (``cgavs.io.mcap_write``,
   zstd chunks as mcap writes them by default: no image decoding, only chunk decompression);
   the outputs of folder and log must be byte-identical (and jobs 1 = jobs 2);
   and "estimate without the analysis": the same ``--jobs 1`` run with ``analyse_image``
   replaced by a lookup of its results from a first run (decode, pairing, re-detection
   bookkeeping, triangulation, rows and CSV: everything but the per-image analysis), as
   pairs per CPU-second and CPU ms per pair;
2. where a pair's CPU time goes: one ``--jobs 1`` run over (b) under ``cProfile`` (which
   inflates Python-heavy steps; the shares, not the absolute numbers, are the point);
3. the per-image analysis alone (``analyse_image``, median ms) and the triangulation alone
   (us per frame, batched);
4. peak resident memory (``VmHWM`` of a fresh process) of estimate over an MCAP log of
   ``--mcap-frames`` frames (default 2,000) and one of a tenth of that, against a decode-only
   pass over the same logs: memory must not grow with the log.
5. video: ``--sequence-rigs`` (default 6; 2 of 40 frames with ``--quick``) smooth
   ``cgavs synth scenes --motion smooth`` sequences of ``--sequence-frames`` frames as raw MCAP
   logs, the defaults (every frame searched
   globally) against ``cgavs estimate --track`` (the authors' tracker: a theta window around each
   camera's previous line, ``bench/tracking.py``), pairs per CPU-second and accuracy
   (``cgavs evaluate``'s numbers); the scenes of 1-4 are unrelated poses, where tracking has no
   previous line to use.

Scenes: ``cgavs synth scenes`` (rig from ``cgavs synth rig``) when available, otherwise a
fallback renderer (a red egg on a textured background); the output says which.
Goal: >= 60 pairs/s on one core (pairs per CPU-second of ``--jobs 1``), reported per input: over
the whole ``--frames`` run, and for a long log (the increment over a one-pair run of the same
input, which pays what a run costs once: opening the input, reading calibration and config),
and for the video sequences with and without ``--track``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cgavs_exe() -> str:
    """The ``cgavs`` of this interpreter's environment (not whichever is first on PATH: an older
    install there would be measured instead of this tree)."""
    exe = Path(sys.executable).with_name("cgavs")
    return str(exe) if exe.exists() else (shutil.which("cgavs") or "cgavs")


CGAVS = _cgavs_exe()
sys.path.insert(0, str(ROOT))


def make_scenes(out: Path, count: int, seed: int) -> tuple[Path, Path, str]:
    """Scenes folder and calibration; synth if available, else the fallback."""
    calib = out / "rig.yaml"
    scenes = out / "scenes"
    try:
        subprocess.run([CGAVS, "synth", "rig", str(calib), "--seed", str(seed), "-q"], check=True,
                       capture_output=True)
        subprocess.run([CGAVS, "synth", "scenes", str(scenes), "--rig", str(calib), "--count", str(count),
                        "--seed", str(seed), "-q"], check=True, capture_output=True)
        if (scenes / "left").is_dir():
            return scenes, calib, "cgavs synth scenes"
    except (subprocess.CalledProcessError, FileNotFoundError):
        pass
    return (*_fallback(out, count, seed), "fallback egg renderer")


def _fallback(out: Path, count: int, seed: int) -> tuple[Path, Path]:
    from cgavs.io.calibration import CameraIntrinsics, StereoCalibration, write_calibration

    size = (640, 480)
    K = np.array([[620.0, 0, 321.0], [0, 620.0, 238.0], [0, 0, 1]])
    R, _ = cv2.Rodrigues(np.array([0.0, -0.08, 0.0]))
    calib = StereoCalibration(size, CameraIntrinsics(K, np.zeros(5)), CameraIntrinsics(K.copy(), np.zeros(5)),
                              R, -R @ np.array([0.12, 0.0, 0.0]))
    write_calibration(out / "rig.yaml", calib)
    rng = np.random.default_rng(seed)
    for side in ("left", "right"):
        (out / "scenes" / side).mkdir(parents=True, exist_ok=True)
    tex = rng.integers(60, 200, (size[1] // 8, size[0] // 8, 3)).astype(np.uint8)
    bg = cv2.resize(tex, size, interpolation=cv2.INTER_NEAREST)
    for i in range(count):
        c = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.05, 0.05), rng.uniform(0.5, 0.8)])
        d = np.array([rng.uniform(-0.4, 0.4), -1.0, rng.uniform(-0.3, 0.3)])
        d /= np.linalg.norm(d)
        for side, (Rc, Tc) in (("left", (np.eye(3), np.zeros(3))), ("right", (calib.R, calib.T))):
            pts = np.stack([c - 0.1 * d, c + 0.1 * d]) @ Rc.T + Tc
            p = pts @ K.T
            p = p[:, :2] / p[:, 2:]
            u = p[1] - p[0]
            nrm = np.array([-u[1], u[0]]) / np.linalg.norm(u)
            s = np.linspace(-1.0, 1.0, 81)
            w = 0.3 * np.linalg.norm(u) * np.sqrt(1 - s**2) * (1 - 0.45 * s)
            mid = 0.5 * (p[0] + p[1]) + 0.5 * s[:, None] * u
            poly = np.concatenate([mid + w[:, None] * nrm, (mid - w[:, None] * nrm)[::-1]])
            img = bg.copy()
            cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], (30, 30, 220), cv2.LINE_AA, 4)
            cv2.imwrite(str(out / "scenes" / side / f"{i:05d}.png"), img)
    return out / "scenes", out / "rig.yaml"


def folder_to_mcap(folder: Path, out: Path, frames: int, fps: float = 30.0) -> None:
    """A Foxglove CompressedImage (PNG) log of ``frames`` pairs, cycling through the folder."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap_protobuf.writer import Writer

    lefts = sorted((folder / "left").iterdir())
    rights = sorted((folder / "right").iterdir())
    data = [(lp.read_bytes(), rp.read_bytes()) for lp, rp in zip(lefts, rights, strict=True)]
    with open(out, "wb") as fh, Writer(fh) as w:
        for n in range(frames):
            t = int(round(n / fps * 1e9))
            for topic, blob in zip(("/stereo/left/image", "/stereo/right/image"), data[n % len(data)],
                                   strict=True):
                msg = CompressedImage(format="png", data=blob, frame_id=topic)
                msg.timestamp.FromNanoseconds(t)
                w.write_message(topic, msg, log_time=t, publish_time=t)


def folder_to_raw_mcap(folder: Path, out: Path, fps: float = 10.0) -> None:
    """The folder's pairs as raw ``sensor_msgs/msg/Image`` (``bgr8``) messages, log time
    ``n / fps`` (at 10 fps these stamps equal the folder's ``--fps 10`` ones bit for bit)."""
    from cgavs.io.images import read_image, to_bgr
    from cgavs.io.mcap_write import open_image_mcap

    lefts = sorted((folder / "left").iterdir())
    rights = sorted((folder / "right").iterdir())
    with open_image_mcap(out) as w:
        for n, (lp, rp) in enumerate(zip(lefts, rights, strict=True)):
            t = int(round(n / fps * 1e9))
            w.write_raw("/stereo/left/image", t, to_bgr(read_image(lp)))
            w.write_raw("/stereo/right/image", t, to_bgr(read_image(rp)))


def decode_only(input: Path) -> int:
    from cgavs.io.sources import open_stereo_source

    n = 0
    with open_stereo_source(input) as src:
        for fr in src:
            n += fr.left is not None and fr.right is not None
    return n


def without_analysis(src: Path, calib: Path, out: Path, **kw) -> tuple[float, int]:
    """CPU seconds and rows of a ``--jobs 1`` estimate whose ``analyse_image`` calls are answered
    from a first run's results (keyed by a pixel sample, camera, tracking settings and prior):
    the cost of everything but the per-image analysis."""
    import cgavs.vision.features as features
    from cgavs.pipelines.estimate import run_estimate

    real = features.analyse_image
    memo: dict = {}

    def remembered(image, camera, params, prior=None):
        key = (image[::23, ::19].tobytes(), camera.K.tobytes(), params.tracking, prior)
        hit = memo.get(key)
        if hit is None:
            hit = memo[key] = real(image, camera, params, prior)
        return hit

    features.analyse_image = remembered
    try:
        run_estimate(src, calib, out, **kw)  # fills the memo
        _w, c, summ = cpu_timed(run_estimate, src, calib, out, **kw)
    finally:
        features.analyse_image = real
    return c, summ.rows


def timed(fn, *args, **kwargs) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def cpu_timed(fn, *args, **kwargs) -> tuple[float, float, object]:
    """Wall seconds, CPU seconds (this process + reaped children, e.g. the --jobs workers), result.

    On a shared machine the wall time depends on the other load; CPU time much less so."""
    import resource

    def cpu() -> float:
        s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime

    c0, t0 = cpu(), time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, cpu() - c0, out


_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, {root!r})
mode, log, calib, out, config = sys.argv[1:6]
t0 = time.perf_counter()
if mode == "decode":
    from cgavs.io.sources import open_stereo_source
    n = 0
    with open_stereo_source(log) as src:
        for fr in src:
            n += 1
else:
    from cgavs.pipelines.estimate import load_params, run_estimate
    n = run_estimate(log, calib, out, params=load_params(config or None, None)).rows
dt = time.perf_counter() - t0
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM:")]
# ru_maxrss survives fork+exec on Linux (it would report the parent's peak); VmHWM is this image's
peak = int(hwm[0].split()[1]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({{"frames": n, "seconds": dt, "cpu": ru.ru_utime + ru.ru_stime, "maxrss_mb": peak}}))
"""


def child(mode: str, log: Path, calib: Path, out: Path, config: Path | None = None) -> dict:
    code = _CHILD.format(root=str(ROOT))
    res = subprocess.run([sys.executable, "-c", code, mode, str(log), str(calib), str(out),
                          "" if config is None else str(config)], check=True,
                         capture_output=True, text=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


#: What :func:`stage_profile` reports: (label, function), cumulative time of each (nested ones are
#: parts of the ones above them).
STAGES = (
    ("decode (source iteration)", "cgavs/io/mcap_source.py", "__iter__"),
    ("  chunk records (mcap_index.chunk_records)", "cgavs/io/mcap_index.py", "chunk_records"),
    ("    chunk decompression (zstd)", "~",
     "<method 'decompress' of 'zstandard.backend_c.ZstdDecompressor' objects>"),
    ("    chunk CRC (zlib-ng crc32)", "~", "<built-in method zlib_ng.zlib_ng.crc32>"),
    ("analyse_image (all calls)", "cgavs/vision/features.py", "analyse_image"),
    ("  segment", "cgavs/vision/segmentation.py", "segment"),
    ("  mass_centre", "cgavs/vision/segmentation.py", "mass_centre"),
    ("  edge_pixels", "cgavs/vision/edges.py", "edge_pixels"),
    ("  subpixel_edges", "cgavs/vision/subpixel.py", "subpixel_edges"),
    ("  edge_field", "cgavs/vision/refine.py", "edge_field"),
    ("  detect_symmetry", "cgavs/vision/symmetry.py", "detect_symmetry"),
    ("    rank_lines (candidates and grid)", "cgavs/vision/refine.py", "rank_lines"),
    ("  search_line (grid + refinement)", "cgavs/vision/refine.py", "search_line"),
    ("  polish_line", "cgavs/vision/refine.py", "polish_line"),
    ("  refine_line (all calls)", "cgavs/vision/refine.py", "refine_line"),
    ("  line_costs (every mirror-cost call)", "cgavs/vision/refine.py", "line_costs"),
    ("re-detection (Redetector.apply)", "cgavs/pipelines/redetect.py", "apply"),
    ("build_rows (with triangulate)", "cgavs/pipelines/estimate_rows.py", "build_rows"),
    ("triangulate (all calls)", "cgavs/vision/stereo.py", "triangulate"),
    ("results writer", "cgavs/io/results.py", "write"),
)


_AB_CHILD = (
    "import sys, time; sys.path.insert(0, sys.argv[1]); from pathlib import Path;"
    "from cgavs.pipelines.estimate import load_params, run_estimate;"
    "p = load_params(sys.argv[5] or None, None);"
    "a = (Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4])); run_estimate(*a, end=0.05, params=p);"
    "t = time.process_time(); run_estimate(*a, params=p);"
    "print(time.process_time() - t)"
)


def against(tree: Path, log: Path, calib: Path, out: Path, n: int, reps: int,
            config: Path | None = None) -> None:
    """``estimate --jobs 1`` over ``log`` with this tree and ``tree``, alternating in fresh
    processes (``reps`` each; the order flips every round), CPU of ``run_estimate`` only, after a
    one-pair run that pays the imports, lens tables and first calls: the
    ratio of two trees that this shared machine's drift (more than 10 % between runs) does not
    blur, and whether their outputs are the same bytes."""
    import statistics

    cpu: dict[Path, list[float]] = {ROOT: [], tree: []}
    outs = {ROOT: out.with_name("ab_this.csv"), tree: out.with_name("ab_other.csv")}
    for r in range(reps):
        for t in (ROOT, tree) if r % 2 == 0 else (tree, ROOT):
            env = dict(os.environ, PYTHONPATH=str(t), OMP_NUM_THREADS="1")
            res = subprocess.run([sys.executable, "-c", _AB_CHILD, str(t), str(log), str(calib),
                                  str(outs[t]), "" if config is None else str(config)], env=env,
                                 capture_output=True, text=True, check=True)
            cpu[t].append(float(res.stdout.strip().splitlines()[-1]))
    a, b = (1e3 * min(cpu[t]) / n for t in (ROOT, tree))
    ma, mb = (1e3 * statistics.median(cpu[t]) / n for t in (ROOT, tree))
    same = outs[ROOT].read_bytes() == outs[tree].read_bytes()
    print(f"\nA/B against {tree} (raw MCAP, --jobs 1, {reps} alternating fresh processes each, CPU of "
          f"run_estimate): this tree {a:.2f} ms per pair ({1e3 / a:.1f} pairs/CPU-s), the other "
          f"{b:.2f} ({1e3 / b:.1f}); ratio this/other {a / b:.3f} by the minimum, {ma / mb:.3f} by "
          f"the median; outputs identical: {same}")


def stage_profile(log: Path, calib: Path, n: int, params: object = None) -> None:
    """Cumulative CPU per stage of one ``--jobs 1`` estimate over ``log``, under cProfile."""
    import cProfile
    import pstats

    from cgavs.pipelines.estimate import run_estimate

    prof = cProfile.Profile(time.process_time)
    prof.enable()
    run_estimate(log, calib, log.with_suffix(".prof.csv"), params=params)
    prof.disable()
    st = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = max(v[3] for v in st.values())
    print(f"\nwhere a pair's CPU goes (raw MCAP, --jobs 1, cProfile: {1e3 * total / n:.1f} ms per pair "
          f"in total, profiling overhead included)")
    print(f"{'stage':36s} {'calls':>6s} {'ms/pair':>8s} {'share':>6s}")
    for label, file, func in STAGES:
        hits = [(v[1], v[3]) for (f, _line, name), v in st.items()
                if name == func and (file == "~" and f == "~" or f.endswith(file))]
        if hits:
            calls, ct = sum(h[0] for h in hits), sum(h[1] for h in hits)
            print(f"{label:36s} {calls:6d} {1e3 * ct / n:8.2f} {100 * ct / total:5.1f}%")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120, help="pairs for the throughput runs")
    ap.add_argument("--mcap-frames", type=int, default=2000, help="frames of the long log")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="40 pairs, 300-frame log")
    ap.add_argument("--keep", type=Path, default=None, help="keep the generated data here")
    ap.add_argument("--against", type=Path, default=None, metavar="TREE",
                    help="also time estimate --jobs 1 on the raw log with another cgavs checkout "
                         "(e.g. a git worktree of an older commit), alternating processes")
    ap.add_argument("--against-reps", type=int, default=6, help="runs of each tree for --against")
    ap.add_argument("--config", type=Path, default=None,
                    help="an estimate config for every estimate run (e.g. configs/estimate_fast.yaml)")
    ap.add_argument("--sequence-rigs", type=int, nargs="*", default=[1, 2, 3, 4, 5, 6],
                    help="rig seeds of the smooth video sequences timed with and without --track "
                         "(none: skip that part)")
    ap.add_argument("--sequence-frames", type=int, default=60, help="frames per video sequence")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.mcap_frames = 40, 300
        args.sequence_rigs, args.sequence_frames = args.sequence_rigs[:2], 40

    from cgavs.io.calibration import read_calibration
    from cgavs.pipelines.estimate import load_params, run_estimate
    from cgavs.vision.features import analyse_image
    from cgavs.vision.stereo import StereoRig, triangulate

    tmp = Path(tempfile.mkdtemp(prefix="bench_estimate_"))
    try:
        t_gen, (scenes, calib_path, how) = timed(make_scenes, tmp, args.frames, args.seed)
        print(f"scenes: {args.frames} pairs 640x480 from {how} ({t_gen:.1f} s to make)")
        n = args.frames
        decode_only(scenes)  # warm the page cache
        # warm the imports, lens tables and CGA kernels (one-off costs, not per pair)
        run_estimate(None, calib_path, tmp / "warm.csv", left=str(scenes / "left" / "000*.png"),
                     right=str(scenes / "right" / "000*.png"))
        raw_log = tmp / "raw.mcap"
        folder_to_raw_mcap(scenes, raw_log, fps=10.0)
        decode_only(raw_log)
        est_params = load_params(args.config, None)
        if args.config is not None:
            print(f"config: {args.config}")
        inputs = (("PNG folder", scenes, {"fps": 10.0, "params": est_params}),
                  ("raw MCAP (bgr8 Image)", raw_log, {"params": est_params}))
        rows, outs, goal, rest = [], {}, {}, {}
        for label, src, kw in inputs:
            t_dec, c_dec, _ = cpu_timed(decode_only, src)
            rows.append((label, "decode only (baseline)", n / t_dec, 1.0, n / c_dec, 1.0))
            for jobs in (1, 2):
                out = tmp / f"{'raw' if src == raw_log else 'png'}_j{jobs}.csv"
                t, c, summ = cpu_timed(run_estimate, src, calib_path, out, jobs=jobs, **kw)
                outs[label, jobs] = (out.read_bytes(), summ)
                rows.append((label, f"estimate --jobs {jobs}", n / t, t_dec / t, n / c, c_dec / c))
                if jobs == 1:
                    # a one-pair run of the same input: what a run costs once (opening the input,
                    # reading calibration and config, the writer), so that the rate of a long log
                    # is the increment (n - 1) / (c - c1)
                    c1 = min(cpu_timed(run_estimate, src, calib_path, tmp / "one.csv", end=0.05, **kw)[1]
                             for _ in range(3))
                    goal[label] = (n / c, n / t, n / c_dec, 1e3 * c1, (n - 1) / (c - c1))
            c_rest, rows_rest = without_analysis(src, calib_path, tmp / "rest.csv", **kw)
            rest[label] = (rows_rest / c_rest, 1e3 * c_rest / rows_rest, 1e3 * c_dec / n)
        print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print(f"\n{'input':22s} {'throughput':24s} {'pairs/s':>8s} {'x base':>7s} {'pairs/CPU-s':>12s} "
              f"{'x base':>7s}")
        for label, name, rate, ratio, crate, cratio in rows:
            print(f"{label:22s} {name:24s} {rate:8.1f} {ratio:7.3f} {crate:12.1f} {cratio:7.3f}")
        for label, (rate, ms, dec_ms) in rest.items():
            print(f"{label:22s} {'estimate w/o analysis':24s} {'':8s} {'':7s} {rate:12.1f}   "
                  f"({ms:.2f} CPU ms per pair, of which decoding {dec_ms:.2f})")
        png1, s1 = outs["PNG folder", 1]
        same_jobs = all(outs[lab, 1][0] == outs[lab, 2][0] for lab, _s, _k in inputs)
        same_input = png1 == outs["raw MCAP (bgr8 Image)", 1][0]
        print(f"jobs 1 and jobs 2 outputs identical: {same_jobs}; PNG folder and raw MCAP outputs "
              f"identical: {same_input}; ok pairs {s1.ok}/{s1.rows}")

        stage_profile(raw_log, calib_path, n, est_params)
        if args.against is not None:
            against(args.against.resolve(), raw_log, calib_path, tmp / "ab.csv", n, args.against_reps,
                    None if args.config is None else args.config.resolve())

        # per-image analysis and triangulation alone
        calib = read_calibration(calib_path)
        params = est_params
        import dataclasses

        params = dataclasses.replace(params, keep_mask=False)
        imgs = [cv2.imread(str(p)) for p in sorted((scenes / "left").iterdir())[:30]]
        times = []
        for img in imgs:
            t0 = time.process_time()
            analyse_image(img, calib.left, params)
            times.append(time.process_time() - t0)
        t0 = time.process_time()
        for p in sorted((scenes / "left").iterdir())[:30]:
            cv2.imread(str(p))
        t_png = (time.process_time() - t0) / 30
        rig = StereoRig.from_calibration(calib)
        N = 10000
        rng = np.random.default_rng(0)
        ll = np.column_stack([rng.uniform(0, np.pi, N), rng.uniform(-50, 50, N)])
        rl = ll + rng.normal(0, 0.05, (N, 2))
        cl = rng.uniform(200, 400, (N, 2))
        _w, t_tri, _ = cpu_timed(triangulate, rig, ll, rl, cl, cl + [30, 0])

        def chunks(k: int = 50) -> None:
            for _ in range(k):
                triangulate(rig, ll[:16], rl[:16], cl[:16], cl[:16] + [30, 0])

        _w, t_chunk, _ = cpu_timed(chunks)
        t_chunk /= 50

        def singles(k: int = 50, reproject: bool = True) -> None:
            for i in range(k):
                triangulate(rig, ll[i:i + 1], rl[i:i + 1], cl[i:i + 1], cl[i:i + 1] + [30, 0],
                            reproject=reproject)

        _w, t_one, _ = cpu_timed(singles)
        _w, t_test, _ = cpu_timed(singles, reproject=False)
        print(f"\nper image (CPU): PNG decode {1e3 * t_png:.2f} ms; analyse_image median "
              f"{1e3 * statistics.median(times):.2f} ms, max {1e3 * max(times):.2f} ms")
        print(f"triangulate (CGA, batched): {1e6 * t_tri / N:.1f} us/frame at N={N}, "
              f"{1e6 * t_chunk / 16:.1f} us/frame at N=16 (one chunk), {1e6 * t_one / 50:.0f} us at N=1 "
              f"({1e6 * t_test / 50:.0f} us without the reprojection: a re-detection's consistency test)")

        # memory over long logs
        short, long_ = max(1, args.mcap_frames // 10), args.mcap_frames
        logs = {}
        for k in (short, long_):
            logs[k] = tmp / f"log{k}.mcap"
            folder_to_mcap(scenes, logs[k], k)
        print(f"\n{'peak RSS (fresh process)':28s} {'frames':>7s} {'MB':>8s} {'pairs/s':>9s} "
              f"{'pairs/CPU-s':>12s}")
        res = {}
        for mode in ("decode", "estimate"):
            for k in (short, long_):
                r = child(mode, logs[k], calib_path, tmp / f"m{k}.csv", args.config)
                res[mode, k] = r
                print(f"{mode:28s} {k:7d} {r['maxrss_mb']:8.1f} {r['frames'] / r['seconds']:9.1f} "
                      f"{r['frames'] / r['cpu']:12.1f}")
        g_est = res["estimate", long_]["maxrss_mb"] / res["estimate", short]["maxrss_mb"]
        g_dec = res["decode", long_]["maxrss_mb"] / res["decode", short]["maxrss_mb"]
        over = res["estimate", long_]["maxrss_mb"] / res["decode", long_]["maxrss_mb"]
        print(f"growth {long_}/{short} frames: estimate x{g_est:.3f}, decode-only x{g_dec:.3f}; "
              f"estimate / decode-only at {long_} frames: x{over:.2f}")
        video = None
        if args.sequence_rigs:
            from tracking import compare, make_sequences, print_table

            from cgavs.commands.estimate import TRACK_WINDOW_DEG

            seq = make_sequences(tmp / "video", args.sequence_rigs, args.sequence_frames)
            print(f"\nvideo: {len(seq)} smooth `cgavs synth scenes --motion smooth` sequences x "
                  f"{args.sequence_frames} frames (raw MCAP), the defaults vs --track (window "
                  f"{TRACK_WINDOW_DEG:g} deg), --jobs 1, alternating, best of 2, each run with its "
                  "own lens tables; long log: the increment over a one-pair run:")
            video = compare(seq, {"global search (defaults)": None,
                                  f"--track ({TRACK_WINDOW_DEG:g} deg)": TRACK_WINDOW_DEG}, 2,
                            args.config, verbose=False)
            print_table(video)
        for label, (crate, rate, dec, c1_ms, steady) in goal.items():
            print(f"\ngoal >= 60 pairs/s on one core, {label}: {'met' if crate >= 60 else 'NOT met'} "
                  f"({crate:.1f} pairs per CPU-second over the {n}-pair run, {rate:.1f} pairs/s wall at "
                  f"this load; decoding alone allows {dec:.1f} pairs per CPU-second); a one-pair run "
                  f"costs {c1_ms:.1f} CPU ms, so a long log runs at {steady:.1f} pairs per CPU-second "
                  f"({'met' if steady >= 60 else 'NOT met'})")
        if video is not None:
            for name, rate, long_rate, rep in video:
                ax = rep["metrics"]["axis_angle_deg"]
                print(f"\ngoal >= 60 pairs/s on one core, video (raw MCAP), {name}: "
                      f"{'met' if rate >= 60 else 'NOT met'} over the {args.sequence_frames}-frame runs "
                      f"({rate:.1f} pairs per CPU-second), {'met' if long_rate >= 60 else 'NOT met'} for "
                      f"a long log ({long_rate:.1f}); detection {100 * rep['detection_rate']:.1f} %, 3D "
                      f"axis median {ax['median']:.3f} / p95 {ax['p95']:.2f} deg")
    finally:
        if args.keep:
            shutil.copytree(tmp, args.keep, dirs_exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
