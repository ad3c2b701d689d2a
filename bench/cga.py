"""Benchmark of the CGA core: `python bench/cga.py [--n 100000] [--no-clifford]`.

Prints, from one run on this machine: batched motor sandwich of points (one motor for all
points, and one motor per point), batched motor*motor products, the single-item per-call
overhead, the same work through a dense 32x32x32 einsum baseline, and through kingdon and
clifford when they are installed, as ratios to cgavs' fast path. Also `import cgavs.cga` time.
"""

from __future__ import annotations

import os

# single-threaded BLAS: idle OpenBLAS worker threads spin after a matmul/einsum and steal the CPU
# from whatever is timed next on a small machine
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))

import cgavs.cga as cga  # noqa: E402
from cgavs.cga import _tables  # noqa: E402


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
    """Collects candidates per section and times them interleaved (round-robin), so that a
    load spike on this shared machine hits every candidate alike; reports the best round."""

    def __init__(self, rounds: int) -> None:
        self.rows: dict[str, float] = {}
        self.rounds = rounds
        self.pending: list[tuple[str, Callable[[], object], int, int]] = []

    def add(self, name: str, fn: Callable[[], object], items: int, number: int = 1) -> None:
        self.pending.append((name, fn, items, number))

    def run(self) -> None:
        best_t = {name: float("inf") for name, *_ in self.pending}
        for _name, fn, _, _ in self.pending:
            fn()  # warm-up (kingdon code generation, clifford JIT, kernel caches)
        for _ in range(self.rounds):
            for name, fn, _items, number in self.pending:
                t0 = time.perf_counter()
                for _ in range(number):
                    fn()
                best_t[name] = min(best_t[name], (time.perf_counter() - t0) / number)
        ref = None
        for name, _fn, items, _number in self.pending:
            per = best_t[name] / items
            self.rows[name] = per
            ref = per if ref is None else ref
            print(f"  {name:<50s} {per * 1e6:11.4f} µs/item {per / ref:8.2f}x", flush=True)
        self.pending = []


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100_000, help="batch size (default 100000)")
    ap.add_argument("--rounds", type=int, default=10, help="interleaved timing rounds (default 10)")
    ap.add_argument("--no-clifford", action="store_true", help="skip clifford (slow import/JIT)")
    ap.add_argument("--no-tuned", action="store_true",
                    help="skip the re-run with cga.tune_allocator()")
    args = ap.parse_args()
    n = args.n
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q[np.linalg.det(q) < 0, :, 0] *= -1
    motors = cga.motor_array_from_rt(q, rng.normal(size=(n, 3)))
    motors2 = motors[::-1].copy()
    pts = rng.normal(size=(n, 3))
    one = motors[0]
    mcm, m2cm, pcm = (np.ascontiguousarray(v.T) for v in (motors, motors2, pts))
    tab = Table(args.rounds)
    dense = _tables.dense_table("gp")
    m_small = 2000
    Mmv, M2mv, Xmv = cga.motor_multivector(motors), cga.motor_multivector(motors2), cga.up(pts)
    Mv, M2v, Xv = Mmv.values[:m_small], M2mv.values[:m_small], Xmv.values[:m_small]
    Mr = (~Mmv).values[:m_small]

    np_t, cga_t = import_time()
    print(f"import numpy: {np_t * 1e3:.1f} ms; import cgavs.cga on top: {cga_t * 1e3:.1f} ms "
          f"(total {(np_t + cga_t) * 1e3:.1f} ms; target < 200 ms)")

    kalg = None
    try:
        import kingdon

        kalg = kingdon.Algebra(4, 1)
        mk = (0, 3, 5, 6, 9, 10, 12, 17, 18, 20, 15, 23)  # motor blades as bitmasks
        pk = (1, 2, 4, 8, 16)
        ik, ip = _tables.INDEX_OF_MASK[list(mk)], _tables.INDEX_OF_MASK[list(pk)]
        Mk = kalg.multivector(values=Mmv.values[:, ik].T.copy(), keys=mk)
        M2k = kalg.multivector(values=M2mv.values[:, ik].T.copy(), keys=mk)
        Xk = kalg.multivector(values=Xmv.values[:, ip].T.copy(), keys=pk)
    except ImportError:
        print("kingdon not installed")

    # ------------------------------------------------------------------ sandwich of points
    print(f"\nmotor sandwich of {n} points (cgavs: down(M up(x) ~M) -> x'; kingdon: M >> X):")
    tab.add("cgavs apply_motor_to_points, motor per point",
            lambda: cga.apply_motor_to_points(motors, pts), n)
    tab.add("cgavs apply_motor_to_points_cm (component-major)",
            lambda: cga.apply_motor_to_points_cm(mcm, pcm), n)
    tab.add("cgavs apply_motor_to_points, one motor", lambda: cga.apply_motor_to_points(one, pts),
            n)
    tab.add("cgavs Multivector M * X * ~M (sparse engine)", lambda: Mmv * Xmv * ~Mmv, n)

    def dense_sandwich():
        y = np.einsum("ni,nj,ijk->nk", Mv, Xv, dense, optimize=True)
        return np.einsum("ni,nj,ijk->nk", y, Mr, dense, optimize=True)

    tab.add(f"dense 32^3 einsum (on {m_small} items)", dense_sandwich, m_small)
    if kalg is not None:
        tab.add("kingdon M >> X (array-valued)", lambda: Mk >> Xk, n)
    tab.run()

    # ------------------------------------------------------------------ motor * motor
    print(f"\nmotor * motor, {n} pairs:")
    tab.add("cgavs motor_product (compact (...,8))", lambda: cga.motor_product(motors, motors2), n)
    tab.add("cgavs motor_product_cm (component-major)", lambda: cga.motor_product_cm(mcm, m2cm), n)
    tab.add("cgavs Multivector M1 * M2 (sparse engine)", lambda: Mmv * M2mv, n)
    tab.add(f"dense 32^3 einsum (on {m_small} items) ",
            lambda: np.einsum("ni,nj,ijk->nk", Mv, M2v, dense, optimize=True), m_small)
    if kalg is not None:
        tab.add("kingdon M1 * M2 (array-valued)", lambda: Mk * M2k, n)
    tab.run()

    # ------------------------------------------------------------------ tuned allocator
    if not args.no_tuned and cga.tune_allocator():
        print(f"\nsame batches after cga.tune_allocator() (glibc keeps freed blocks; all "
              f"libraries benefit), {n} items:")
        tab.add("[tuned] cgavs apply_motor_to_points, motor per point",
                lambda: cga.apply_motor_to_points(motors, pts), n)
        tab.add("[tuned] cgavs apply_motor_to_points_cm (component-major)",
                lambda: cga.apply_motor_to_points_cm(mcm, pcm), n)
        tab.add("[tuned] cgavs Multivector M * X * ~M (sparse engine)", lambda: Mmv * Xmv * ~Mmv, n)
        tab.add("[tuned] cgavs motor_product (compact (...,8))",
                lambda: cga.motor_product(motors, motors2), n)
        tab.add("[tuned] cgavs motor_product_cm (component-major)",
                lambda: cga.motor_product_cm(mcm, m2cm), n)
        if kalg is not None:
            tab.add("[tuned] kingdon M >> X (array-valued)", lambda: Mk >> Xk, n)
            tab.add("[tuned] kingdon M1 * M2 (array-valued)", lambda: Mk * M2k, n)
        tab.run()

    # ------------------------------------------------------------------ single item
    print("\nsingle items (per-call overhead):")
    a, b = motors[0], motors[1]
    A, B = cga.motor_multivector(a), cga.motor_multivector(b)
    Xs = cga.up(pts[0])
    tab.add("cgavs motor_product(a (8,), b (8,))", lambda: cga.motor_product(a, b), 1, 300)
    tab.add("cgavs Multivector A * B", lambda: A * B, 1, 300)
    tab.add("cgavs apply_motor_to_points(a, x (3,))",
            lambda: cga.apply_motor_to_points(a, pts[0]), 1, 300)
    tab.add("cgavs Multivector A * X * ~A", lambda: A * Xs * ~A, 1, 300)
    tab.add("dense 32^3 einsum A * B",
            lambda: np.einsum("i,j,ijk->k", A.values, B.values, dense, optimize=True), 1, 30)
    if kalg is not None:
        ka = kalg.multivector(values=A.values[ik], keys=mk)
        kb = kalg.multivector(values=B.values[ik], keys=mk)
        kx = kalg.multivector(values=Xs.values[ip], keys=pk)
        tab.add("kingdon A * B", lambda: ka * kb, 1, 100)
        tab.add("kingdon A >> X", lambda: ka >> kx, 1, 100)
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
            cx = clifford.MultiVector(lay, Xs.values.copy())
            t0 = time.perf_counter()
            _ = ca * cb
            t_first = time.perf_counter() - t0
            print(f"  (clifford: import g3c {t_imp:.2f} s, first product {t_first:.2f} s)")
            tab.add("clifford A * B", lambda: ca * cb, 1, 100)
            tab.add("clifford A * X * ~A", lambda: ca * cx * ~ca, 1, 100)
        except ImportError:
            print("  clifford not installed")
    tab.run()
    summary(tab.rows)


# reference speeds quoted in issue 2 for this kind of machine (unloaded)
ISSUE_REF = {"kingdon M >> X (array-valued)": 0.18e-6,
             "[tuned] kingdon M >> X (array-valued)": 0.18e-6,
             "kingdon A * B": 47e-6, "clifford A * B": 13.5e-6}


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
        ("[tuned] batched sandwich, motor per point",
         "[tuned] cgavs apply_motor_to_points, motor per point",
         "[tuned] kingdon M >> X (array-valued)"),
        ("[tuned] batched sandwich, component-major",
         "[tuned] cgavs apply_motor_to_points_cm (component-major)",
         "[tuned] kingdon M >> X (array-valued)"),
        ("batched motor*motor", "cgavs motor_product (compact (...,8))",
         "kingdon M1 * M2 (array-valued)"),
        ("[tuned] batched motor*motor", "[tuned] cgavs motor_product (compact (...,8))",
         "[tuned] kingdon M1 * M2 (array-valued)"),
        ("[tuned] batched motor*motor, component-major",
         "[tuned] cgavs motor_product_cm (component-major)",
         "[tuned] kingdon M1 * M2 (array-valued)"),
        ("batched motor*motor, generic Multivector", "cgavs Multivector M1 * M2 (sparse engine)",
         "kingdon M1 * M2 (array-valued)"),
        ("single motor product", "cgavs motor_product(a (8,), b (8,))", "kingdon A * B"),
        ("single motor product", "cgavs motor_product(a (8,), b (8,))", "clifford A * B"),
        ("single Multivector product", "cgavs Multivector A * B", "kingdon A * B"),
        ("single Multivector product", "cgavs Multivector A * B", "clifford A * B"),
        ("single point sandwich", "cgavs apply_motor_to_points(a, x (3,))", "kingdon A >> X"),
        ("single point sandwich, Multivector", "cgavs Multivector A * X * ~A", "kingdon A >> X"),
        ("single point sandwich, Multivector", "cgavs Multivector A * X * ~A",
         "clifford A * X * ~A"),
    ]
    for label, ours, theirs in pairs:
        if ours in rows and theirs in rows:
            r = rows[theirs] / rows[ours]
            who = theirs.replace("[tuned] ", "").split()[0]
            line = f"  {label:<46s} {r:6.2f}x as fast as {who}"
            if theirs in ISSUE_REF:
                line += (f"  (at the issue's reference {ISSUE_REF[theirs] * 1e6:g} µs for "
                         f"{who}: ~{ISSUE_REF[theirs] / r * 1e6:.3g} µs)")
            print(line)
    print("targets: batched sandwich < 0.18 µs/item, single motor product < 10 µs, "
          "import cgavs.cga < 200 ms")


if __name__ == "__main__":
    main()
