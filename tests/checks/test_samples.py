"""`orthopost check` verdicts on the bundled samples, with numbers computed in the test.

The expected values come from closed forms written here (inverse kinematics of
one leg, numpy's SVD of a Jacobian assembled here), never from orthopost.
"""

import math

import numpy as np
import pytest

import orthopost
from orthopost.diagnostics import Severity
from tests.conftest import SAMPLES

L = 310.0
ORIGIN = -26.75  # machine zero in K, every axis (DESIGN.md section 2)


def ik_oracle(pk):
    """rho for one point in K, the three leg equations written out."""
    x, y, z = pk
    return np.array([x + math.sqrt(L * L - y * y - z * z),
                     y + math.sqrt(L * L - x * x - z * z),
                     z + math.sqrt(L * L - x * x - y * y)])


def psi_oracle(pk):
    """Singular values of J = inverse of J^-1 = diag(1/(n_i.e_i)) N, by numpy's SVD."""
    rho = ik_oracle(pk)
    n = (np.diag(rho) - np.asarray(pk)[None, :]) / L
    jinv = n / np.diag(n)[:, None]
    return np.sort(np.linalg.svd(np.linalg.inv(jinv), compute_uv=False))


def errors(result):
    return [d for d in result.diagnostics if d.severity >= Severity.ERROR]


@pytest.mark.parametrize("name", ["pocket.ngc", "arcs.ngc"])
def test_programs_inside_the_workspace_pass(name):
    r = orthopost.run(str(SAMPLES / name))
    assert errors(r) == []
    assert r.passed
    assert len(r.samples) > 100
    # everything stays well conditioned: within the design range, with margin
    assert np.nanmin(r.joints.psi) > 0.6 and np.nanmax(r.joints.psi) < 1.7


def test_stroke_sample_fails_reach_on_lines_7_and_8():
    r = orthopost.run(str(SAMPLES / "stroke.ngc"))
    errs = errors(r)
    assert {d.code for d in errs} == {"RC002"}
    assert [d.line for d in errs] == [7, 8]
    upper = 383.08
    # line 7 ends at machine X = 110, Y = Z = 0: the worst point
    worst = ik_oracle((110 + ORIGIN, ORIGIN, ORIGIN))[0]
    assert errs[0].value == pytest.approx(worst, abs=1e-6)
    assert errs[0].limit == pytest.approx(upper)
    assert errs[0].unit == "mm" and "actuator 1" in errs[0].message
    # the run starts where rho_1 crosses the stroke end: X = upper - sqrt(L^2 - 2*26.75^2) - ORIGIN
    x_cross = upper - math.sqrt(L * L - 2 * ORIGIN**2) - ORIGIN
    first = r.samples.p[errs[0].first_sample]
    before = r.samples.p[errs[0].first_sample - 1]
    assert before[0] <= x_cross < first[0]
    assert first[0] - x_cross <= 0.5 + 1e-9  # within one sampling step
    # the way back (line 8) starts just inside 110 and leaves the violation at the same X
    last = r.samples.p[errs[1].last_sample]
    after = r.samples.p[errs[1].last_sample + 1]
    assert after[0] <= x_cross < last[0]
    assert r.source.path.endswith("stroke.ngc")
    assert errs[0].file.endswith("stroke.ngc") and errs[0].column >= 1


def test_conditioning_sample_fails_psi_beyond_the_cube_corner():
    r = orthopost.run(str(SAMPLES / "conditioning.ngc"))
    errs = errors(r)
    assert {d.code for d in errs} == {"CN001"}
    assert [d.line for d in errs] == [6, 7]
    far = 105 + ORIGIN
    psi = psi_oracle((far, far, far))
    assert psi[2] > 2.0  # the oracle agrees this point is out of range
    assert errs[0].value == pytest.approx(psi[2], rel=1e-9)
    assert errs[0].limit == 2.0
    # psi_max reaches 2 at the cube's upper corner, K = L*sqrt(2)/6 on every axis
    corner = L * math.sqrt(2) / 6
    assert psi_oracle((corner, corner, corner))[2] == pytest.approx(2.0, abs=1e-9)
    first = r.samples.p[errs[0].first_sample][0] + ORIGIN
    before = r.samples.p[errs[0].first_sample - 1][0] + ORIGIN
    assert before <= corner + 1e-9 and first > corner - 1e-9
    # stroke is never left on this program
    assert not any(d.code == "RC002" for d in r.diagnostics)


def test_feed_that_overspeeds_an_actuator_is_reported_at_its_line():
    # along row 1 of J^-1 = n_1/(n_1.e_1), actuator 1 moves 1/(n_1.e_1) mm per tool mm
    pk = np.array([-115.0, -115.0, -115.0])
    rho = ik_oracle(pk)
    n = (np.diag(rho) - pk[None, :]) / L
    jinv = n / np.diag(n)[:, None]
    d = jinv[0] / np.linalg.norm(jinv[0])
    gain = np.linalg.norm(jinv[0])
    assert gain == pytest.approx(L / math.sqrt(L * L - 2 * 115.0**2))
    feed = 72000.0  # mm/min = 1200 mm/s of tool speed: actuator 1 needs gain * 1200 > 1200 mm/s
    a = pk - ORIGIN - 2 * d
    b = pk - ORIGIN + 2 * d
    text = (f"G21 G90 G94\nG0 X{a[0]:.4f} Y{a[1]:.4f} Z{a[2]:.4f}\n"
            f"G1 X{b[0]:.4f} Y{b[1]:.4f} Z{b[2]:.4f} F{feed:.0f}\nM2\n")
    # the constant-feed law holds the programmed feed: the overspeed is an error at its line
    r = orthopost.run("fast.ngc", options=orthopost.Options(feed_mode="constant"), text=text)
    av = [x for x in r.diagnostics if x.code == "AV001"]
    assert [x.line for x in av] == [3]
    assert av[0].value == pytest.approx(gain * feed / 60, rel=0.01)
    assert av[0].limit == 1200.0 and "actuator 1" in av[0].message
    # the rapid to the start is capped by the actuator limit, never reported
    assert all(x.line != 2 for x in av)


def test_unreachable_point_is_an_ik_domain_error():
    # machine Y = Z = 250: leg 1 would have to reach sqrt(2)*(250-26.75) = 315.7 mm > L
    r = orthopost.run("far.ngc", text="G21 G90\nG0 X0 Y0 Z0\nG1 Y250 Z250 F1000\nM2\n")
    rc1 = [d for d in r.diagnostics if d.code == "RC001"]
    assert rc1 and rc1[0].line == 3
    assert rc1[0].value == pytest.approx(math.hypot(250 + ORIGIN, 250 + ORIGIN), rel=1e-9)
    assert rc1[0].limit == L
