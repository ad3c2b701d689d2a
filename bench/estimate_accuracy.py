"""Accuracy of ``cgavs estimate`` on ground-truth scenes (``cgavs synth scenes``), several rigs and seeds.

    python bench/estimate_accuracy.py                      # 3 rigs x 40 frames
    python bench/estimate_accuracy.py --rigs 1 2 3 4 --count 60 --keep out/

For every rig seed: ``cgavs synth rig``, ``cgavs synth scenes`` (640x480, one object colour per
rig, with ``--mcap``), ``cgavs estimate --color <that colour>`` and ``cgavs evaluate RESULTS TRUTH``.
The same scenes through the MCAP log are checked to give the same rows as through the folder
(one colour range over all frames, both ways; MCAP rows matched to frames by log time, all
columns but ``frame``/``stamp`` compared exactly).

Printed: the ``cgavs evaluate`` table per rig and over all rigs, plus this script's own
independent summary (detection rate, 3D axis angle error median/p95, distance of x_Mref
from the true axis, 2D line angle error) computed straight from ``truth.json``, and the 3D
axis error over all rigs by object kind (solids of revolution / prisms) and occlusion.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from estimate import CGAVS  # noqa: E402  (bench/estimate.py: this environment's cgavs)

sys.path.insert(0, str(ROOT))


def sh(*args: object) -> subprocess.CompletedProcess:
    res = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"failed: {' '.join(map(str, args))}\n{res.stdout}{res.stderr}")
    return res


COLOURS = ("red", "blue", "green", "yellow", "magenta", "orange", "cyan")


def mcap_check(d: Path, colour: str, folder_csv: Path) -> str:
    """Folder rows vs MCAP rows of the same scenes and options.

    Exact: a lossless log written from the folder (Foxglove CompressedImage PNG, log time =
    index / fps, so even the stamps agree with ``--fps``). Approximate: synth's own log (left raw
    Image, right JPEG, one right image dropped), matched to frames by log time.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from estimate import folder_to_mcap  # bench/estimate.py

    from cgavs.io.results import read_results

    lossless = d / "lossless.mcap"
    folder_to_mcap(d / "scenes", lossless, len(list((d / "scenes" / "left").iterdir())), fps=10.0)
    b = d / "check_lossless.csv"
    sh(CGAVS, "estimate", lossless, "--calib", d / "rig.yaml", "--color", colour, "-q", "-o", b)
    a = d / "check_folder.csv"
    sh(CGAVS, "estimate", d / "scenes", "--calib", d / "rig.yaml", "--color", colour, "--fps", "10", "-q",
       "-o", a)
    exact = a.read_bytes() == b.read_bytes()
    c = d / "check_synth_mcap.csv"
    sh(CGAVS, "estimate", d / "scenes" / "scenes.mcap", "--calib", d / "rig.yaml", "--color", colour, "-q",
       "-o", c)
    fa = read_results(folder_csv)
    rc = read_results(c)
    t0 = rc[0]["stamp"] if rc else 0.0
    diffs = []
    for r in rc:
        k = int(round((r["stamp"] - t0) * 10.0))
        ra = fa[k]
        if ra["status"] == "ok" and r["status"] == "ok":
            u = np.array([ra["axis_dx"], ra["axis_dy"], ra["axis_dz"]])
            v = np.array([r["axis_dx"], r["axis_dy"], r["axis_dz"]])
            diffs.append(math.degrees(math.acos(min(1.0, abs(float(u @ v))))))
    med = float(np.median(diffs)) if diffs else float("nan")
    return (f"lossless MCAP vs folder: {'identical bytes' if exact else 'DIFFERENT'}; "
            f"synth MCAP (JPEG right): {len(rc)} rows, axis differs from the folder run by median "
            f"{med:.3f} deg")


def own_summary(rows: list[dict], truth: list[dict]) -> dict[str, float]:
    """Independent metrics straight from truth.json."""
    tmap = {t["frame"]: t for t in truth}
    ok = [r for r in rows if r["status"] == "ok"]
    ang, dist, a2d = [], [], []
    for r in ok:
        t = tmap[r["frame"]]
        d = np.array(t["axis_dir"], float)
        p = np.array(t["axis_point"], float)
        a = np.array([r["axis_dx"], r["axis_dy"], r["axis_dz"]])
        x = np.array([r["mass_x"], r["mass_y"], r["mass_z"]])
        ang.append(math.degrees(math.acos(min(1.0, abs(float(a @ d))))))
        dist.append(float(np.linalg.norm(np.cross(x - p, d))) * 1e3)
        for side in ("left", "right"):
            dt = abs((r[f"{side}_theta"] - t[f"{side}_line"][0] + math.pi / 2) % math.pi - math.pi / 2)
            a2d.append(math.degrees(dt))
    def q(v, p):
        return float(np.percentile(v, p)) if v else float("nan")
    return {"frames": len(rows), "detected": len(ok) / max(1, len(rows)),
            "axis_deg_median": q(ang, 50), "axis_deg_p95": q(ang, 95),
            "mass_mm_median": q(dist, 50), "mass_mm_p95": q(dist, 95),
            "line2d_deg_median": q(a2d, 50), "line2d_deg_p95": q(a2d, 95)}


def by_kind(rows: list[dict], truth: list[dict]) -> str:
    """3D axis angle error and the distance of x_Mref from the true axis (mm; the synthetic rigs
    are in metres) by object kind (solids of revolution vs prisms) and occlusion."""
    tmap = {t["frame"]: t for t in truth}
    groups: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        if r["status"] != "ok":
            continue
        t = tmap[r["frame"]]
        d = np.array(t["axis_dir"], float)
        a = np.array([r["axis_dx"], r["axis_dy"], r["axis_dz"]])
        err = math.degrees(math.acos(min(1.0, abs(float(a @ d)))))
        w = np.array([r["mass_x"], r["mass_y"], r["mass_z"]]) - np.array(t["axis_point"], float)
        off = 1e3 * float(np.linalg.norm(w - d * float(w @ d)))
        kind = "prisms" if t["kind"] == "prism" else "solids of revolution"
        groups.setdefault(f"{kind}, {'occluded' if t['occluder'] else 'unoccluded'}", []).append((err, off))
    lines = ["3D axis angle by kind              n   median     p95   > 3 deg   x_Mref to axis median mm"]
    for name in sorted(groups):
        v = np.array(groups[name])
        lines.append(f"{name:32s} {len(v):4d} {np.median(v[:, 0]):8.3f} {np.percentile(v[:, 0], 95):7.2f} "
                     f"{int((v[:, 0] > 3).sum()):6d} {np.median(v[:, 1]):12.2f}")
    return "\n".join(lines)


def evaluate(results: Path, truth: Path) -> str:
    res = subprocess.run([CGAVS, "evaluate", str(results), str(truth)], capture_output=True, text=True)
    if res.returncode == 0:
        return res.stdout.rstrip() or res.stderr.rstrip()
    last = res.stderr.strip().splitlines()[-1] if res.stderr.strip() else str(res.returncode)
    return f"(cgavs evaluate failed: {last})"


def _fmt(summary: dict[str, float]) -> str:
    return json.dumps({k: round(v, 4) for k, v in summary.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, nargs="+", default=[1, 2, 3], help="rig seeds")
    ap.add_argument("--count", type=int, default=40, help="frames per rig")
    ap.add_argument("--keep", type=Path, default=None, help="keep scenes and results here")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--no-mcap-check", action="store_true")
    args = ap.parse_args()

    from cgavs.io.results import read_results, write_results

    tmp = Path(tempfile.mkdtemp(prefix="estimate_accuracy_"))
    all_rows, all_truth = [], []
    try:
        for i, seed in enumerate(args.rigs):
            colour = COLOURS[i % len(COLOURS)]
            d = tmp / f"rig{seed}"
            d.mkdir()
            sh(CGAVS, "synth", "rig", d / "rig.yaml", "--seed", seed, "-q")
            sh(CGAVS, "synth", "scenes", d / "scenes", "--rig", d / "rig.yaml", "--count", args.count,
               "--seed", 100 + seed, "--colour", colour, "--mcap", "-q")
            truth = json.loads((d / "scenes" / "truth.json").read_text())
            refs = d / "refs.csv"
            sh(CGAVS, "estimate", d / "scenes", "--calib", d / "rig.yaml", "--color", colour, "--fps", "10",
               "--jobs", args.jobs, "-q", "-o", refs)
            rows = read_results(refs)
            print(f"== rig seed {seed}, {colour}: cgavs evaluate {refs} {d / 'scenes' / 'truth.json'}")
            print(evaluate(refs, d / "scenes" / "truth.json"))
            print("   own summary:", _fmt(own_summary(rows, truth)))
            if not args.no_mcap_check:
                print("  ", mcap_check(d, colour, refs))
            # offset frame numbers so that all rigs can be evaluated together
            off = len(all_truth)
            for t in truth:
                all_truth.append({**t, "frame": t["frame"] + off})
            for r in rows:
                all_rows.append({**r, "frame": r["frame"] + off})
        allr, allt = tmp / "all_refs.csv", tmp / "all_truth.json"
        write_results(allr, all_rows)
        allt.write_text(json.dumps(all_truth))
        print(f"== all rigs ({len(all_truth)} frames)")
        print(evaluate(allr, allt))
        print("   own summary:", _fmt(own_summary(all_rows, all_truth)))
        print(by_kind(all_rows, all_truth))
    finally:
        if args.keep:
            shutil.copytree(tmp, args.keep, dirs_exist_ok=True, symlinks=True)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
