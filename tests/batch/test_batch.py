"""Batch runs: verdicts per file, faults isolated, reports, Dask on 127.0.0.1."""

import json
import shutil

import jsonschema
import pytest
from click.testing import CliRunner

from orthopost.batch import BatchOptions, collect, run_batch
from orthopost.cli import main
from tests.batch.faults import crash_or_hang
from tests.conftest import ROOT, SAMPLES

SCHEMA = json.loads((ROOT / "orthopost" / "outputs" / "schemas" / "report.schema.json").read_text())


@pytest.fixture
def jobdir(tmp_path):
    d = tmp_path / "jobs"
    (d / "sub").mkdir(parents=True)
    shutil.copy(SAMPLES / "pocket.ngc", d / "a_pocket.ngc")
    shutil.copy(SAMPLES / "stroke.ngc", d / "sub" / "b_stroke.nc")
    (d / "c_bad.ngc").write_text("G21\nG1 X1 F100\nG7 X2\n")
    (d / "notes.txt").write_text("not a program")
    return d


def test_collect_recurses_folders_and_globs(jobdir):
    files, missing = collect([jobdir, str(jobdir / "*.ngc"), jobdir / "nothing*.ngc"])
    names = sorted(p.rsplit("/", 1)[-1] for p in files)
    assert names == ["a_pocket.ngc", "b_stroke.nc", "c_bad.ngc"]  # deduplicated, .txt left out
    assert [d.code for d in missing] == ["IO001"]


def test_faults_are_isolated(jobdir):
    for name in ("crash.ngc", "hang.ngc", "raise.ngc"):
        shutil.copy(SAMPLES / "pocket.ngc", jobdir / name)
    files, _ = collect([jobdir])
    bo = BatchOptions(jobs=2, timeout=10.0, runner=crash_or_hang)
    seen = []
    reports = run_batch(files, bo, progress=seen.append)
    by = {r["file"].rsplit("/", 1)[-1]: r for r in reports}
    assert [r["file"] for r in reports] == files  # input order kept
    assert len(seen) == len(files)
    assert by["a_pocket.ngc"]["verdict"] == "pass"
    assert by["b_stroke.nc"]["verdict"] == "fail"
    assert by["c_bad.ngc"]["verdict"] == "invalid"
    assert by["crash.ngc"]["verdict"] == "error"
    assert by["crash.ngc"]["diagnostics"][0]["code"] == "RN002"
    assert by["hang.ngc"]["diagnostics"][0]["code"] == "RN001"
    assert by["raise.ngc"]["diagnostics"][0]["code"] == "RN003"
    assert "boom" in by["raise.ngc"]["diagnostics"][0]["message"]


def test_timeout_does_not_wait_for_the_hung_file(jobdir):
    import time

    shutil.copy(SAMPLES / "pocket.ngc", jobdir / "hang.ngc")
    t0 = time.monotonic()
    reports = run_batch(collect([jobdir / "hang.ngc", jobdir / "a_pocket.ngc"])[0],
                        BatchOptions(jobs=1, timeout=3.0, runner=crash_or_hang))
    assert time.monotonic() - t0 < 60  # not the hour the file sleeps
    assert [r["verdict"] for r in reports] == ["error", "pass"]


def test_cli_batch_reports_and_exit_codes(jobdir, tmp_path):
    """(--post-dir: tests/batch/test_streamed.py)"""
    rep = tmp_path / "r.json"
    r = CliRunner().invoke(main, ["batch", str(jobdir), "-j", "2", "--json", str(rep),
                                  "--junit", str(tmp_path / "r.xml")])
    assert r.exit_code == 2  # one file is bad input
    assert "1 passed, 1 failed, 1 invalid" in r.stderr
    doc = json.loads(rep.read_text())
    jsonschema.validate(doc, SCHEMA)
    assert doc["summary"]["files"] == 3
    (jobdir / "c_bad.ngc").unlink()
    r = CliRunner().invoke(main, ["batch", str(jobdir), "-j", "1"])
    assert r.exit_code == 1


@pytest.mark.slow
def test_dask_cluster_on_loopback(jobdir, tmp_path):
    import distributed
    rep = tmp_path / "r.json"
    with distributed.LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address=None) as cluster:
        r = CliRunner().invoke(main, ["batch", str(jobdir), "--scheduler", cluster.scheduler_address,
                                      "--json", str(rep)])
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert r.exit_code == 2, r.output
    verdicts = {f["file"].rsplit("/", 1)[-1]: f["verdict"] for f in json.loads(rep.read_text())["files"]}
    assert verdicts == {"a_pocket.ngc": "pass", "b_stroke.nc": "fail", "c_bad.ngc": "invalid"}


def test_a_worker_warms_up_before_its_first_file(jobdir):
    """Workers run batch.WARM_UP_PROGRAM at start-up, so numba's compile (first run after an
    install) or cache load is not counted in the first file's --timeout."""
    from orthopost.batch import WARM_UP_PROGRAM, _warm_up
    from orthopost.gcode import interpret
    from orthopost.gcode.toolpath import SegmentKind
    from tests.batch.faults import warm_probe

    reports = run_batch([str(jobdir / "a_pocket.ngc")], BatchOptions(jobs=1, runner=warm_probe))
    assert len(reports[0]["loaded"]) == 5, reports
    # the program reaches every stage: clean on the default machine, lines, arcs, a dwell
    import orthopost

    assert orthopost.check("w.ngc", text=WARM_UP_PROGRAM).verdict == "pass"
    kinds = set(interpret(WARM_UP_PROGRAM, "w.ngc").kind.tolist())
    assert {SegmentKind.RAPID, SegmentKind.LINE, SegmentKind.ARC, SegmentKind.DWELL} <= kinds
    # with --post-dir the warm-up posts too, into a folder of its own
    post_dir = jobdir / "posted"
    post_dir.mkdir()
    _warm_up(BatchOptions(jobs=1, post_dir=str(post_dir)))
    assert list(post_dir.iterdir()) == []


@pytest.mark.slow
def test_dask_workers_warm_up_before_the_files(tmp_path):
    """On a Dask cluster every worker process runs batch.WARM_UP_PROGRAM before the files
    are submitted (as a local worker does at start-up): the compiled-kernel modules are
    loaded when any file starts, in each of the two workers (the probe runs no check
    itself, so without the warm-up no kernel module would be loaded)."""
    import distributed

    from tests.batch.faults import warm_probe

    files = [str(tmp_path / f"f{i}.ngc") for i in range(6)]  # the probe does not read them
    with distributed.LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        reports = run_batch(files, BatchOptions(scheduler=cluster.scheduler_address,
                                                runner=warm_probe))
        with distributed.Client(cluster.scheduler_address) as client:
            loaded = client.run(lambda: sorted(m for m in __import__("sys").modules
                                               if m.endswith("_kernels") and m.startswith("orthopost")))
    assert [r["file"] for r in reports] == files
    for r in reports:
        assert len(r["loaded"]) == 5, r
    assert len(loaded) == 2 and all(len(mods) >= 5 for mods in loaded.values()), loaded
