"""Machine model and loader: defaults with provenance, validation naming the key."""

import math
import tomllib

import numpy as np
import pytest

from orthopost.machine import SECTIONS, default_machine, load_machine
from tests.conftest import ROOT


def codes(diags):
    return sorted(d.code for d in diags)


def test_default_values_match_design():
    m = default_machine()
    assert m.L == 310.0
    assert m.geometry.parallelogram_spacing == 100.0
    assert m.bars.section_area == 144.0
    assert m.bars.design_torque == 10_000.0  # N*mm = 10 N*m
    assert m.limits.psi_min == 0.5 and m.limits.psi_max == 2.0 and m.limits.kappa_max == 4.0
    assert m.limits.alpha_max == pytest.approx(math.radians(14))
    np.testing.assert_allclose(m.velocity_max, 1200.0)
    np.testing.assert_allclose(m.acceleration_max, 17000.0)
    assert m.motion.rapid_feed == 60000.0
    # strokes cover what the prescribed cube needs: L/sqrt(6) .. L(1 + sqrt(2)/6)
    assert m.joints.stroke_min[0] <= 310 / math.sqrt(6)
    assert m.joints.stroke_max[0] >= 310 * (1 + math.sqrt(2) / 6)
    assert m.joints.stroke_max[0] - m.joints.stroke_min[0] == pytest.approx(256.5, abs=0.1)
    # machine zero at the cube centre
    lo, hi = m.prescribed_box
    np.testing.assert_allclose(m.origin, (lo + hi) / 2, atol=0.01)


def test_every_field_has_unit_doc_and_provenance():
    for section, key, value, meta in default_machine().iter_parameters():
        assert meta["doc"], (section, key)
        assert meta["provenance"].split(":")[0] in {"seed", "derived", "assumed", "seed's design rule"}, key


def test_sample_machine_file_is_the_default():
    m, diags = load_machine(ROOT / "samples" / "machines" / "orthoglide.toml")
    assert diags == []
    d = default_machine()
    for s in SECTIONS:
        assert getattr(m, s) == getattr(d, s)


def test_embedded_file_lists_every_key():
    data = tomllib.loads((ROOT / "orthopost" / "machine" / "orthoglide.toml").read_text())
    for section, key, _, _ in default_machine().iter_parameters():
        assert key in data[section], f"{section}.{key} missing from the embedded file"


def test_frame_round_trip_and_origin():
    m = default_machine()
    p = np.array([[0.0, 0.0, 0.0], [10.0, -5.0, 3.0]])
    pk = m.machine_to_kinematic(p)
    np.testing.assert_allclose(pk[0], [-26.75, -26.75, -26.75])
    np.testing.assert_allclose(m.kinematic_to_machine(pk), p)


def test_rotated_frame():
    # machine X along K's y, machine Y along -x: a 90 degree turn about z
    text = "[frame]\nrotation = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]\norigin = [0.0, 0.0, 0.0]\n"
    m, diags = load_machine("rot.toml", text=text)
    assert diags == []
    np.testing.assert_allclose(m.machine_to_kinematic([[1.0, 0, 0]]), [[0, 1.0, 0]])
    np.testing.assert_allclose(m.machine_to_kinematic([[0, 1.0, 0]]), [[-1.0, 0, 0]])


@pytest.mark.parametrize("text, code, key, line", [
    ("[geometry]\nleg_length = -1.0\n", "MF004", "geometry.leg_length", 2),
    ("[geometry]\nleg_length = 0\n", "MF004", "geometry.leg_length", 2),
    ("[geometry]\nleg_length = nan\n", "MF004", "geometry.leg_length", 2),
    ("[geometry]\nleg_length = inf\n", "MF004", "geometry.leg_length", 2),
    ("[geometry]\nleg_length = \"long\"\n", "MF003", "geometry.leg_length", 2),
    ("[limits]\npsi_min = 3.0\n", "MF005", "limits.psi_min", 2),
    ("[joints]\n\nstroke_min = [390.0, 100.0, 100.0]\n", "MF005", "joints.stroke_min", 3),
    ("[joints]\nvelocity_max = [1.0, 0.0, 1.0]\n", "MF004", "joints.velocity_max", 2),
    ("[joints]\nvelocity_max = [1.0, 1.0]\n", "MF003", "joints.velocity_max", 2),
    ("[frame]\ntool_direction = [0.0, 0.0, 2.0]\n", "MF006", "frame.tool_direction", 2),
    ("[frame]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]\n", "MF006", "frame.rotation", 2),
    ("[geometry]\nrevolute_axes = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]\n", "MF006", "geometry.revolute_axes", 2),
    ("[post]\naxis_letters = [\"X\", \"X\", \"Z\"]\n", "MF003", "post.axis_letters", 2),
    ("[joints]\nstroke_min = [320.0, 320.0, 320.0]\n", "MF007", "joints.stroke_min", 2),
])
def test_bad_values_name_the_key(text, code, key, line):
    m, diags = load_machine("bad.toml", text=text)
    assert m is None
    hit = [d for d in diags if d.code == code]
    assert hit, codes(diags)
    assert hit[0].key == key
    assert hit[0].file == "bad.toml"
    assert hit[0].line == line
    assert key in hit[0].message


def test_unknown_keys_warn_but_load():
    m, diags = load_machine("x.toml", text="colour = \"red\"\n[geometry]\nleg_lenght = 300.0\n")
    assert m is not None and m.L == 310.0
    assert codes(diags) == ["MF002", "MF002"]
    assert {d.key for d in diags} == {"colour", "geometry.leg_lenght"}


def test_invalid_toml_has_position():
    m, diags = load_machine("x.toml", text="[geometry\nleg_length = 1\n")
    assert m is None and diags[0].code == "MF001" and diags[0].line == 1


def test_missing_file():
    m, diags = load_machine("/nonexistent/m.toml")
    assert m is None and diags[0].code == "IO001"


def test_overlay_and_degrees():
    m, diags = load_machine("x.toml", text="[limits]\nalpha_max = 20.0\n[geometry]\nleg_length = 300.0\n")
    assert diags == [] and m.L == 300.0
    assert m.limits.alpha_max == pytest.approx(math.radians(20))
    assert m.bars == default_machine().bars
    assert len(m.sha256) == 64 and m.sha256 != default_machine().sha256


def test_sample_machine_file_is_a_byte_copy_of_the_embedded_one():
    embedded = (ROOT / "orthopost" / "machine" / "orthoglide.toml").read_bytes()
    assert (ROOT / "samples" / "machines" / "orthoglide.toml").read_bytes() == embedded


@pytest.mark.parametrize("text, code, key", [
    ("[limits]\nalpha_max = 95.0\n", "MF004", "limits.alpha_max"),  # beyond the 90 deg singularity
    ("[limits]\nserial_margin = 2.0\n", "MF004", "limits.serial_margin"),  # n.e is at most 1
    ("[limits]\nparallel_margin = 1.5\n", "MF004", "limits.parallel_margin"),
    ("[limits]\npsi_min = 1.5\npsi_max = 3.0\n", "MF007", "limits.psi_min"),  # J = I at home: psi = 1
    ("[limits]\npsi_max = 0.9\npsi_min = 0.5\n", "MF007", "limits.psi_max"),
    # (250, 250, z): leg 3 would need sqrt(2) * 250 = 354 mm > L = 310 mm
    ("[workspace]\nprescribed_min = [-250.0, -250.0, -250.0]\nprescribed_max = [250.0, 250.0, 250.0]\n",
     "MF004", "workspace.prescribed_max"),
    ("[post]\nprecision = true\n", "MF003", "post.precision"),
])
def test_values_the_model_cannot_use_are_refused(text, code, key):
    m, diags = load_machine("bad.toml", text=text)
    assert m is None
    assert [(d.code, d.key) for d in diags if d.severity == 2] == [(code, key)]


def test_unknown_section_has_its_line():
    m, diags = load_machine("x.toml", text="name = \"m\"\n\n[colours]\nbars = \"red\"\n")
    assert m is not None
    assert [(d.code, d.key, d.line) for d in diags] == [("MF002", "colours", 3)]
