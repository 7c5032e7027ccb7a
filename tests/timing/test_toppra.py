"""(e) toppra as an oracle on smooth stretches.

toppra (Pham & Pham's TOPP-RA, an independent implementation) time-parametrizes
a cubic spline through our samples' joint positions under the same actuator
velocity and acceleration limits; the programmed feed is set above anything
the actuators allow, so the actuators are the only limit for both.  Our cycle
time must be within a few % of toppra's, and our plan must never violate a
limit (finite differences of the package-independent IK).
"""

from dataclasses import replace

import numpy as np
import pytest

from orthopost.machine import default_machine

from ._oracle import K, arc, fd_rates, ik, line, run, toolpath

import toppra  # test dependency (pyproject [test])
import toppra.algorithm as talgo
import toppra.constraint as tcons

toppra.setup_logging("WARNING")


def machine(vmax=500.0):
    m = default_machine()
    return replace(m, joints=replace(m.joints, velocity_max=(vmax,) * 3))


def toppra_time(s, rho, vmax, amax):
    path = toppra.SplineInterpolator(s, rho)
    vlim = np.array([[-v, v] for v in vmax])
    alim = np.array([[-a, a] for a in amax])
    inst = talgo.TOPPRA([tcons.JointVelocityConstraint(vlim),
                         tcons.JointAccelerationConstraint(
                             alim, discretization_scheme=tcons.DiscretizationType.Interpolation)],
                        path, gridpoints=s)
    traj = inst.compute_trajectory(0.0, 0.0)
    assert traj is not None, "toppra found no parametrization"
    return traj.duration


CASES = {
    # curvature-bound: 3 turns of r = 2 mm (centripetal term binds everywhere)
    "small circle": toolpath(arc(K(2, 0, 0), K(0, 0, 0), (0, 0, 1), 6 * np.pi, end=K(2, 0, 0),
                                 feed=60000.0)),
    # velocity- and curvature-bound: r = 30 mm around the isotropic point
    "circle r30": toolpath(arc(K(30, 0, 0), K(0, 0, 0), (0, 0, 1), 2 * np.pi, end=K(30, 0, 0),
                               feed=60000.0)),
    # a helix off centre, in another plane
    "helix": toolpath(arc(K(-40, 20, -30), K(-40, 0, -30), (1, 0, 0), 3 * np.pi,
                          end=np.array(K(-40, -20, -30)) + (25, 0, 0), feed=60000.0)),
    # velocity-bound, varying: towards the cube's near corner
    "diagonal": toolpath(line(K(20, 20, 20), K(-120, -120, -120), feed=60000.0)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_cycle_time_close_to_toppra_and_limits_respected(name):
    m = machine()
    samples, joints, p = run(CASES[name], "safe", m)
    rho = ik(samples.p)
    ours = p.cycle_time
    ref = toppra_time(samples.s, rho, m.velocity_max, m.acceleration_max)
    assert ours == pytest.approx(ref, rel=0.03), (ours, ref)
    v, a = fd_rates(p.t, samples.dwell, rho)
    assert np.abs(v).max() <= 500.0 * 1.005
    assert np.abs(a).max() <= m.acceleration_max[0] * 1.005
    assert not [d for d in p.diagnostics if d.code == "PT002"]
