"""(d) Near the workspace edge the actuator velocity limit binds, not F.

Along the cube's diagonal towards its near corner, |rho_i'| = |J⁻¹ t|_i grows
from 0.58 at the isotropic point to 1.15 at the corner (psi_min falls to 0.6):
with 600 mm/s actuators, F60000 (1000 mm/s) is out of reach on the whole diagonal.
The oracle is the package-independent IK, differentiated numerically.
"""

from dataclasses import replace

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.timing import Constraint

from ._oracle import K, drho_ds, fd_rates, ik, line, run, toolpath

VMAX = 600.0


def machine():
    m = default_machine()
    return replace(m, joints=replace(m.joints, velocity_max=(VMAX,) * 3))


def path():
    return toolpath(line(K(-125, -125, -125), K(20, 20, 20), feed=60000.0))


def test_transmission_is_poor_at_the_edge():
    """Precondition, by numpy's SVD of J = (J⁻¹)⁻¹ built from IK differences."""
    def psi(p):
        jinv = np.stack([drho_ds(np.array([p]), np.array([e]))[0] for e in np.eye(3)], axis=1)
        return np.linalg.svd(np.linalg.inv(jinv), compute_uv=False)
    assert psi(K(-125, -125, -125)).min() < 0.65
    assert psi(K(0, 0, 0)) == pytest.approx([1, 1, 1], abs=1e-6)


def test_actuator_velocity_binds_not_feed():
    m = machine()
    samples, joints, p = run(path(), "safe", m)
    t = samples.tangent
    cap = VMAX / np.abs(drho_ds(samples.p, t)).max(axis=1)
    s = samples.s
    steady = (s > 20.0) & (cap < 1000.0 * 0.999)
    assert steady.sum() > 50
    # where the actuator cap is below F, the tool runs exactly at it
    np.testing.assert_allclose(p.speed[steady], cap[steady], rtol=1e-5)
    assert (p.speed <= cap * (1 + 1e-6)).all()
    v, a = fd_rates(p.t, samples.dwell, ik(samples.p))
    assert np.abs(v).max() <= VMAX * 1.005
    assert np.abs(v).max() >= VMAX * 0.99  # the limit binds
    assert np.abs(a).max() <= m.acceleration_max[0] * 1.005


def test_feed_reduction_names_the_actuator_and_line():
    _, _, p = run(path(), "safe", machine())
    av4 = [d for d in p.diagnostics if d.code == "AV004"]
    assert len(av4) == 1
    d = av4[0]
    assert d.line == 1 and d.limit == 60000.0 and d.value < 60000.0
    assert "velocity limit" in d.message
    assert not [d for d in p.diagnostics if d.code == "PT002"]


def test_programmed_mode_ignores_actuators_and_reports_their_excess():
    """The Cartesian controller runs F where it can; the actuators go beyond 600 mm/s."""
    m = machine()
    samples, joints, p = run(path(), "programmed", m)
    assert p.speed.max() == pytest.approx(1000.0, rel=1e-9)
    assert np.nanmax(np.abs(p.rho_dot)) > VMAX * 1.1  # what the AV001 check reads
