"""Programs the streaming tests run: the samples plus generated ones that put every kind
of junction at chunk cuts (G64 blends, exact stops, dwells, rapids, tool changes)."""

from __future__ import annotations

import math
import sys
from functools import lru_cache

from tests.conftest import ROOT, SAMPLES

sys.path.insert(0, str(ROOT / "bench"))
from gen_hsm import generate  # noqa: E402


def _zigzag(mode: str, n: int = 40) -> str:
    """Short G1 moves with small turns and a few arcs, in path mode ``mode``."""
    out = ["G21 G90 G17 G94", mode, "S10000 M3", "G0 X-20 Y-20 Z5", "G1 Z-2 F800"]
    for i in range(n):
        x = -20 + i
        y = -20 + 3 * math.sin(i / 3.0)
        out.append(f"G1 X{x:.3f} Y{y:.3f} F{1500 + 100 * (i % 5)}")
        if i % 13 == 6:
            out.append(f"G3 X{x + 2:.3f} Y{y:.3f} I1 J0")
    out += ["G0 Z5", "M5", "M30"]
    return "\n".join(out) + "\n"


def _dwells_and_tools() -> str:
    """Tool changes, dwells (also two in a row and one at the very end), rapids between cuts."""
    out = ["G21 G90 G17 G94 G61", "T1 M6", "S9000 M3 M8", "G0 X0 Y0 Z10"]
    for k in range(6):
        x0 = -30 + 10 * k
        out += [f"G0 X{x0} Y-10", "G1 Z-1 F600", "G4 P0.5"]
        if k % 2:
            out.append("G4 P0.25")
        out += [f"G1 X{x0 + 5} Y-5 F2000", f"G2 X{x0 + 5} Y5 I0 J5", f"G1 X{x0} Y10", "G0 Z10"]
        if k == 2:
            out += ["M5", "T2 M6", "S12000 M3"]
    out += ["G4 P1", "M30"]
    return "\n".join(out) + "\n"


@lru_cache(maxsize=None)
def programs() -> dict[str, str]:
    """name -> program text."""
    progs = {p.name: p.read_text() for p in sorted(SAMPLES.glob("*.ngc"))}
    hsm = generate(400, seed=3)
    progs["hsm-g64.ngc"] = hsm.replace("G17 G21", "G17 G21 G64 P0.01", 1)
    progs["hsm-g61.ngc"] = generate(300, seed=4)
    progs["zigzag-g64.ngc"] = _zigzag("G64")
    progs["zigzag-g61.1.ngc"] = _zigzag("G61.1")
    progs["dwells-tools.ngc"] = _dwells_and_tools()
    progs["many-warnings.ngc"] = _many_warnings()
    progs["fast-feeds.ngc"] = _fast_feeds()
    return progs


def _many_warnings(n: int = 240) -> str:
    """Short moves far down the cube (parallelogram angle beyond its limit on every one:
    more CN003 runs than the per-program cap lists) at a feed the actuators cannot run."""
    out = ["G21 G90 G17 G94 G64", "G0 X0 Y-70 Z-70", "G1 X1 F30000"]
    for i in range(n):
        out.append(f"G1 X{1 + (i + 1) * 0.3:.3f} Y{-70 + 0.4 * (i % 2):.3f}")
    out += ["G0 Z0", "M30"]
    return "\n".join(out) + "\n"


def _fast_feeds() -> str:
    """Long moves at F60000 towards the cube's corners: the actuators hold the feed down
    (AV004 runs of several moves) and rapids between them."""
    out = ["G21 G90 G17 G94 G64 P0.05", "G0 X0 Y0 Z0"]
    pts = [(60, 0, 0), (60, 60, 0), (60, 60, -60), (-60, 60, -60), (-60, -60, -60), (-60, -60, 60),
           (0, 0, 60), (40, -40, 20), (-80, 20, -20), (20, 70, 10)]
    for k, (x, y, z) in enumerate(pts):
        out.append(f"G1 X{x} Y{y} Z{z} F60000")
        out.append(f"G1 X{x * 0.9:.2f} Y{y * 0.9:.2f} Z{z * 0.9:.2f}")
        if k % 4 == 3:
            out.append("G0 X0 Y0 Z0")
    out.append("M30")
    return "\n".join(out) + "\n"
