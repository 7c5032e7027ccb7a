"""Vectorized queries against a triangle soup: exact distances and inside tests on grids.

Triangles are ``(m, 3, 3)`` float64 arrays (triangle, corner, xyz), mm.  Pairs of
(query, triangle) are found by spatial hashing into cubic bins, then every pair
is evaluated at once in numpy; no per-point Python loop.
"""

from __future__ import annotations

import numpy as np

__all__ = ["point_triangle_distance", "nearest_distance", "inside_on_grid", "surface_points"]

#: Largest number of (point, triangle) pairs evaluated at once (memory: ~30 floats a pair).
_MAX_PAIRS = 2_000_000


def _seg_dist2(p, a, b):
    ab = b - a
    t = np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    d = p - a - t[:, None] * ab
    return np.einsum("ij,ij->i", d, d)


def point_triangle_distance(p, a, b, c) -> np.ndarray:
    """Distance from points to triangles, pairwise: all (k, 3) mm -> (k,) mm.

    The closest point of a triangle is either the projection onto its plane
    (when that falls inside) or a point of one of its three edges.
    """
    e0, e1, w = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    d20 = np.einsum("ij,ij->i", w, e0)
    d21 = np.einsum("ij,ij->i", w, e1)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-12 * np.maximum(d00 * d11, 1e-300)  # not degenerate (needle or point)
    safe = np.where(ok, den, 1.0)
    v = (d11 * d20 - d01 * d21) / safe
    u = (d00 * d21 - d01 * d20) / safe
    face = ok & (v >= 0) & (u >= 0) & (v + u <= 1)
    n = np.cross(e0, e1)
    plane2 = np.einsum("ij,ij->i", w, n) ** 2 / np.maximum(np.einsum("ij,ij->i", n, n), 1e-300)
    edge2 = np.minimum(np.minimum(_seg_dist2(p, a, b), _seg_dist2(p, b, c)), _seg_dist2(p, c, a))
    return np.sqrt(np.where(face, plane2, edge2))


def _boxes_to_bins(lo, hi, size, origin, dims):
    """Expand boxes (k, 3) into (box index, bin key) pairs for every bin each overlaps."""
    blo = np.clip(np.floor((lo - origin) / size).astype(np.int64), 0, dims - 1)
    bhi = np.clip(np.floor((hi - origin) / size).astype(np.int64), 0, dims - 1)
    ext = bhi - blo + 1
    count = ext.prod(axis=1)
    box = np.repeat(np.arange(len(lo)), count)
    first = np.cumsum(count) - count
    local = np.arange(int(count.sum())) - np.repeat(first, count)
    ex = ext[box]
    ix = blo[box, 0] + local % ex[:, 0]
    iy = blo[box, 1] + (local // ex[:, 0]) % ex[:, 1]
    iz = blo[box, 2] + local // (ex[:, 0] * ex[:, 1])
    return box, ix + dims[0] * (iy + dims[1] * iz)


def nearest_distance(points, triangles, radius: float) -> np.ndarray:
    """Distance from every point to the nearest triangle, where that is within ``radius``.

    Parameters
    ----------
    points : (n, 3) float, mm
    triangles : (m, 3, 3) float, mm
    radius : float, mm, search radius

    Returns
    -------
    (n,) float, mm; ``inf`` where no triangle lies within ``radius``
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    out = np.full(len(points), np.inf)
    if not len(points) or not len(tri):
        return out
    # bins of half the radius: a point looks only in its own bin, where every
    # triangle within ``radius`` of any point of the bin is registered
    size = max(0.5 * float(radius), 1e-9)
    origin = np.minimum(points.min(axis=0), tri.reshape(-1, 3).min(axis=0)) - size
    top = np.maximum(points.max(axis=0), tri.reshape(-1, 3).max(axis=0)) + size
    dims = np.maximum(np.ceil((top - origin) / size).astype(np.int64), 1)
    t_box, t_key = _boxes_to_bins(tri.min(axis=1) - radius, tri.max(axis=1) + radius, size, origin, dims)
    order = np.argsort(t_key, kind="stable")
    t_key, t_box = t_key[order], t_box[order]
    pb = np.clip(np.floor((points - origin) / size).astype(np.int64), 0, dims - 1)
    p_key = pb[:, 0] + dims[0] * (pb[:, 1] + dims[1] * pb[:, 2])
    start = np.searchsorted(t_key, p_key, side="left")
    count = np.searchsorted(t_key, p_key, side="right") - start
    csum = np.cumsum(count)
    cuts = np.searchsorted(csum, np.arange(_MAX_PAIRS, csum[-1], _MAX_PAIRS), side="right")
    edges = np.unique(np.concatenate(([0], cuts, [len(points)])))
    for lo, hi in zip(edges[:-1], edges[1:]):
        c = count[lo:hi]
        pt = np.repeat(np.arange(lo, hi), c)
        first = np.cumsum(c) - c
        local = np.arange(int(c.sum())) - np.repeat(first, c)
        tr = t_box[np.repeat(start[lo:hi], c) + local]
        if len(pt):
            d = point_triangle_distance(points[pt], tri[tr, 0], tri[tr, 1], tri[tr, 2])
            np.minimum.at(out, pt, d)
    out[out > radius] = np.inf
    return out


def inside_on_grid(triangles, origin, spacing: float, shape) -> np.ndarray:
    """Inside test of a closed surface at every node of a grid, by ray parity along +z.

    One ray per (x, y) column of nodes, cast from below; a node is inside when
    an odd number of triangles cross its column below it.  The columns are
    shifted by a tiny irrational fraction of the spacing so that no ray passes
    exactly through an edge or a vertex (a node that close to the surface is
    at distance ~0, where the sign does not matter).

    Returns (nx, ny, nz) bool.
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    origin = np.asarray(origin, dtype=np.float64)
    nx, ny, nz = (int(n) for n in shape)
    h = float(spacing)
    shift = h * np.array([3.1415926535e-7, 2.7182818284e-7])
    ox, oy = origin[0] + shift[0], origin[1] + shift[1]
    xy = tri[:, :, :2]
    lo = np.ceil((xy.min(axis=1) - (ox, oy)) / h).astype(np.int64)
    hi = np.floor((xy.max(axis=1) - (ox, oy)) / h).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, (nx - 1, ny - 1))
    ext = np.maximum(hi - lo + 1, 0)
    count = ext[:, 0] * ext[:, 1]
    t = np.repeat(np.arange(len(tri)), count)
    first = np.cumsum(count) - count
    local = np.arange(int(count.sum())) - np.repeat(first, count)
    ci = lo[t, 0] + local % np.maximum(ext[t, 0], 1)
    cj = lo[t, 1] + local // np.maximum(ext[t, 0], 1)
    px, py = ox + h * ci, oy + h * cj
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    # 2D barycentric coordinates of the column in the triangle's xy projection
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    safe = np.where(det != 0, det, 1.0)
    l1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / safe
    l2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / safe
    hit = (det != 0) & (l1 > 0) & (l2 > 0) & (l1 + l2 < 1)
    z = (a[:, 2] + l1 * (b[:, 2] - a[:, 2]) + l2 * (c[:, 2] - a[:, 2]))[hit]
    col = (ci * ny + cj)[hit]
    zmin = min(origin[2], z.min() if len(z) else origin[2]) - 1.0
    span = max(origin[2] + h * nz, z.max() if len(z) else 0.0) - zmin + 1.0
    keys = np.sort(col * span + (z - zmin))
    zs = origin[2] + h * np.arange(nz)
    cols = np.arange(nx * ny)
    node_keys = cols[:, None] * span + (zs[None, :] - zmin)
    below = np.searchsorted(keys, node_keys.ravel()) - np.repeat(np.searchsorted(keys, cols * span), nz)
    return (below % 2 == 1).reshape(nx, ny, nz)


def surface_points(triangles, step: float) -> np.ndarray:
    """Points on every triangle no farther than ``step`` apart: (m, 3) float64, mm.

    A barycentric grid of ``k`` divisions along each triangle's longest edge;
    triangles are grouped by ``k`` so the work stays vectorized.
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    edge = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    ks = np.maximum(1, np.ceil(edge / step)).astype(np.int64)
    out = [tri.reshape(-1, 3)]
    for k in np.unique(ks):  # one iteration per distinct subdivision count
        t = tri[ks == k]
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = (i + j) <= k
        a = (i[keep] / k)[None, :, None]
        b = (j[keep] / k)[None, :, None]
        out.append((t[:, None, 0] * (1 - a - b) + t[:, None, 1] * a + t[:, None, 2] * b).reshape(-1, 3))
    return np.concatenate(out)
