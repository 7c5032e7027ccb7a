"""Pictures of the workspace: psi and kappa maps on slices of the kinematic frame K.

:func:`slice_maps` is the numeric part (no I/O): the fields of
:func:`.workspace.field_at` on planes ``z_K = const``.  :func:`workspace_png`
draws them with matplotlib (the ``plot`` extra): one column per slice; rows
psi_min, psi_max and kappa, each with the psi-bound / kappa-limit contour, the
reachable boundary, the prescribed cube's section and, optionally, the
program's path (its samples within half a slice gap of the plane drawn bold,
the rest of it faint).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from .workspace import field_at

__all__ = ["SliceMaps", "slice_maps", "workspace_png"]


@dataclass(frozen=True)
class SliceMaps:
    """Fields on ``s`` planes ``z_K = z[k]``, on an ``(nx, ny)`` grid of x, y in K (mm).

    Attributes
    ----------
    x : (nx,) float, mm; y : (ny,) float, mm; z : (s,) float, mm
    psi : (s, nx, ny, 3) float, ascending, NaN where unreachable
    kappa : (s, nx, ny) float, NaN where unreachable
    reach : (s, nx, ny) float, mm, > 0 inside the reachable workspace
    conditioned : (s, nx, ny) float, > 0 inside the conditioned workspace
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    reach: np.ndarray
    conditioned: np.ndarray


def slice_maps(machine, z=None, resolution: float = 2.0, psi_bounds=None, kappa_max=None) -> SliceMaps:
    """Sample the workspace fields on planes of constant z in K.

    Parameters
    ----------
    machine : Machine
    z : sequence of float, mm in K, default the prescribed cube's lower face,
        centre and upper face
    resolution : float, mm, grid step in x and y
    """
    box = machine.prescribed_box
    if z is None:
        z = (box[0, 2], 0.5 * (box[0, 2] + box[1, 2]), box[1, 2])
    z = np.asarray(z, dtype=np.float64).reshape(-1)
    L = machine.L
    lo = np.maximum(machine.stroke[0] - L, -L)[:2] - resolution
    hi = np.minimum(machine.stroke[1], L)[:2] + resolution
    x = np.arange(lo[0], hi[0] + resolution / 2, resolution)
    y = np.arange(lo[1], hi[1] + resolution / 2, resolution)
    X, Y, Zs = np.meshgrid(x, y, z, indexing="ij")
    pts = np.stack((X, Y, Zs), axis=-1).transpose(2, 0, 1, 3).reshape(-1, 3)
    reach, cond, psi, kappa = field_at(pts, machine, psi_bounds, kappa_max)
    shape = (len(z), len(x), len(y))
    return SliceMaps(x, y, z, psi.reshape(*shape, 3), kappa.reshape(shape), reach.reshape(shape),
                     cond.reshape(shape))


def workspace_png(machine, maps: SliceMaps, path_k=None, psi_bounds=None, kappa_max=None, *,
                  dpi: int = 100, title: str | None = None) -> bytes:
    """Draw the slice maps (and the path, (n, 3) mm in K) as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    lo_psi, hi_psi = psi_bounds or (machine.limits.psi_min, machine.limits.psi_max)
    kmax = machine.limits.kappa_max if kappa_max is None else kappa_max
    box = machine.prescribed_box
    s = len(maps.z)
    fig = Figure(figsize=(4.2 * s, 11.0), dpi=dpi, layout="constrained")
    axes = fig.subplots(3, s, squeeze=False, sharex=True, sharey=True)
    rows = [
        ("psi_min", maps.psi[..., 0], (0.0, 1.0), "viridis", lo_psi),
        ("psi_max", maps.psi[..., 2], (1.0, max(3.0, hi_psi * 1.5)), "magma_r", hi_psi),
        ("kappa", maps.kappa, (1.0, max(6.0, kmax * 1.5)), "cividis_r", kmax),
    ]
    gap = np.min(np.diff(np.sort(maps.z))) / 2 if s > 1 else 10.0
    path = None if path_k is None else np.asarray(path_k, dtype=np.float64).reshape(-1, 3)
    for r, (name, values, (vmin, vmax), cmap, limit) in enumerate(rows):
        values = np.where(maps.reach > 0, values, np.nan)  # blank where not reachable
        for k in range(s):
            ax = axes[r, k]
            im = ax.pcolormesh(maps.x, maps.y, values[k].T, shading="nearest", cmap=cmap,
                               vmin=vmin, vmax=vmax)
            if np.nanmin(values[k]) < limit < np.nanmax(values[k]):
                ax.contour(maps.x, maps.y, np.nan_to_num(values[k].T, nan=vmax), levels=[limit],
                           colors="white", linewidths=1.2)
            if (maps.reach[k] > 0).any() and (maps.reach[k] < 0).any():
                ax.contour(maps.x, maps.y, maps.reach[k].T, levels=[0.0], colors="black", linewidths=1.0)
            if box[0, 2] <= maps.z[k] <= box[1, 2]:
                ax.add_patch(_rect(box, fill=False, ls="--", lw=1.4, ec="red"))
            if path is not None and len(path):
                near = np.abs(path[:, 2] - maps.z[k]) <= gap
                ax.plot(path[:, 0], path[:, 1], color="0.85", lw=0.6)
                if near.any():
                    ax.plot(np.where(near, path[:, 0], np.nan), np.where(near, path[:, 1], np.nan),
                            color="tab:orange", lw=1.4)
            ax.set_aspect("equal")
            if r == 0:
                ax.set_title(f"z_K = {maps.z[k]:.1f} mm")
            if k == 0:
                ax.set_ylabel(f"{name}\ny_K, mm")
            if r == 2:
                ax.set_xlabel("x_K, mm")
        fig.colorbar(im, ax=axes[r, :].tolist(), shrink=0.8, label=f"{name} (contour {limit:g})")
    fig.suptitle(title or f"{machine.name}: transmission factors on slices of K "
                          f"(black: reach boundary, red dashed: prescribed cube)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _rect(box, **kw):
    from matplotlib.patches import Rectangle

    return Rectangle((box[0, 0], box[0, 1]), box[1, 0] - box[0, 0], box[1, 1] - box[0, 1], **kw)
