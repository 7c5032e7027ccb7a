"""Determinism: two runs give byte-identical outputs, whatever the clock says.

The second run goes under libfaketime (``faketime``, Debian package) with the
clock years ahead and another time zone, so any wall-clock time that leaked
into an output would show as a difference.  Without faketime the second run
waits past the 2 s resolution of zip timestamps (NPZ) and changes the time zone.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import SAMPLES
from tests.reliability._util import run_orthopost

FAKETIME = shutil.which("faketime")


def _twice(tmp_path: Path, args: list[str]) -> tuple[dict, dict]:
    """Run ``orthopost ARGS`` twice in ``tmp_path``; the files it wrote after each run."""
    snaps = []
    for i in range(2):
        for p in tmp_path.glob("out.*"):
            p.unlink()
        env = dict(os.environ)
        cmd = list(args)
        if i == 1:
            env["TZ"] = "Pacific/Kiritimati"  # UTC+14: every local date differs
            if FAKETIME:
                env["FAKETIME"] = "@2031-05-05 03:04:05"
                env["LD_PRELOAD"] = _libfaketime()
                seen = subprocess.run([sys.executable, "-c", "import time; print(time.time())"],
                                      env=env, capture_output=True, text=True).stdout
                assert float(seen) > 1.9e9, "faketime did not move the clock"
            else:
                time.sleep(2.1)
        r = run_orthopost(*cmd, cwd=tmp_path, env=env)
        assert r.returncode in (0, 1), r.stderr
        snaps.append({p.name: p.read_bytes() for p in tmp_path.glob("out.*")})
    return snaps[0], snaps[1]


def _libfaketime() -> str:
    for cand in ("/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1",
                 "/usr/lib/aarch64-linux-gnu/faketime/libfaketime.so.1",
                 "/usr/lib/faketime/libfaketime.so.1"):
        if os.path.exists(cand):
            return cand
    raise AssertionError("faketime is installed but libfaketime.so.1 was not found")


def _assert_same(a: dict, b: dict, names: set[str]):
    assert set(a) == set(b) == names
    for name in names:
        assert a[name] == b[name], f"{name} differs between two runs"


@pytest.mark.parametrize("program", ["pocket.ngc", "stroke.ngc"])
def test_post_outputs_are_byte_identical_between_runs(tmp_path, program):
    src = tmp_path / program
    src.write_bytes((SAMPLES / program).read_bytes())
    args = ["post", program, "-o", "out.ngc", "--trace", "out.mcap", "--json", "out.json",
            "--samples", "out.npz", "--force"]
    a, b = _twice(tmp_path, args)
    _assert_same(a, b, {"out.ngc", "out.mcap", "out.json", "out.npz"})


def test_check_reports_are_byte_identical_between_runs(tmp_path):
    for p in SAMPLES.glob("*.ngc"):
        (tmp_path / p.name).write_bytes(p.read_bytes())
    names = sorted(p.name for p in SAMPLES.glob("*.ngc"))
    args = ["check", *names, "--json", "out.json", "--junit", "out.xml", "--sarif", "out.sarif"]
    a, b = _twice(tmp_path, args)
    _assert_same(a, b, {"out.json", "out.xml", "out.sarif"})


def test_csv_samples_are_byte_identical_between_runs(tmp_path):
    (tmp_path / "p.ngc").write_bytes((SAMPLES / "arcs.ngc").read_bytes())
    a, b = _twice(tmp_path, ["post", "p.ngc", "-o", "out.ngc", "--samples", "out.csv", "--force"])
    _assert_same(a, b, {"out.ngc", "out.csv"})


def test_no_wall_clock_date_in_any_output(tmp_path):
    """Independent of the byte comparison: no output carries today's date in a usual form."""
    (tmp_path / "p.ngc").write_bytes((SAMPLES / "pocket.ngc").read_bytes())
    r = run_orthopost("post", "p.ngc", "-o", "out.ngc", "--trace", "out.mcap", "--json",
                      "out.json", "--samples", "out.csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    today = time.gmtime()
    stamps = [time.strftime(f, today).encode() for f in ("%Y-%m-%d", "%Y%m%d", "%d/%m/%Y", "%b %d")]
    for p in tmp_path.glob("out.*"):
        data = p.read_bytes()
        for s in stamps:
            assert s not in data, f"{p.name} contains the date {s!r}"
