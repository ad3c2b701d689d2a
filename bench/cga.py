"""Benchmark of the CGA core: `python bench/cga.py [--n 100000] [--no-clifford]`.

Prints, from one run on this machine: batched motor sandwich of points (one motor for all
points, and one motor per point), batched motor*motor products, the single-item per-call
overhead, the same work through a dense 32x32x32 einsum baseline, and through kingdon and
clifford when they are installed, as ratios to cgavs' fast path. Also `import cgavs.cga` time.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))

import cgavs.cga as cga  # noqa: E402
from cgavs.cga import _tables  # noqa: E402


def best(fn: Callable[[], object], repeat: int = 7, number: int = 1) -> float:
    """Best wall time of ``number`` calls, in seconds per call."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def import_time() -> tuple[float, float]:
    code = (
        "import time; t0=time.perf_counter(); import numpy; t1=time.perf_counter(); "
        "import cgavs.cga; t2=time.perf_counter(); print(t1-t0, t2-t1)"
    )
    runs = []
    for _ in range(5):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True).stdout.split()
        runs.append((float(out[0]), float(out[1])))
    np_t = min(r[0] for r in runs)
    cga_t = min(r[1] for r in runs)
    return np_t, cga_t


class Table:
    def __init__(self) -> None:
        self.rows: dict[str, float] = {}

    def add(self, section: str, name: str, per_item_s: float, ref_s: float | None) -> None:
        self.rows[name] = per_item_s
        ratio = "" if ref_s is None else f"{per_item_s / ref_s:9.1f}x"
        print(f"  {name:<46s} {per_item_s * 1e6:11.4f} µs/item {ratio}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100_000, help="batch size (default 100000)")
    ap.add_argument("--no-clifford", action="store_true", help="skip clifford (slow import/JIT)")
    args = ap.parse_args()
    n = args.n
    rng = np.random.default_rng(0)
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q[np.linalg.det(q) < 0, :, 0] *= -1
    motors = cga.motor_array_from_rt(q, rng.normal(size=(n, 3)))
    motors2 = motors[::-1].copy()
    pts = rng.normal(size=(n, 3))
    one = motors[0]
    tab = Table()
    dense = _tables.dense_table("gp")

    np_t, cga_t = import_time()
    print(f"import numpy: {np_t * 1e3:.1f} ms; import cgavs.cga on top: {cga_t * 1e3:.1f} ms "
          f"(total {(np_t + cga_t) * 1e3:.1f} ms; target < 200 ms)")

    # ------------------------------------------------------------------ sandwich of points
    print(f"\nmotor sandwich of {n} points (down(M up(x) ~M)):")
    ref = best(lambda: cga.apply_motor_to_points(motors, pts)) / n
    tab.add("sandwich", "cgavs apply_motor_to_points, motor per point", ref, None)
    mcm, pcm = np.ascontiguousarray(motors.T), np.ascontiguousarray(pts.T)
    tab.add("sandwich", "cgavs apply_motor_to_points_cm (component-major)",
            best(lambda: cga.motors.apply_motor_to_points_cm(mcm, pcm)) / n, ref)
    tab.add("sandwich", "cgavs apply_motor_to_points, one motor",
            best(lambda: cga.apply_motor_to_points(one, pts)) / n, ref)
    Mmv = cga.motor_multivector(motors)
    Xmv = cga.up(pts)
    tab.add("sandwich", "cgavs Multivector M * X * ~M (sparse engine)",
            best(lambda: Mmv * Xmv * ~Mmv, repeat=3) / n, ref)
    m_small = 2000
    Mv, Xv = Mmv.values[:m_small], Xmv.values[:m_small]
    Mr = (~Mmv).values[:m_small]

    def dense_sandwich():
        y = np.einsum("ni,nj,ijk->nk", Mv, Xv, dense, optimize=True)
        return np.einsum("ni,nj,ijk->nk", y, Mr, dense, optimize=True)

    tab.add("sandwich", f"dense 32^3 einsum (on {m_small} items)",
            best(dense_sandwich, repeat=3) / m_small, ref)
    kalg = None
    try:
        import kingdon

        kalg = kingdon.Algebra(4, 1)
        mk = (0, 3, 5, 6, 9, 10, 12, 17, 18, 20, 15, 23)  # motor blades as bitmasks
        Mfull = Mmv.values
        Mk = kalg.multivector(values=Mfull[:, _tables.INDEX_OF_MASK[list(mk)]].T.copy(), keys=mk)
        pk = (1, 2, 4, 8, 16)
        Xk = kalg.multivector(values=Xmv.values[:, _tables.INDEX_OF_MASK[list(pk)]].T.copy(),
                              keys=pk)
        tab.add("sandwich", "kingdon M >> X (array-valued)", best(lambda: Mk >> Xk, repeat=3) / n,
                ref)
    except ImportError:
        print("  kingdon not installed")

    # ------------------------------------------------------------------ motor * motor
    print(f"\nmotor * motor, {n} pairs:")
    refm = best(lambda: cga.motor_product(motors, motors2)) / n
    tab.add("product", "cgavs motor_product (compact (...,8))", refm, None)
    m2cm = np.ascontiguousarray(motors2.T)
    tab.add("product", "cgavs motor_product_cm (component-major)",
            best(lambda: cga.motors.motor_product_cm(mcm, m2cm)) / n, refm)
    M2mv = cga.motor_multivector(motors2)
    tab.add("product", "cgavs Multivector M1 * M2 (sparse engine)",
            best(lambda: Mmv * M2mv, repeat=3) / n, refm)
    M2v = M2mv.values[:m_small]
    tab.add("product", f"dense 32^3 einsum (on {m_small} items)",
            best(lambda: np.einsum("ni,nj,ijk->nk", Mv, M2v, dense, optimize=True), repeat=3)
            / m_small, refm)
    if kalg is not None:
        M2k = kalg.multivector(values=M2mv.values[:, _tables.INDEX_OF_MASK[list(mk)]].T.copy(),
                               keys=mk)
        tab.add("product", "kingdon M1 * M2 (array-valued)", best(lambda: Mk * M2k, repeat=3) / n,
                refm)

    # ------------------------------------------------------------------ single item
    print("\nsingle motor * motor (per-call overhead):")
    a, b = motors[0], motors[1]
    refs = best(lambda: cga.motor_product(a, b), repeat=5, number=2000)
    tab.add("single", "cgavs motor_product(a (8,), b (8,))", refs, None)
    A, B = cga.motor_multivector(a), cga.motor_multivector(b)
    tab.add("single", "cgavs Multivector A * B", best(lambda: A * B, repeat=5, number=2000), refs)
    tab.add("single", "cgavs apply_motor_to_points(a, x (3,))",
            best(lambda: cga.apply_motor_to_points(a, pts[0]), repeat=5, number=2000), refs)
    Xs = cga.up(pts[0])
    tab.add("single", "cgavs Multivector A * X * ~A",
            best(lambda: A * Xs * ~A, repeat=5, number=1000), refs)
    tab.add("single", "dense 32^3 einsum A * B",
            best(lambda: np.einsum("i,j,ijk->k", A.values, B.values, dense, optimize=True),
                 repeat=5, number=200), refs)
    if kalg is not None:
        ka = kalg.multivector(values=A.values[_tables.INDEX_OF_MASK[list(mk)]], keys=mk)
        kb = kalg.multivector(values=B.values[_tables.INDEX_OF_MASK[list(mk)]], keys=mk)
        tab.add("single", "kingdon A * B", best(lambda: ka * kb, repeat=5, number=500), refs)
    if not args.no_clifford:
        try:
            t0 = time.perf_counter()
            import clifford
            from clifford import g3c

            t_imp = time.perf_counter() - t0
            lay = g3c.layout
            assert list(lay.names)[1:6] == ["e1", "e2", "e3", "e4", "e5"]
            ca = clifford.MultiVector(lay, A.values.copy())
            cb = clifford.MultiVector(lay, B.values.copy())
            t0 = time.perf_counter()
            _ = ca * cb
            t_first = time.perf_counter() - t0
            print(f"  (clifford: import g3c {t_imp:.2f} s, first product {t_first:.2f} s)")
            tab.add("single", "clifford A * B", best(lambda: ca * cb, repeat=5, number=500), refs)
            cx = clifford.MultiVector(lay, Xs.values.copy())
            tab.add("single", "clifford A * X * ~A",
                    best(lambda: ca * cx * ~ca, repeat=5, number=300), refs)
        except ImportError:
            print("  clifford not installed")

    summary(tab.rows)


# reference speeds quoted in issue 2 for this kind of machine (unloaded)
ISSUE_REF = {"kingdon M >> X (array-valued)": 0.18e-6, "kingdon A * B": 47e-6,
             "clifford A * B": 13.5e-6}


def summary(rows: dict[str, float]) -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nsummary (load average {load:.1f} on {os.cpu_count()} cores; ratios from the same "
          "run cancel most of the machine load):")
    pairs = [
        ("batched sandwich, motor per point", "cgavs apply_motor_to_points, motor per point",
         "kingdon M >> X (array-valued)"),
        ("batched sandwich, component-major", "cgavs apply_motor_to_points_cm (component-major)",
         "kingdon M >> X (array-valued)"),
        ("batched sandwich, generic Multivector", "cgavs Multivector M * X * ~M (sparse engine)",
         "kingdon M >> X (array-valued)"),
        ("batched motor*motor", "cgavs motor_product (compact (...,8))",
         "kingdon M1 * M2 (array-valued)"),
        ("batched motor*motor, generic Multivector", "cgavs Multivector M1 * M2 (sparse engine)",
         "kingdon M1 * M2 (array-valued)"),
        ("single motor product", "cgavs motor_product(a (8,), b (8,))", "kingdon A * B"),
        ("single motor product", "cgavs motor_product(a (8,), b (8,))", "clifford A * B"),
        ("single Multivector product", "cgavs Multivector A * B", "kingdon A * B"),
        ("single Multivector product", "cgavs Multivector A * B", "clifford A * B"),
    ]
    for label, ours, theirs in pairs:
        if ours in rows and theirs in rows:
            r = rows[theirs] / rows[ours]
            line = (f"  {label:<42s} {r:6.2f}x faster than {theirs.split()[0]}")
            if theirs in ISSUE_REF:
                line += (f"  (at the issue's reference {ISSUE_REF[theirs] * 1e6:g} µs for "
                         f"{theirs.split()[0]}: ~{ISSUE_REF[theirs] / r * 1e6:.3g} µs)")
            print(line)
    print("targets: batched sandwich < 0.18 µs/item, single motor product < 10 µs, "
          "import cgavs.cga < 200 ms")


if __name__ == "__main__":
    main()
