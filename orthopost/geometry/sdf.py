"""Signed distance sampled on a regular grid: :class:`DistanceGrid`.

The fixture queries of this package (how far a bar is from a fixture, how
deep it enters it) reduce to the signed distance ``d(x)`` to a closed
surface, **positive outside, negative inside**, in mm.  It is 1-Lipschitz (``|d(x) - d(y)| <= |x - y|``), which is
what makes the sampled bodies of :mod:`.interference` safe: a body whose
sample points are all farther than their coverage radius is clear.

Array form: node ``(i, j, k)`` of a grid sits at ``origin + spacing * (i, j, k)``;
``values`` is ``(nx, ny, nz)`` float64, mm.  Queries interpolate trilinearly.

Accuracy.  The grid starts from a Euclidean distance transform of an inside /
outside mask (error up to about two spacings near edges), then every node
within a band (default :data:`BAND` spacings) of the surface gets its exact
distance to the triangles (:mod:`._triangles`).  Within the band the
interpolated distance is then exact on flat faces and within about a quarter
spacing where edges and creases bend the field.

Outside the grid the distance is not sampled: a grid built with padding
``pad`` around a mesh's bounding box guarantees that a point outside it is at
least ``pad + (its distance to the grid box)`` from the mesh, and that lower
bound is what a query returns there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _triangles as _tri

__all__ = ["DistanceGrid", "BAND", "grid_nodes"]

#: Nodes closer than this many spacings to the surface (by the distance
#: transform) get their exact distance: 2 spacings, so every trilinear cell a
#: query near the surface uses has exact corners (a cell diagonal is 1.73).
BAND = 3.0

def grid_nodes(origin, spacing: float, shape) -> np.ndarray:
    """All node positions, ``(nx * ny * nz, 3)`` float64, mm, in C order of ``shape``."""
    axes = [origin[a] + spacing * np.arange(shape[a]) for a in range(3)]
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([c.ravel() for c in g], axis=1)


@dataclass(frozen=True)
class DistanceGrid:
    """Signed distance to a closed surface at the nodes of a regular grid.

    Attributes
    ----------
    origin : (3,) float64, mm, position of node (0, 0, 0)
    spacing : float, mm
    values : (nx, ny, nz) float64, mm, signed distance (+ outside, - inside)
    pad : float, mm, the surface is at least this far inside the grid box
        (the lower bound used for points outside the grid)
    """

    origin: np.ndarray
    spacing: float
    values: np.ndarray
    pad: float

    def __post_init__(self):
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            raise ValueError(f"values must be (nx, ny, nz) with every n >= 2, got {self.values.shape}")
        if np.shape(self.origin) != (3,):
            raise ValueError(f"origin must be (3,), got {np.shape(self.origin)}")
        for a in (self.origin, self.values):
            a.setflags(write=False)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.values.shape

    @property
    def upper(self) -> np.ndarray:
        """(3,) float64, mm, position of the last node."""
        return self.origin + self.spacing * (np.array(self.shape) - 1)

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_mask(cls, inside: np.ndarray, origin, spacing: float, triangles=None,
                  band: float | None = None) -> "DistanceGrid":
        """Signed distance from an inside mask exact at the nodes, refined near the surface.

        Parameters
        ----------
        inside : (nx, ny, nz) bool, node is inside the solid; the border nodes
            must be outside (pad the grid)
        origin : (3,) float, mm; spacing : float, mm
        triangles : (m, 3, 3) float, mm, optional
            The surface itself: nodes within :data:`BAND` spacings get their
            exact distance to it.  Without it the grid is the distance
            transform alone (error up to about one spacing).
        band : float, mm, optional
            Width of the exact band (default :data:`BAND` spacings).  Queries
            are exact within ``band`` minus a cell diagonal of the surface.
        """
        from scipy import ndimage

        inside = np.asarray(inside, dtype=bool)
        h = float(spacing)
        # nearest node of the other kind, minus half a cell: the surface lies between
        d_out = ndimage.distance_transform_edt(~inside) * h
        d_in = ndimage.distance_transform_edt(inside) * h
        values = np.where(inside, -(d_in - 0.5 * h), d_out - 0.5 * h)
        return cls._refined(values, inside, origin, h, triangles, band)

    @classmethod
    def _refined(cls, values, inside, origin, h, triangles, band) -> "DistanceGrid":
        """Exact distances in the band about the surface; ``inside`` signs them."""
        origin = np.asarray(origin, dtype=np.float64)
        if triangles is not None and len(triangles):
            # the transform overestimates by up to ~1.8 spacings next to edges and
            # corners: select wider, then keep the exact value of nodes within the band
            width = BAND * h if band is None else max(float(band), h)
            idx = np.nonzero(np.abs(values.ravel()) <= width + 2.0 * h)[0]
            pts = origin + h * np.stack(np.unravel_index(idx, inside.shape), axis=1)
            d = _tri.nearest_distance(pts, triangles, width)
            flat = values.ravel().copy()
            found = np.isfinite(d)
            flat[idx[found]] = np.where(inside.ravel()[idx[found]], -d[found], d[found])
            values = flat.reshape(inside.shape)
        # the distance transform may overestimate by up to a spacing: keep the bound safe
        border = float(np.min(values[_border(inside.shape)])) - h
        return cls(origin=origin, spacing=h, values=values, pad=max(border, 0.0))

    @classmethod
    def from_triangles(cls, triangles, spacing: float, pad: float,
                       band: float | None = None, signed: bool = True) -> "DistanceGrid":
        """Signed distance around a closed surface (``(m, 3, 3)`` mm), on a grid padded by ``pad`` mm.

        Inside / outside at the nodes by ray parity (:func:`._triangles.inside_on_grid`),
        so the surface must be closed (watertight) for the sign to be right.
        ``signed=False`` treats the triangles as a thin shell (every node
        outside: the unsigned distance), the safe reading of an open mesh.
        """
        tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        h = float(spacing)
        lo, hi = tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)
        k = int(np.ceil(pad / h)) + 2
        origin = lo - k * h
        shape = tuple(int(n) for n in np.ceil((hi - origin) / h).astype(np.int64) + k + 1)
        if signed:
            return cls.from_mask(_tri.inside_on_grid(tri, origin, h, shape), origin, h, tri, band)
        from scipy import ndimage

        # unsigned: distance transform to the nodes nearest the surface, then the exact band
        pts = _tri.surface_points(tri, 0.5 * h)
        ijk = np.clip(np.rint((pts - origin) / h).astype(np.int64), 0, np.array(shape) - 1)
        seed = np.zeros(shape, dtype=bool)
        seed[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
        values = ndimage.distance_transform_edt(~seed) * h
        return cls._refined(values, np.zeros(shape, dtype=bool), origin, h, tri, band)

    # -- queries -----------------------------------------------------------------------
    def __call__(self, points) -> np.ndarray:
        """Signed distance at ``points`` (..., 3) mm -> (...,) mm (+ outside).

        Outside the grid box: the lower bound ``pad + distance to the box``.
        """
        from scipy import ndimage

        p = np.asarray(points, dtype=np.float64)
        flat = p.reshape(-1, 3)
        lo, hi = self.origin, self.upper
        clamped = np.clip(flat, lo, hi)
        off = flat - clamped
        gap = np.sqrt(np.einsum("ij,ij->i", off, off))
        out = self.pad + gap
        inside = np.nonzero(gap == 0)[0]
        if len(inside):
            coords = ((flat[inside] - lo) / self.spacing).T
            out[inside] = ndimage.map_coordinates(self.values, coords, order=1, mode="nearest")
        return out.reshape(p.shape[:-1])


def _border(shape) -> tuple:
    m = np.zeros(shape, dtype=bool)
    m[0], m[-1], m[:, 0], m[:, -1], m[:, :, 0], m[:, :, -1] = (True,) * 6
    return np.nonzero(m)
