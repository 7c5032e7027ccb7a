"""Geometry timings: workspace meshes, margins, fixture distance queries and clearances.

Prints medians of a few runs and ratios against peers measured in the same run
(trimesh's own signed distance for the distance grid).  Not a test: no timed
assertions.  Run: python bench/bench_geometry.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import trimesh

from orthopost.geometry.fixture import fixture_from_triangles
from orthopost.geometry.interference import body_poses, clearance, fixture_distance
from orthopost.geometry.workspace import boundary_margin, workspace_meshes
from orthopost.machine import default_machine


def median_time(fn, runs=3):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def poses(machine, p_machine):
    pk = machine.machine_to_kinematic(p_machine)
    x, y, z = pk.T
    L = machine.L
    rho = pk + np.sqrt(L * L - np.stack((y * y + z * z, x * x + z * z, x * x + y * y), axis=1))
    return body_poses(pk, rho, machine)


def main():
    m = default_machine()
    rng = np.random.default_rng(0)
    for h in (8.0, 6.0, 4.0):
        t = median_time(lambda: workspace_meshes(m, h), runs=1)
        print(f"workspace meshes, {h:g} mm grid: {t:.2f} s")
    p = rng.uniform(m.prescribed_box[0], m.prescribed_box[1], size=(200_000, 3))
    t = median_time(lambda: boundary_margin(p, m))
    print(f"boundary_margin: {t / len(p) * 1e6:.2f} us/sample ({len(p)} samples)")

    box = trimesh.creation.box(bounds=[[-50, -50, -95], [50, 50, -70]])
    fx = fixture_from_triangles(box.triangles, "box")
    t = median_time(lambda: fixture_distance(fx, m), runs=1)
    grid = fixture_distance(fx, m)
    print(f"fixture distance grid (100 x 100 x 25 mm box, {grid.spacing:g} mm): {t:.2f} s, {grid.shape}")
    q = m.machine_to_kinematic(rng.uniform((-60, -60, -100), (60, 60, -60), size=(20_000, 3)))
    ours = median_time(lambda: grid(q))
    peer = median_time(lambda: trimesh.proximity.signed_distance(box, m.kinematic_to_machine(q)), runs=1)
    print(f"signed distance query: grid {ours / len(q) * 1e9:.0f} ns/pt, trimesh {peer / len(q) * 1e9:.0f} ns/pt,"
          f" ratio {peer / ours:.0f}x")

    n = 20_000
    near = rng.uniform(-60, 60, (n, 3))
    near[:, 2] = rng.uniform(-20, 40, n)  # tool always over the box
    far = near.copy()
    far[:, 2] += 60.0  # tool 10 mm or more above it
    for name, pts in (("near the fixture", near), ("clear of it", far)):
        ps = poses(m, pts)
        t = median_time(lambda: clearance(ps, grid))
        print(f"clearance, every body, samples {name}: {t / n * 1e6:.1f} us/sample")


if __name__ == "__main__":
    main()
