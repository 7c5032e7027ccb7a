"""Benchmark: the kinematics stage.

1. ``evaluate()`` throughput (samples/s, ns/sample) at 1 M and 10 M samples of
   a raster path through the prescribed cube (every JointSamples field), with
   the peak memory the outputs need.
2. Transmission factors: the closed form (``transmission_factors``) against
   the obvious peer, ``np.linalg.svd`` of J⁻¹ batched over the samples
   (singular values only), on the same points, in ns/sample, and their ratio.

Medians of ``--repeat`` runs, wall clock and CPU time of this process
(``time.process_time``: user + system, which stays meaningful when other
jobs share the cores; numpy runs these single-threaded).

    python bench/bench_kinematics.py [--sizes 1000000 10000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def raster(n: int, machine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n samples 0.5 mm apart along a boustrophedon over the cube (machine frame)."""
    lo, hi = machine.kinematic_to_machine(machine.prescribed_box)
    rng = np.random.default_rng(0)
    s = np.arange(n) * 0.5
    width = hi[0] - lo[0]
    row = s // width
    u = s - row * width
    x = np.where(row % 2 == 0, lo[0] + u, hi[0] - u)
    y = lo[1] + (row * 1.0) % (hi[1] - lo[1])
    z = lo[2] + (row * 0.01) % (hi[2] - lo[2])
    p = np.stack([x, y, z], axis=1)
    tangent = np.zeros_like(p)
    tangent[:, 0] = np.where(row % 2 == 0, 1.0, -1.0)
    curvature = rng.normal(scale=1e-3, size=p.shape)
    return p, tangent, curvature


def timed(fn, repeat: int) -> tuple[float, float]:
    """Median wall-clock and CPU seconds of ``repeat`` calls."""
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def bench_evaluate(sizes, repeat):
    from types import SimpleNamespace

    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine

    machine = default_machine()
    print("evaluate(): every JointSamples field, raster through the prescribed cube")
    print(f"{'samples':>12} {'wall s':>8} {'cpu s':>8} {'wall ns/sample':>15} "
          f"{'cpu ns/sample':>14} {'output MB':>10}")
    for n in sizes:
        p, t, c = raster(n, machine)
        samples = SimpleNamespace(p=p, tangent=t, curvature=c)
        wall, cpu = timed(lambda: evaluate(samples, machine), repeat)  # result dropped at once
        j = evaluate(samples, machine)
        mb = sum(getattr(j, f).nbytes for f in j.__dataclass_fields__) / 1e6
        del j
        print(f"{n:>12,} {wall:>8.3f} {cpu:>8.3f} {wall / n * 1e9:>15.1f} {cpu / n * 1e9:>14.1f} "
              f"{mb:>10.0f}")


def bench_psi(n, repeat):
    from orthopost.kinematics import (inverse, inverse_jacobian, leg_directions,
                                      transmission_factors)
    from orthopost.kinematics.conditioning import _transmission_soa
    from orthopost.kinematics.orthoglide import _det_soa, _diag_soa, _soa
    from orthopost.kinematics.stage import CHUNK
    from orthopost.machine import default_machine

    machine = default_machine()
    lo, hi = machine.prescribed_box
    p = np.random.default_rng(1).uniform(lo, hi, size=(n, 3))
    rho, _ = inverse(p, machine.L)
    N = leg_directions(p, rho, machine.L)
    jinv = inverse_jacobian(N)
    Ns = _soa(N)
    ne, det = _diag_soa(Ns), _det_soa(Ns)

    def closed_chunked():  # as evaluate() runs it: component-first chunks
        for a in range(0, n, CHUNK):
            _transmission_soa(Ns[:, :, a:a + CHUNK], ne[:, a:a + CHUNK], det[a:a + CHUNK])

    runs = {
        "closed form, chunked SoA (as in evaluate)": closed_chunked,
        "closed form, transmission_factors(N)": lambda: transmission_factors(N),
        "np.linalg.svd(J⁻¹, compute_uv=False)": lambda: np.linalg.svd(jinv, compute_uv=False),
    }
    print(f"\ntransmission factors of {n:,} samples (median of {repeat}; ns/sample, "
          "ratio = svd / this)")
    res = {name: timed(fn, repeat) for name, fn in runs.items()}
    svd_wall, svd_cpu = res["np.linalg.svd(J⁻¹, compute_uv=False)"]
    for name, (wall, cpu) in res.items():
        print(f"  {name:<44} wall {wall / n * 1e9:>7.1f} (x{svd_wall / wall:>4.1f})"
              f"   cpu {cpu / n * 1e9:>7.1f} (x{svd_cpu / cpu:>4.1f})")
    # same answer (a benchmark of wrong numbers is worthless)
    psi, _ = transmission_factors(N)
    ref = 1.0 / np.linalg.svd(jinv, compute_uv=False)
    print(f"  max |psi / psi_svd - 1| = {np.abs(psi / ref - 1).max():.2e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--psi-samples", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    bench_evaluate(args.sizes, args.repeat)
    bench_psi(args.psi_samples, args.repeat)


if __name__ == "__main__":
    main()
