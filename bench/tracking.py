"""Tracking on smooth sequences: ``cgavs estimate`` with and without the previous frame's prior.

For every rig seed: ``cgavs synth rig``, a ``cgavs synth scenes --motion smooth`` sequence
(640x480, 10 fps, its object moving smoothly among fixed distractors) written as a raw
``sensor_msgs/msg/Image`` MCAP log (no image decoding cost), then the same log estimated twice
in this process, alternating: the defaults (every frame searched globally, the baseline) and
``tracking.theta_window_deg`` = ``--window`` (the authors' tracker: the vote only within the
window around the previous frame's line, and the refinement held inside it). Printed per
configuration: pairs per CPU-second of the whole runs and of a long log (the increment over
a one-pair run; ratios against the baseline of the same run), detection, and the 3D axis / 2D
line errors from :func:`cgavs.pipelines.evaluate.evaluate_pairs`. Every run starts with empty
lens-table caches, as a ``cgavs`` process does.

    python bench/tracking.py                 # 3 sequences x 60 frames, window 10 deg
    python bench/tracking.py --rigs 1 2 3 4 --count 100 --window 6
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from estimate import CGAVS, cpu_timed, folder_to_raw_mcap  # noqa: E402


def make_sequences(tmp: Path, rigs: list[int], count: int) -> list[tuple[Path, str]]:
    """For each rig seed: ``cgavs synth rig``, a ``--motion smooth`` sequence of ``count`` frames,
    as a raw ``bgr8`` MCAP log ``seqN/raw.mcap``; returns ``(folder, colour)`` per sequence."""
    from cgavs.pipelines.evaluate import load_truth

    logs = []
    for seed in rigs:
        d = tmp / f"seq{seed}"
        d.mkdir(parents=True)
        subprocess.run([CGAVS, "synth", "rig", str(d / "rig.yaml"), "--seed", str(seed), "-q"], check=True)
        subprocess.run([CGAVS, "synth", "scenes", str(d / "scenes"), "--rig", str(d / "rig.yaml"),
                        "--count", str(count), "--seed", str(100 + seed), "--motion", "smooth",
                        "--colour", "random", "-q"], check=True)
        folder_to_raw_mcap(d / "scenes", d / "raw.mcap")
        logs.append((d, load_truth(d / "scenes" / "truth.json")[0]["colour"]))
    return logs


def compare(logs: list[tuple[Path, str]], configs: dict[str, float | None], repeats: int,
            base_config: Path | None = None, verbose: bool = True
            ) -> list[tuple[str, float, float, dict]]:
    """Each log estimated with each tracking window of ``configs`` (``None``: the global search),
    alternating, ``repeats`` times (the minimum CPU time kept), every run with empty lens-table
    caches as a ``cgavs`` process starts (else the configuration that runs second on a log
    would find the first one's tables); returns ``(name, pairs per CPU-second of the whole
    runs, of a long log, evaluate_pairs report)`` per configuration. The long-log rate is the
    increment over a one-pair run of the same log and configuration, ``(n - 1) / (c_n - c_1)``
    (what a run pays once: opening the log, the calibration, the lens tables of the first
    frame), as ``bench/estimate.py`` reports for its inputs."""
    from cgavs.io.estimate_config import load_estimate_config
    from cgavs.pipelines.estimate import run_estimate
    from cgavs.pipelines.evaluate import evaluate_pairs, load_results, load_truth, match
    from cgavs.vision import lens

    def cold(*args, **kwargs) -> float:
        lens._CACHE.clear()
        return cpu_timed(run_estimate, *args, **kwargs)[1]

    cpu = {name: [0.0] * len(logs) for name in configs}
    one = {name: [0.0] * len(logs) for name in configs}
    pairs: dict[str, list] = {name: [] for name in configs}
    frames = 0
    for rep in range(repeats):
        for k, (d, colour) in enumerate(logs):
            truth = load_truth(d / "scenes" / "truth.json")
            frames += len(truth) if rep == 0 else 0
            for name, window in configs.items():
                params = load_estimate_config(base_config, {"color": colour})
                params = dataclasses.replace(params, tracking=dataclasses.replace(
                    params.tracking, theta_window_deg=window))
                out = d / f"{'track' if window else 'global'}.csv"
                c = cold(d / "raw.mcap", d / "rig.yaml", out, params=params)
                c1 = cold(d / "raw.mcap", d / "rig.yaml", d / "one.csv", params=params, end=0.05)
                cpu[name][k] = c if rep == 0 else min(cpu[name][k], c)
                one[name][k] = c1 if rep == 0 else min(one[name][k], c1)
                if rep == 0:
                    got = match(load_results(out), truth)[1]
                    pairs[name] += got
                    if verbose:
                        ev = evaluate_pairs(got)
                        print(f"  sequence {d.name} ({truth[0]['kind']}, {colour}), {name}: detection "
                              f"{100 * ev['detection_rate']:.1f} %, 3D axis median "
                              f"{ev['metrics']['axis_angle_deg']['median']:.3f} deg")
    return [(name, frames / sum(cpu[name]), (frames - len(logs)) / (sum(cpu[name]) - sum(one[name])),
             evaluate_pairs(pairs[name])) for name in configs]


def print_table(results: list[tuple[str, float, float, dict]]) -> None:
    """The :func:`compare` results, rates as ratios against the first configuration's."""
    base, base_long = results[0][1], results[0][2]
    print(f"\n{'configuration':32s} {'pairs/CPU-s':>11s} {'x base':>7s} {'long log':>9s} {'x base':>7s} "
          f"{'detect':>7s} {'3D med':>7s} {'3D p95':>7s} {'2D med':>7s} {'x_Mref med mm':>13s}")
    for name, rate, long_rate, rep in results:
        m = rep["metrics"]
        print(f"{name:32s} {rate:11.1f} {rate / base:7.3f} {long_rate:9.1f} {long_rate / base_long:7.3f} "
              f"{100 * rep['detection_rate']:6.1f}% "
              f"{m['axis_angle_deg']['median']:7.3f} {m['axis_angle_deg']['p95']:7.3f} "
              f"{np.mean([m['left_angle_deg']['median'], m['right_angle_deg']['median']]):7.3f} "
              f"{m['mass_to_axis_mm']['median']:13.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rigs", type=int, nargs="+", default=[1, 2, 3], help="rig and sequence seeds")
    ap.add_argument("--count", type=int, default=60, help="frames per sequence")
    ap.add_argument("--window", type=float, default=10.0, help="tracking.theta_window_deg (degrees)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per configuration (minimum kept)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the sequences and results here")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_tracking_") as td:
        tmp = args.keep or Path(td)
        logs = make_sequences(tmp, args.rigs, args.count)
        print(f"{len(logs)} smooth sequences x {args.count} frames, 640x480, raw MCAP; "
              f"load average at start: {os.getloadavg()[0]:.1f}")
        configs = {"global search (baseline)": None, f"tracking, window {args.window:g} deg": args.window}
        print_table(compare(logs, configs, args.repeats))


if __name__ == "__main__":
    main()
