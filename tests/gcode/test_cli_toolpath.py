"""``orthopost toolpath`` through click's CliRunner; tool table parsing."""

import json
import math

from click.testing import CliRunner

from orthopost.cli import main
from orthopost.gcode.tooltable import parse_tool_table


def test_toolpath_jsonl(tmp_path):
    p = tmp_path / "a.ngc"
    p.write_text("G21\nG0 X1\nG2 X3 I1 F100\nG4 P1\nM2\n")
    r = CliRunner().invoke(main, ["toolpath", str(p), "--jsonl"])
    assert r.exit_code == 0, r.output
    recs = [json.loads(line) for line in r.stdout.splitlines()]
    assert [x["kind"] for x in recs] == ["rapid", "arc", "dwell"]
    assert recs[0]["feed"] is None and recs[0]["end"] == [1.0, 0.0, 0.0]
    arc = recs[1]
    assert arc["center"] == [2.0, 0.0, 0.0] and arc["normal"] == [0.0, 0.0, 1.0]
    assert math.isclose(arc["sweep"], -math.pi) and arc["feed"] == 100.0 and arc["line"] == 3
    assert recs[2] == {"kind": "dwell", "line": 4, "seconds": 1.0}


def test_toolpath_tool_table_and_errors(tmp_path):
    tbl = tmp_path / "t.tbl"
    tbl.write_text("T1 P1 Z0.5 D0.25 ;inch tool\n")
    p = tmp_path / "b.ngc"
    p.write_text("T1 M6\nG43 H1\nG0 Z0\nM2\n")
    r = CliRunner().invoke(main, ["toolpath", str(p), "--tool-table", str(tbl),
                                  "--tool-table-units", "inch"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)[0]["end"] == [0.0, 0.0, 12.7]  # 0.5 in along +Z
    p.write_text("G1 X1\nM2\n")
    r = CliRunner().invoke(main, ["toolpath", str(p)])
    assert r.exit_code == 2
    assert f"{p}:1:1: error GC006" in r.stderr


def test_tool_table_parse_errors():
    tools, diags = parse_tool_table("T1 P1 Z1\nT2 P2 Z? \nP3 Z1\nT1 Z2\n", "t.tbl", "mm")
    assert set(tools) == {1} and tools[1].z == 1.0
    assert [(d.code, d.line) for d in diags] == [("GC018", 2), ("GC018", 3), ("GC018", 4)]
