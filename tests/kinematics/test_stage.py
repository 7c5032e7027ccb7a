"""evaluate(): a densified toolpath through the stage, against the building blocks."""

import math

import numpy as np
import pytest

from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
from orthopost.kinematics import (bar_loads, evaluate, evaluate_points, inverse, leg_directions,
                                  parallel_measure, parallelogram_angles, path_derivatives,
                                  serial_measure, transmission_factors)
from orthopost.machine import default_machine, load_machine

from ._oracles import ik

SRC = Source("t.ngc", "0" * 64, 10)
DEFAULT = default_machine()
#: machine X along K's +y, machine Y along K's -x: tangents must be rotated too
ROTATED, _diags = load_machine(text="[frame]\nrotation = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], "
                               "[0.0, 0.0, 1.0]]\norigin = [-10.0, -20.0, -30.0]\n")


def toolpath():
    """Lines and arcs in several planes (machine coordinates), one line leaving the IK domain."""
    recs = [
        {"kind": SegmentKind.RAPID, "start": (0, 0, 0), "end": (40, -30, 20), "line": 1},
        {"kind": SegmentKind.LINE, "start": (40, -30, 20), "end": (-60, 50, -40), "line": 2,
         "feed": 1200.0},
        # XY arc, a full 3/4 turn of radius 30 about (-60, 20, -40)
        {"kind": SegmentKind.ARC, "start": (-60, 50, -40), "end": (-90, 20, -40),
         "center": (-60, 20, -40), "normal": (0, 0, 1), "sweep": 1.5 * math.pi, "line": 3,
         "feed": 800.0},
        # helical arc about the machine X axis (YZ plane), 25 mm of climb
        {"kind": SegmentKind.ARC, "start": (-90, 20, -40), "end": (-65, 20, -40),
         "center": (-90, 0, -40), "normal": (1, 0, 0), "sweep": 2 * math.pi, "line": 4,
         "feed": 800.0},
        {"kind": SegmentKind.DWELL, "start": (-65, 20, -40), "end": (-65, 20, -40), "line": 5,
         "dwell": 1.0},
        # out of reach: y² + z² > L² in K for leg x
        {"kind": SegmentKind.LINE, "start": (-65, 20, -40), "end": (-65, 300, 200), "line": 6,
         "feed": 1000.0},
    ]
    return toolpath_from_records(recs, SRC)


@pytest.fixture(scope="module")
def samples():
    return densify(toolpath(), max_step=0.5)


@pytest.mark.parametrize("machine", [DEFAULT, ROTATED], ids=["default", "rotated"])
def test_evaluate_matches_the_building_blocks(samples, machine):
    j = evaluate(samples, machine)
    n = len(samples)
    assert len(j) == n
    rot, org = machine.rotation, machine.origin
    p_k = samples.p @ rot + org
    np.testing.assert_allclose(j.p_k, p_k, rtol=0, atol=1e-12)
    rho, rad = inverse(p_k, machine.L)
    np.testing.assert_array_equal(j.radicand, rad)
    reach = np.all(rad >= 0, axis=1)
    np.testing.assert_array_equal(j.reachable, reach)
    assert 0 < reach.sum() < n  # the test path has both kinds

    r = reach
    N = leg_directions(p_k[r], rho[r], machine.L)
    psi, kappa = transmission_factors(N)
    alpha = parallelogram_angles(N, machine.revolute_axes)
    d1, d2 = path_derivatives(N, samples.tangent[r] @ rot, samples.curvature[r] @ rot,
                              machine.L)
    force, stress, margin = bar_loads(N, alpha, machine)
    expected = {"rho": rho[r], "ne": serial_measure(N), "det": parallel_measure(N),
                "psi": psi, "kappa": kappa, "alpha": alpha, "drho_ds": d1, "d2rho_ds2": d2,
                "bar_force": force, "stress": stress, "buckling_margin": margin}
    for name, want in expected.items():
        got = getattr(j, name)
        assert got.shape == ((n, 3) if want.ndim == 2 else (n,)), name
        np.testing.assert_allclose(got[r], want, rtol=1e-13, atol=1e-13, err_msg=name)
        assert np.all(np.isnan(got[~r])), name


@pytest.mark.parametrize("machine", [DEFAULT, ROTATED], ids=["default", "rotated"])
def test_joint_path_derivatives_match_differences_along_the_samples(samples, machine):
    # independent of the stage's frame handling: IK oracle on the mapped points
    j = evaluate(samples, machine)
    rho = ik(samples.p @ machine.rotation + machine.origin)
    seg = samples.segment
    k = np.arange(1, len(samples) - 1)
    # interior samples of one segment, reachable with their neighbours
    k = k[(seg[k - 1] == seg[k]) & (seg[k + 1] == seg[k])
          & j.reachable[k - 1] & j.reachable[k] & j.reachable[k + 1]]
    # away from the serial singularity, where the 4th derivative of rho (the
    # differences' error) explodes
    k = k[np.all(j.ne[k] > 0.5, axis=1)]
    assert len(k) > 1000
    ds = samples.s[k + 1] - samples.s[k - 1]
    fd = (rho[k + 1] - rho[k - 1]) / ds[:, None]
    # central differences over 2 x 0.5 mm: error ~ h² rho''' / 6 ~ 1e-5
    np.testing.assert_allclose(j.drho_ds[k], fd, rtol=0, atol=1e-4)
    h = 0.5 * ds
    fd2 = (rho[k + 1] - 2 * rho[k] + rho[k - 1]) / (h**2)[:, None]
    np.testing.assert_allclose(j.d2rho_ds2[k], fd2, rtol=0, atol=1e-4)


def test_chunking_does_not_change_the_result(samples):
    a = evaluate(samples, DEFAULT)
    b = evaluate(samples, DEFAULT, chunk=7)
    for name in ("p_k", "radicand", "rho", "psi", "kappa", "det", "d2rho_ds2", "stress"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_evaluate_points_at_the_isotropic_point():
    j = evaluate_points(np.zeros((1, 3)), DEFAULT)
    assert j.reachable.tolist() == [True]
    np.testing.assert_array_equal(j.rho, [[310.0] * 3])
    np.testing.assert_array_equal(j.psi, [[1.0] * 3])
    np.testing.assert_array_equal(j.drho_ds, [[0.0] * 3])
    np.testing.assert_array_equal(j.d2rho_ds2, [[0.0] * 3])
    # couple C/d = 100 N plus half the 200 N tool force
    np.testing.assert_allclose(j.bar_force, [[200.0] * 3])


def test_evaluate_validates_shapes():
    with pytest.raises(ValueError, match=r"tangent must be \(2, 3\)"):
        evaluate_points(np.zeros((2, 3)), DEFAULT, tangent=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="chunk"):
        evaluate_points(np.zeros((2, 3)), DEFAULT, chunk=0)


def test_empty_and_nan_inputs():
    j = evaluate_points(np.zeros((0, 3)), DEFAULT)
    assert len(j) == 0 and j.psi.shape == (0, 3) and j.kappa.shape == (0,)
    # a NaN position is not reachable (the radicand comparison is False)
    j = evaluate_points(np.array([[np.nan, 0.0, 0.0]]), DEFAULT)
    assert j.reachable.tolist() == [False] and np.all(np.isnan(j.rho))


def test_outputs_are_read_only(samples):
    j = evaluate(samples, DEFAULT)
    with pytest.raises(ValueError, match="read-only"):
        j.rho[0, 0] = 1.0
