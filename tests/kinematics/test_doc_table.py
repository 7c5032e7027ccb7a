"""docs/kinematics.md's table of default machine values is the embedded machine's."""

import ast
import re

from orthopost.machine import default_machine
from tests.conftest import ROOT

#: the sections the kinematics uses: the table must list every key of these
KINEMATIC_SECTIONS = ("geometry", "joints", "bars", "limits", "frame", "workspace")


def table_rows():
    text = (ROOT / "docs" / "kinematics.md").read_text(encoding="utf-8")
    return {m.group(1): m.group(2)
            for m in re.finditer(r"^\| `([a-z_]+\.[a-z_]+)` \| `([^`]*)` \|", text, re.M)}


def test_every_listed_default_is_the_machine_value():
    rows = table_rows()
    assert len(rows) >= 25
    values = {f"{s}.{k}": v for s, k, v, _ in default_machine().iter_parameters()}
    for key, text in rows.items():
        assert key in values, f"docs/kinematics.md lists unknown key {key}"
        got = values[key]
        want = ast.literal_eval(text)
        if isinstance(got, float):
            assert abs(got - want) <= 1e-12 * max(1.0, abs(got)), key
        else:
            assert got == want, key


def test_every_kinematic_key_is_listed():
    rows = table_rows()
    keys = [f"{s}.{k}" for s, k, _, _ in default_machine().iter_parameters()
            if s in KINEMATIC_SECTIONS]
    assert [k for k in keys if k not in rows] == []
