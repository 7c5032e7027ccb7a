"""Batch workers stream each file as ``orthopost check`` / ``orthopost post`` do (issue 6):
the same reports and exit codes as the single-file commands, memory bounded by the chunk
size rather than the file's length, and one thread per worker (BLAS, OpenMP, numba)."""

from __future__ import annotations

import dataclasses
import math
import os
import shutil

import pytest
from click.testing import CliRunner

from orthopost.batch import THREAD_VARS, BatchOptions, run_batch
from orthopost.cli import main
from orthopost.pipeline import Options
from tests.batch.faults import (peak_probe, pid_probe, threads_probe, whole_file_peak_probe,
                                whole_read_peak_probe)
from tests.conftest import SAMPLES, gen_hsm

#: a gen_hsm program this long at --max-step 0.02 has ~300 k samples: two chunks of the
#: default Options.chunk_samples (200 000)
LONG_LINES = 6_000


@pytest.fixture(scope="module")
def programs(tmp_path_factory):
    """A passing program, a failing one, bad input and a multi-chunk CAM program."""
    d = tmp_path_factory.mktemp("programs")
    shutil.copy(SAMPLES / "pocket.ngc", d / "a_pocket.ngc")
    shutil.copy(SAMPLES / "stroke.ngc", d / "b_stroke.ngc")
    shutil.copy(SAMPLES / "conditioning.ngc", d / "c_conditioning.ngc")
    (d / "d_bad.ngc").write_text("G21\nG1 X1 F100\nG7 X2\n")
    (d / "e_hsm.ngc").write_text(gen_hsm().generate(LONG_LINES, seed=3))
    return [str(p) for p in sorted(d.iterdir())]


def _cli(args):
    r = CliRunner().invoke(main, args)
    assert r.exception is None or isinstance(r.exception, SystemExit), r.output
    return r


def test_batch_reports_equal_orthopost_check(programs, tmp_path):
    """The batch's JSON, JUnit and SARIF reports and its exit code are byte for byte those
    of ``orthopost check`` run on the same files with the same options (batch measures no
    WS001 margin: ``--no-margin``)."""
    flags = ["--max-step", "0.02"]
    reports = {}
    for name, cmd in (("check", ["check", *programs, "--no-margin"]),
                      ("batch", ["batch", *programs, "-j", "2"])):
        out = tmp_path / name
        out.mkdir()
        r = _cli([*cmd, *flags, "--json", str(out / "r.json"), "--junit", str(out / "r.xml"),
                  "--sarif", str(out / "r.sarif")])
        reports[name] = (r.exit_code, *((out / f).read_bytes() for f in ("r.json", "r.xml", "r.sarif")))
    assert reports["batch"][0] == reports["check"][0] == 2  # d_bad.ngc is bad input
    for i, fmt in enumerate(("JSON", "JUnit", "SARIF"), start=1):
        assert reports["batch"][i] == reports["check"][i], fmt
    import json

    doc = json.loads(reports["batch"][1])
    verdicts = {os.path.basename(f["file"]): f["verdict"] for f in doc["files"]}
    assert verdicts == {"a_pocket.ngc": "pass", "b_stroke.ngc": "fail",
                        "c_conditioning.ngc": "fail", "d_bad.ngc": "invalid",
                        "e_hsm.ngc": verdicts["e_hsm.ngc"]}
    hsm = next(f for f in doc["files"] if f["file"].endswith("e_hsm.ngc"))
    assert hsm["samples"] > 200_000  # more than one chunk of the default size


def _close(a, b, path="") -> None:
    """a == b, floats within 1e-9 relative (the streamed run's contract with the whole-file
    run, docs/api.md)."""
    if isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (path, a, b)
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    else:
        assert a == b, (path, a, b)


def test_streamed_batch_equals_the_whole_file_run(programs):
    """In chunks of 20 000 samples (15 chunks for the CAM program), each file's report is the
    whole-file pipeline's: the same verdict, diagnostics and sample indices, numbers within
    1e-9 (what the batch returned before it streamed)."""
    import orthopost

    opts = Options(max_step=0.02, chunk_samples=20_000)
    streamed = run_batch(programs, BatchOptions(jobs=2, options=opts))
    for path, rep in zip(programs, streamed):
        whole = orthopost.check(path, options=opts).to_dict()
        assert whole["verdict"] == rep["verdict"]
        _close(rep, whole, os.path.basename(path))


def test_post_dir_writes_what_orthopost_post_writes(programs, tmp_path):
    """--post-dir: a passing file's joint-space program has the bytes ``orthopost post``
    writes for it; failing and bad files get none."""
    post_dir = tmp_path / "post"
    r = _cli(["batch", *programs, "-j", "2", "--post-dir", str(post_dir),
              "--json", str(tmp_path / "r.json")])
    assert r.exit_code == 2
    single = tmp_path / "single.ngc"
    p = _cli(["post", programs[0], "-o", str(single), "-q"])
    assert p.exit_code == 0
    written = sorted(os.listdir(post_dir))
    assert "a_pocket.joints.ngc" in written
    assert not {"b_stroke.joints.ngc", "c_conditioning.joints.ngc", "d_bad.joints.ngc"} & set(written)
    assert (post_dir / "a_pocket.joints.ngc").read_bytes() == single.read_bytes()
    import json

    files = {os.path.basename(f["file"]): f for f in json.loads((tmp_path / "r.json").read_text())["files"]}
    assert files["a_pocket.ngc"]["post"] == str(post_dir / "a_pocket.joints.ngc")
    assert "post" not in files["b_stroke.ngc"]


def test_post_dir_write_failure_is_reported_on_that_file(tmp_path):
    """A program that cannot be written (its name is taken by a folder) is IO005 on its
    file: verdict "error", exit 2 (docs/reports.md), the other files are posted."""
    for name in ("p1.ngc", "p2.ngc"):
        shutil.copy(SAMPLES / "pocket.ngc", tmp_path / name)
    post_dir = tmp_path / "post"
    (post_dir / "p1.joints.ngc").mkdir(parents=True)
    reports = run_batch([str(tmp_path / "p1.ngc"), str(tmp_path / "p2.ngc")],
                        BatchOptions(jobs=1, post_dir=str(post_dir)))
    assert reports[0]["verdict"] == "error" and reports[0]["post"] is None
    assert "IO005" in [d["code"] for d in reports[0]["diagnostics"]]
    assert reports[1]["verdict"] == "pass" and reports[1]["post"] == str(post_dir / "p2.joints.ngc")
    assert (post_dir / "p2.joints.ngc").read_text().rstrip().endswith("M2")
    r = _cli(["batch", str(tmp_path / "p1.ngc"), "--post-dir", str(post_dir), "-q"])
    assert r.exit_code == 2


def test_local_workers_run_one_thread_each(monkeypatch, tmp_path):
    """numba (in the file's thread and in any thread it starts), BLAS and OpenMP pools are
    sized to one thread in every worker; the parent's environment is left as it was."""
    for v in THREAD_VARS:
        monkeypatch.delenv(v, raising=False)
    files = [str(tmp_path / f"f{i}.ngc") for i in range(3)]  # the probe does not read them
    reports = run_batch(files, BatchOptions(jobs=2, runner=threads_probe))
    assert len(reports) == 3
    for r in reports:
        assert r["numba"] == 1 and r["numba_new_thread"] == 1 and r["numba_max"] == 1, r
        assert r["env"] == {v: "1" for v in THREAD_VARS}, r
    assert not any(v in os.environ for v in THREAD_VARS)


def test_a_worker_over_its_memory_limit_is_replaced(tmp_path):
    """A worker whose resident memory after a file exceeds worker_memory (MB) is replaced
    before the next file; with 0 one worker runs every file."""
    files = [str(tmp_path / f"f{i}.ngc") for i in range(3)]  # the probe does not read them
    every = run_batch(files, BatchOptions(jobs=1, runner=pid_probe, worker_memory=1e-3))
    assert len({r["pid"] for r in every}) == 3
    never = run_batch(files, BatchOptions(jobs=1, runner=pid_probe, worker_memory=0))
    assert len({r["pid"] for r in never}) == 1
    assert [r["file"] for r in every] == [r["file"] for r in never] == files


@pytest.mark.slow
def test_dask_tasks_run_numba_on_one_thread(tmp_path):
    """On a Dask cluster (2 threads per worker) every task runs numba on one thread."""
    import distributed

    files = [str(tmp_path / f"f{i}.ngc") for i in range(4)]
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=2,
                                  processes=True, dashboard_address=None) as cluster:
        reports = run_batch(files, BatchOptions(scheduler=cluster.scheduler_address,
                                                runner=threads_probe))
    assert [r["numba"] for r in reports] == [1, 1, 1, 1], reports


def _worker_peak(tmp_path, lines: int, runner, post: bool = False,
                 max_step: float = 0.02) -> tuple[int, float]:
    """(samples, peak RSS MB) of a fresh batch worker on one gen_hsm program of ``lines``."""
    src = tmp_path / f"hsm-{lines}.ngc"
    if not src.exists():
        src.write_text(gen_hsm().generate(lines, seed=5))
    post_dir = None
    if post:
        post_dir = str(tmp_path / f"post-{lines}")
        os.makedirs(post_dir, exist_ok=True)
    bo = BatchOptions(jobs=1, runner=runner, post_dir=post_dir,
                      options=Options(max_step=max_step, chunk_samples=20_000))
    (rep,) = run_batch([str(src)], bo)
    assert rep["verdict"] in ("pass", "fail"), rep["diagnostics"][:3]
    if max_step == 0.02:
        assert rep["verdict"] == "pass", [d for d in rep["diagnostics"] if d["severity"] == "error"]
    if post:
        assert rep["post"] and os.path.getsize(rep["post"]) > 0
    return rep["samples"], rep["peak_mb"]


@pytest.mark.slow
def test_worker_peak_memory_does_not_grow_with_the_file(tmp_path):
    """A batch worker's peak RSS on a 4x longer program stays within 25 % (checking, and
    posting with --post-dir), while the whole-file run's (the control) grows."""
    n1, whole1 = _worker_peak(tmp_path, 3_000, whole_file_peak_probe)
    n4, whole4 = _worker_peak(tmp_path, 12_000, whole_file_peak_probe)
    assert n4 > 3.5 * n1 > 100_000  # the programs really are N and ~4N samples
    assert whole4 > 1.25 * whole1, (whole1, whole4)
    _, check1 = _worker_peak(tmp_path, 3_000, peak_probe)
    _, check4 = _worker_peak(tmp_path, 12_000, peak_probe)
    assert check4 < 1.25 * check1, (check1, check4, whole1, whole4)
    assert check4 < whole4
    _, post1 = _worker_peak(tmp_path, 3_000, peak_probe, post=True)
    _, post4 = _worker_peak(tmp_path, 12_000, peak_probe, post=True)
    assert post4 < 1.25 * post1, (post1, post4)


@pytest.mark.slow
def test_worker_peak_memory_does_not_grow_with_the_interpreter(tmp_path):
    """At a coarse step (~5 samples per move) the interpreter's output weighs: a worker
    reading its program in pieces peaks within 25 % on a 4x longer program (400 k lines),
    while the same streamed check with the program interpreted whole first (the control,
    as before the pieces) grows with the Toolpath and what the interpreter leaves resident
    (+49 MB to 275 MB measured; +210 MB at 1 M lines).
    (Posting adds the writers' bounded buffers: test_worker_peak_memory_does_not_grow_with_the_file.)"""
    lines = (100_000, 400_000)
    # numba compiles a kernel whose source changed in the first process that needs it, and
    # compiling takes memory: a short run first, so that every measured run loads its cache
    _worker_peak(tmp_path, 2_000, peak_probe, max_step=4.0)
    whole = [_worker_peak(tmp_path, n, whole_read_peak_probe, max_step=4.0) for n in lines]
    assert whole[1][0] > 3.5 * whole[0][0]  # the programs really are N and ~4N samples
    check = [_worker_peak(tmp_path, n, peak_probe, max_step=4.0)[1] for n in lines]
    assert check[1] < 1.25 * check[0], (check, whole)
    # the control: the whole Toolpath of 400 k lines alone is ~57 MB (145 B per segment,
    # 14 MB at 100 k), so the whole read grows by more than 25 MB and peaks above the pieces
    assert whole[1][1] - whole[0][1] > 25 and whole[1][1] > check[1] + 25, (check, whole)


def test_files_are_handed_out_largest_first(tmp_path):
    """Workers get the files by size, largest first (ties in the order given; a file that
    cannot be read counts as empty), and the reports come back in the order given."""
    from orthopost.batch import longest_first
    from tests.batch.faults import order_probe

    sizes = {"a.ngc": 10, "b.ngc": 300, "c.ngc": 20, "d.ngc": 300, "e.ngc": 5000}
    files = []
    for name, size in sizes.items():
        (tmp_path / name).write_text("(" + "x" * (size - 3) + ")\n")
        files.append(str(tmp_path / name))
    files.append(str(tmp_path / "missing.ngc"))
    expected = ["e.ngc", "b.ngc", "d.ngc", "c.ngc", "a.ngc", "missing.ngc"]
    assert [os.path.basename(files[i]) for i in longest_first(files)] == expected
    reports = run_batch(files, BatchOptions(jobs=1, runner=order_probe))
    assert [r["file"] for r in reports] == files
    ran = sorted(reports, key=lambda r: r["t"])
    assert [os.path.basename(r["file"]) for r in ran] == expected


def test_each_file_runs_on_its_workers_one_thread(tmp_path):
    """A batch's files run without the streamed run's stage threads (Options.prefetch 0,
    whatever the options ask; nothing else changed): its parallelism is its workers, one
    thread each (results are unaffected: test_streamed_batch_equals_the_whole_file_run)."""
    from orthopost.batch import _one_thread_per_file
    from tests.batch.faults import order_probe

    for opts in (None, Options(prefetch=2, max_step=0.3), Options(prefetch=0)):
        got = _one_thread_per_file(BatchOptions(options=opts, jobs=3)).options
        assert got.prefetch == 0 and got == dataclasses.replace(opts or Options(), prefetch=0)
    files = [str(tmp_path / f"f{i}.ngc") for i in range(3)]  # the probe does not read them
    for jobs in (1, 2):
        reports = run_batch(files, BatchOptions(jobs=jobs, runner=order_probe))
        assert [r["prefetch"] for r in reports] == [0, 0, 0]


def test_a_worker_leaves_without_teardown_but_flushed(tmp_path, capfd):
    """A worker ends with os._exit once its files are done (the interpreter's teardown of
    numpy and numba is not waited for): its buffered output is flushed first, its atexit
    handlers do not run."""
    from tests.batch.faults import leave_probe

    files = [str(tmp_path / f"f{i}.ngc") for i in range(2)]
    reports = run_batch(files, BatchOptions(jobs=1, runner=leave_probe))
    assert [r["verdict"] for r in reports] == ["pass", "pass"]
    out = capfd.readouterr().out
    assert "[probe f0.ngc]" in out and "[probe f1.ngc]" in out, out
    assert not list(tmp_path.glob("*.atexit"))
