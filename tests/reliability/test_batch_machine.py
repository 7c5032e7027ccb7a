"""A batch never checks files against a machine other than the one asked for.

Workers load the machine file themselves (batch.py); if that file is invalid or gone by then
(edited or deleted after the parent read it, or a library caller passed a bad one), every file
is reported invalid with the loader's diagnostics, never checked against the default machine.
"""

from __future__ import annotations

from click.testing import CliRunner

from orthopost.batch import BatchOptions, run_batch
from orthopost.cli import main
from tests.conftest import SAMPLES

FILES = [str(SAMPLES / "pocket.ngc"), str(SAMPLES / "arcs.ngc")]


def test_an_invalid_machine_file_makes_every_file_invalid_not_checked_by_the_default(tmp_path):
    bad = tmp_path / "m.toml"
    bad.write_text("[joints]\nvelocity_max = [1.0, nan, 1.0]\n")
    reports = run_batch(FILES, BatchOptions(machine_file=str(bad), jobs=1))
    assert [r["verdict"] for r in reports] == ["invalid", "invalid"]
    for r in reports:
        assert [(d["code"], d["key"], d["line"]) for d in r["diagnostics"]] == [
            ("MF004", "joints.velocity_max", 2)]
    # the same files pass on the default machine: the verdict above is the machine file's
    assert [r["verdict"] for r in run_batch(FILES, BatchOptions(jobs=1))] == ["pass", "pass"]


def test_a_machine_file_gone_before_the_workers_read_it(tmp_path):
    reports = run_batch(FILES[:1], BatchOptions(machine_file=str(tmp_path / "gone.toml"), jobs=1))
    assert reports[0]["verdict"] == "invalid"
    assert [d["code"] for d in reports[0]["diagnostics"]] == ["IO001"]


def test_the_cli_refuses_a_bad_machine_file_before_starting(tmp_path):
    bad = tmp_path / "m.toml"
    bad.write_text("[geometry]\nleg_length = -3.0\n")
    res = CliRunner().invoke(main, ["batch", *FILES, "--machine", str(bad), "-j", "1"])
    assert res.exit_code == 2
    assert "MF004: geometry.leg_length" in res.output
