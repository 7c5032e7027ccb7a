"""Machine files: every key refuses every wrong type and every non-finite value, naming the key;
unknown keys and sections are warnings; a workspace with no volume is refused.

The keys come from the machine model itself (``Machine.iter_parameters``), so a key added
later is covered without editing this file.  tests/machine/test_machine.py checks single
values in depth; this file sweeps every key.
"""

from __future__ import annotations

import pytest

from orthopost.machine import default_machine, load_machine

PARAMS = [(s, k, v, m) for s, k, v, m in default_machine().iter_parameters()]

#: TOML values of the wrong type for each field kind (all MF003)
WRONG_TYPES = {
    "positive": ['"12"', "true", "[1.0]", "{ a = 1 }", "1979-05-27"],
    "nonnegative": ['"0"', "false", "[0.0]"],
    "vec3": ['"x"', "1.0", "[1.0, 2.0]", "[1.0, 2.0, 3.0, 4.0]", '[1.0, "a", 2.0]', "[true, 0.0, 0.0]"],
    "vec3+": ['"x"', "[1.0, 2.0]", '[1.0, "a", 2.0]'],
    "unit3": ['"z"', "[0.0, 1.0]", '[0.0, 0.0, "1"]'],
    "axes3": ['"x"', "[[0.0, 1.0, 0.0]]", '[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], "x"]',
              "[[0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]"],
    "rotation": ['"I"', "[[1.0, 0.0, 0.0]]", '[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], "z"]'],
    "letters3": ['"XYZ"', '["X", "Y"]', "[1, 2, 3]", '["X", "Y", "ZZ"]'],
    # (true/false here are refused naming the key, but as MF004: reported, not asserted yet)
    "digits": ["4.5", '"4"', "[4]"],
    "count": ["10.5", '"10"', "{ n = 1 }"],
    "bool": ["1", '"yes"', "[true]"],
    "text": ["3", "[1]", "true"],
}

#: values of the right type but non-finite or out of range, per kind (code expected)
BAD_VALUES = {
    "positive": [("nan", "MF004"), ("inf", "MF004"), ("-inf", "MF004"), ("0.0", "MF004"),
                 ("-1.0", "MF004")],
    "nonnegative": [("nan", "MF004"), ("inf", "MF004"), ("-1e-9", "MF004")],
    "vec3": [("[nan, 0.0, 0.0]", "MF004"), ("[0.0, inf, 0.0]", "MF004")],
    "vec3+": [("[nan, 1.0, 1.0]", "MF004"), ("[1.0, 0.0, 1.0]", "MF004"), ("[1.0, 1.0, -2.0]", "MF004")],
    "unit3": [("[0.0, 0.0, 0.0]", "MF006"), ("[1.0, 1.0, 0.0]", "MF006"), ("[nan, 0.0, 1.0]", "MF004")],
    "axes3": [("[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]", "MF006"),
              ("[[0.0, 2.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]", "MF006")],
    "rotation": [("[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]", "MF006"),
                 ("[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]", "MF006")],
    "letters3": [('["X", "F", "Z"]', "MF004")],
    "digits": [("-1", "MF004"), ("10", "MF004")],
    "count": [("-1", "MF004")],
}


def _kinds_case(table):
    out = []
    for section, key, _, meta in PARAMS:
        for value in table.get(meta["kind"], ()):
            case = value if isinstance(value, tuple) else (value, "MF003")
            out.append(pytest.param(section, key, *case, id=f"{section}.{key}={case[0]}"))
    return out


def test_every_kind_of_field_is_covered_here():
    kinds = {m["kind"] for *_, m in PARAMS}
    assert kinds <= set(WRONG_TYPES), kinds - set(WRONG_TYPES)


def _assert_refused(section, key, value, code):
    text = f"# a machine file\n[{section}]\n{key} = {value}\n"
    m, diags = load_machine("bad.toml", text=text)
    assert m is None, f"{section}.{key} = {value} accepted"
    dotted = f"{section}.{key}"
    hit = [d for d in diags if d.key == dotted and d.severity >= 2]
    assert hit, [(d.code, d.key) for d in diags]
    assert hit[0].code == code, (hit[0].code, hit[0].message)
    assert hit[0].file == "bad.toml" and hit[0].line == 3
    assert dotted in hit[0].message


@pytest.mark.parametrize("section, key, value, code", _kinds_case(WRONG_TYPES))
def test_every_key_refuses_every_wrong_type(section, key, value, code):
    _assert_refused(section, key, value, code)


@pytest.mark.parametrize("section, key, value, code", _kinds_case(BAD_VALUES))
def test_every_key_refuses_non_finite_and_out_of_range_values(section, key, value, code):
    _assert_refused(section, key, value, code)


@pytest.mark.parametrize("value", ["2", "[1]", "true"])
def test_top_level_text_keys_refuse_other_types(value):
    m, diags = load_machine("bad.toml", text=f"name = {value}\n")
    assert m is None and [(d.code, d.key, d.line) for d in diags] == [("MF003", "name", 1)]


def test_a_section_that_is_not_a_table_is_refused():
    m, diags = load_machine("bad.toml", text="geometry = 3.0\n")
    assert m is None and [(d.code, d.key, d.line) for d in diags] == [("MF003", "geometry", 1)]


def test_unknown_keys_and_sections_are_warnings_naming_them():
    text = "colour = 'red'\n[geometry]\nleg_lenght = 300.0\n[joints]\nstroke = 1\n[extra]\nx = 1\n"
    m, diags = load_machine("m.toml", text=text)
    assert m is not None and m.L == default_machine().L  # the misspelt key changed nothing
    assert all(d.code == "MF002" and d.severity == 1 for d in diags)
    assert {d.key for d in diags} == {"colour", "geometry.leg_lenght", "joints.stroke", "extra"}
    lines = {d.key: d.line for d in diags}
    assert lines["colour"] == 1 and lines["geometry.leg_lenght"] == 3 and lines["joints.stroke"] == 5


@pytest.mark.parametrize("lo, hi", [
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),  # a point
    ([-10.0, -10.0, 5.0], [10.0, 10.0, 5.0]),  # a flat square
    ([10.0, -10.0, -10.0], [-10.0, 10.0, 10.0]),  # inside out
])
def test_a_workspace_with_no_volume_is_refused(lo, hi):
    text = f"[workspace]\nprescribed_min = {lo}\nprescribed_max = {hi}\n"
    m, diags = load_machine("ws.toml", text=text)
    assert m is None
    assert [(d.code, d.key, d.line) for d in diags if d.severity >= 2] == [
        ("MF005", "workspace.prescribed_min", 2)]


@pytest.mark.parametrize("text", [
    "[joints]\nstroke_min = [311.0, 100.0, 100.0]\n",  # home rho = L below the stroke
    "[joints]\nstroke_max = [400.0, 309.0, 400.0]\n",  # above it
    "[geometry]\nleg_length = 500.0\n",  # longer legs move home out of the default strokes
])
def test_a_home_pose_outside_the_strokes_is_refused(text):
    m, diags = load_machine("home.toml", text=text)
    assert m is None and "MF007" in {d.code for d in diags}


def test_a_workspace_beyond_the_legs_is_refused():
    m, diags = load_machine("ws.toml", text="[workspace]\nprescribed_max = [320.0, 73.0, 73.0]\n")
    assert m is None and any(d.code == "MF004" and d.key == "workspace.prescribed_max" for d in diags)


def test_machine_file_errors_reach_the_cli_as_exit_2(tmp_path):
    from click.testing import CliRunner

    from orthopost.cli import main
    from tests.conftest import SAMPLES

    bad = tmp_path / "m.toml"
    bad.write_text("[joints]\nvelocity_max = [1.0, nan, 1.0]\n")
    for cmd in (["check"], ["post", "-o", str(tmp_path / "o.ngc")]):
        res = CliRunner().invoke(main, [*cmd, str(SAMPLES / "pocket.ngc"), "--machine", str(bad)])
        assert res.exit_code == 2, res.output
        assert f"{bad}:2: error MF004: joints.velocity_max" in res.output
    assert not (tmp_path / "o.ngc").exists()
