"""``orthopost trace plot``: a one-page review figure of a trace (matplotlib, Agg).

Left column, against planned time: psi_1..3 with the psi bounds, kappa with
its limit, actuator velocity and acceleration utilisation with the 1.0 line.
Samples beyond a limit are marked with red crosses; error diagnostics are red
vertical lines, warnings orange.  Right: the path in the kinematic frame K
(mm), coloured by kappa, inside the prescribed cube.
"""

from __future__ import annotations

import json

import numpy as np

from ._trace_read import columns
from .atomic import atomic_open

__all__ = ["draw"]


def _limits(info) -> dict:
    lim = info.metadata.get("limits", {})
    out = {}
    for k, v in lim.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            pass
    return out


def _mark(ax, t, v, bad):
    if bad.any():
        ax.plot(t[bad], v[bad], "x", color="red", ms=4, zorder=5, label="beyond limit")


def _diag_lines(axes, logs):
    if logs is None:
        return
    times, rows = logs
    for t, r in zip(times, rows):
        colour = {4: "red", 5: "red", 3: "orange"}.get(r.get("level"))
        if colour:
            for ax in axes:
                ax.axvline(t / 1e9, color=colour, lw=0.6, alpha=0.5, zorder=1)


def draw(path, info, data: dict, *, dpi: int = 100, inputs=()) -> None:
    """Render the figure for ``data`` (topic -> (log times ns, decoded messages)) to PNG ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lim = _limits(info)
    fig = plt.figure(figsize=(14, 10), dpi=dpi)
    gs = fig.add_gridspec(4, 2, width_ratios=(1.6, 1.0), hspace=0.35, wspace=0.15)
    ax_psi, ax_kappa, ax_v, ax_a = (fig.add_subplot(gs[k, 0]) for k in range(4))
    for ax in (ax_psi, ax_kappa, ax_v):
        ax.sharex(ax_a)
    meta = info.metadata.get("orthopost", {})
    fig.suptitle(f"{meta.get('program', info.path)}  —  machine {meta.get('machine_name', '?')}, "
                 f"cycle {float(meta.get('cycle_time_s', 'nan')):.3f} s")

    if "/conditioning" in data:
        _, rows = data["/conditioning"]
        c = columns(rows, ("t", "psi_1", "psi_2", "psi_3", "kappa"))
        t = c["t"]
        for k in (1, 2, 3):
            ax_psi.plot(t, c[f"psi_{k}"], lw=1, label=f"psi_{k}")
        lo, hi = lim.get("psi_min"), lim.get("psi_max")
        for b in (lo, hi):
            if b is not None:
                ax_psi.axhline(b, color="k", ls="--", lw=0.8)
        psi = np.stack([c[f"psi_{k}"] for k in (1, 2, 3)])
        with np.errstate(invalid="ignore"):
            bad = np.zeros(psi.shape, bool)
            if lo is not None:
                bad |= psi < lo
            if hi is not None:
                bad |= psi > hi
        for k in range(3):
            _mark(ax_psi, t, psi[k], bad[k])
        ax_kappa.plot(t, c["kappa"], lw=1, color="tab:purple", label="kappa")
        km = lim.get("kappa_max")
        if km is not None:
            ax_kappa.axhline(km, color="k", ls="--", lw=0.8)
            with np.errstate(invalid="ignore"):
                _mark(ax_kappa, t, c["kappa"], c["kappa"] > km)
    ax_psi.set_ylabel("psi")
    ax_kappa.set_ylabel("kappa")

    if "/joints" in data:
        _, rows = data["/joints"]
        names = ["t"] + [f"{q}_{k}" for q in ("v_util", "a_util") for k in (1, 2, 3)]
        c = columns(rows, names)
        for ax, q in ((ax_v, "v_util"), (ax_a, "a_util")):
            for k in (1, 2, 3):
                v = c[f"{q}_{k}"]
                ax.plot(c["t"], v, lw=1, label=f"actuator {k}")
                with np.errstate(invalid="ignore"):
                    _mark(ax, c["t"], v, v > 1.0)
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax_v.set_ylabel("velocity / limit")
    ax_a.set_ylabel("acceleration / limit")
    ax_a.set_xlabel("planned time (s)")
    for ax in (ax_psi, ax_kappa, ax_v, ax_a):
        ax.grid(True, lw=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            uniq = dict(zip(labels, handles))
            ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="upper right", ncol=4)
    _diag_lines((ax_psi, ax_kappa, ax_v, ax_a), data.get("/diagnostics"))

    ax3 = fig.add_subplot(gs[:, 1], projection="3d")
    if "/path" in data:
        _, rows = data["/path"]
        c = columns(rows, ("x", "y", "z"))
        p = np.stack([c["x"], c["y"], c["z"]], axis=1)
        R = np.asarray(lim.get("frame_rotation", np.eye(3).tolist()), dtype=float)
        o = np.asarray(lim.get("frame_origin_mm", [0, 0, 0]), dtype=float)
        pk = p @ R + o
        kappa = None
        if "/conditioning" in data:
            kappa = columns(data["/conditioning"][1], ("kappa",))["kappa"]
            if len(kappa) != len(pk):
                kappa = None
        ax3.plot(pk[:, 0], pk[:, 1], pk[:, 2], lw=0.5, color="0.6")
        ax3.scatter(pk[:, 0], pk[:, 1], pk[:, 2], s=2, c=kappa if kappa is not None else "tab:blue",
                    cmap="RdYlGn_r", vmin=1.0, vmax=lim.get("kappa_max", 4.0))
    lo, hi = lim.get("prescribed_min_k_mm"), lim.get("prescribed_max_k_mm")
    if lo is not None and hi is not None:
        for a in range(8):
            for b in range(a + 1, 8):
                if bin(a ^ b).count("1") == 1:
                    ca = [hi[i] if a >> i & 1 else lo[i] for i in range(3)]
                    cb = [hi[i] if b >> i & 1 else lo[i] for i in range(3)]
                    ax3.plot(*zip(ca, cb), color="tab:blue", lw=0.8, alpha=0.6)
    ax3.set_xlabel("x_K (mm)")
    ax3.set_ylabel("y_K (mm)")
    ax3.set_zlabel("z_K (mm)")
    ax3.set_title("path in the prescribed workspace (colour: kappa)")

    with atomic_open(path, inputs=inputs) as f:
        fig.savefig(f, format="png", dpi=dpi)
    plt.close(fig)
