"""Distance queries against triangles and the signed distance grid, against closed forms."""

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("scipy")

from orthopost.geometry import _triangles as tri
from orthopost.geometry.sdf import DistanceGrid

from .oracles import box_sdf


def test_point_triangle_distance_closed_forms():
    a, b, c = np.array([0.0, 0, 0]), np.array([10.0, 0, 0]), np.array([0.0, 10, 0])
    pts = np.array([[2.0, 2, 5],    # above the face: its height
                    [-3.0, -4, 0],  # beyond vertex a: |p - a|
                    [5.0, -2, 1],   # beside edge ab: distance to the line
                    [6.0, 6, 0]])   # beyond the hypotenuse, in plane
    want = [5.0, 5.0, np.hypot(2, 1), (6 + 6 - 10) / np.sqrt(2)]
    got = tri.point_triangle_distance(pts, *(np.tile(v, (4, 1)) for v in (a, b, c)))
    assert got == pytest.approx(want, abs=1e-12)


def test_point_triangle_distance_against_dense_sampling():
    rng = np.random.default_rng(1)
    t = rng.normal(size=(50, 3, 3)) * 10
    p = rng.normal(size=(50, 3)) * 15
    got = tri.point_triangle_distance(p, t[:, 0], t[:, 1], t[:, 2])
    k = 200  # barycentric grid on every triangle: the sampled minimum bounds the exact one from above
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    u, v = i[keep] / k, j[keep] / k
    pts = t[:, None, 0] * (1 - u - v)[None, :, None] + t[:, None, 1] * u[None, :, None] + t[:, None, 2] * v[None, :, None]
    sampled = np.linalg.norm(pts - p[:, None, :], axis=2).min(axis=1)
    edge = np.linalg.norm(t - np.roll(t, 1, axis=1), axis=2).max(axis=1)
    assert np.all(got <= sampled + 1e-9)
    assert np.all(sampled - got <= edge / k)


def test_inside_on_grid_with_faces_on_grid_lines():
    # the box's faces, edges and vertices lie exactly on nodes and columns: the degenerate case
    box = trimesh.creation.box(bounds=[[-10, -6, -4], [10, 6, 4]])
    origin, h, shape = np.array([-14.0, -10, -8]), 2.0, (15, 11, 9)
    inside = tri.inside_on_grid(box.triangles, origin, h, shape)
    g = np.stack(np.meshgrid(*[origin[a] + h * np.arange(shape[a]) for a in range(3)], indexing="ij"), -1)
    sd = box_sdf(g, (-10, -6, -4), (10, 6, 4))
    assert np.array_equal(inside[sd < -1e-9], np.ones((sd < -1e-9).sum(), bool))
    assert not inside[sd > 1e-9].any()


def test_box_distance_grid_matches_closed_form():
    lo, hi = np.array([-40.0, -30, -20]), np.array([40.0, 30, 20])
    box = trimesh.creation.box(bounds=[lo, hi])
    h = 2.0
    grid = DistanceGrid.from_triangles(box.triangles, h, pad=10.0)
    rng = np.random.default_rng(2)
    p = rng.uniform(lo - 30, hi + 30, size=(20000, 3))
    want = box_sdf(p, lo, hi)
    got = grid(p)
    inside_grid = np.all((p >= grid.origin) & (p <= grid.upper), axis=1)
    near = inside_grid & (np.abs(want) < h)
    # exact on the faces, within a quarter spacing or so where edges and corners bend the field
    assert np.abs(got - want)[near].max() < 0.3 * h
    assert np.sign(got[near & (np.abs(want) > 0.3 * h)]).tolist() == np.sign(want[near & (np.abs(want) > 0.3 * h)]).tolist()
    # beyond the grid the value is a lower bound of the distance
    assert np.all(got[~inside_grid] <= want[~inside_grid] + 1e-9)
    assert grid.pad >= 10.0
    flat = inside_grid & (np.sum(np.abs(p) > hi - 3 * h, axis=1) <= 1) & (np.abs(want) < h)
    assert np.abs(got - want)[flat].max() < 1e-9


def test_sphere_distance_grid_is_close_to_the_radius_formula():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    grid = DistanceGrid.from_triangles(mesh.triangles, 1.5, pad=6.0)
    rng = np.random.default_rng(3)
    p = rng.uniform(-24, 24, size=(5000, 3))
    r = np.linalg.norm(p, axis=1)
    near = np.abs(r - 20) < 1.5
    # the icosphere's flat facets sit up to 20 (1 - cos(edge angle / 2)) inside the sphere: ~0.15 mm
    assert np.abs(grid(p[near]) - (r[near] - 20)).max() < 0.5
