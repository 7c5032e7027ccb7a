"""Golden bad-input files: each states its expected code and line in its first comment.

Where rs274 is installed, each file must also be rejected by rs274 at the same
line (rs274 has no codes; its line is enough), except the ones that only
orthopost refuses (unsupported by orthopost, supported by LinuxCNC).
"""

import re
from pathlib import Path

import pytest

from orthopost.gcode import GcodeOptions, read_program

BAD = sorted((Path(__file__).parent / "bad").glob("*.ngc"))
_EXPECT = re.compile(r"\(expect (GC\d{3}) line (\d+)\)")
#: LinuxCNC accepts these (orthopost does not support them; endless_loop just runs on).
RS274_ACCEPTS = {"cutter_comp.ngc", "spline.ngc", "probe.ngc", "feed_per_rev.ngc",
                 "endless_loop.ngc"}


def expected(path):
    m = _EXPECT.match(path.read_text())
    assert m, f"{path.name}: first comment must be '(expect GCnnn line N)'"
    return m.group(1), int(m.group(2))


@pytest.mark.parametrize("path", BAD, ids=[p.name for p in BAD])
def test_bad_file(path):
    code, line = expected(path)
    tp = read_program(str(path), GcodeOptions(max_loop_iterations=1000))
    got = [(d.code, d.line) for d in tp.diagnostics if d.severity >= 2]
    assert got and got[0] == (code, line), got
    assert all(d.column is not None for d in tp.diagnostics if d.severity >= 2)


@pytest.mark.rs274
@pytest.mark.parametrize("path", [p for p in BAD if p.name not in RS274_ACCEPTS],
                         ids=[p.name for p in BAD if p.name not in RS274_ACCEPTS])
def test_rs274_rejects_at_the_same_line(path):
    from .rs274 import run_rs274
    _, line = expected(path)
    res = run_rs274(path.read_text())
    assert not res.ok and res.error_line == line, (res.error_line, res.message)
