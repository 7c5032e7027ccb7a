"""The local pool's fork server: workers forked from one warmed-up process, and its limits."""

import json
import multiprocessing as mp
import os
import subprocess
import sys

from click.testing import CliRunner

from orthopost import batch
from orthopost.batch import THREAD_VARS, BatchOptions, run_batch
from orthopost.cli import main
from tests.batch.faults import fork_probe
from tests.conftest import ROOT, SAMPLES


def _server_pid():
    from multiprocessing import forkserver

    return forkserver._forkserver._forkserver_pid


def test_workers_fork_from_one_warmed_server_that_is_gone_afterwards(tmp_path, monkeypatch):
    """Both workers are children of the same server, which ran the warm-up (its kernels are
    the workers' before they start), has one thread (a fork copies only the forking one)
    and its BLAS / numba pools pinned; it is waited for when the batch returns."""
    for v in THREAD_VARS:
        monkeypatch.delenv(v, raising=False)
    files = [str(tmp_path / f"f{i}.ngc") for i in range(4)]  # the probe does not read them
    reports = run_batch(files, BatchOptions(jobs=2, runner=fork_probe))
    servers = {r["ppid"] for r in reports}
    assert len(servers) == 1 and os.getpid() not in servers, reports
    (server,) = servers
    assert len({r["pid"] for r in reports}) == 2  # two workers
    for r in reports:
        assert r["warmed_by"] == server, r  # the warm-up ran in the server, before the fork
        assert r["parent_threads"] == 1, r
        assert r["parent_env"] == {v: "1" for v in THREAD_VARS}, r
    assert not os.path.exists(f"/proc/{server}")  # stopped and reaped
    assert _server_pid() is None and not batch._OWN_SERVER
    assert not any(v in os.environ for v in THREAD_VARS)


def test_a_fork_server_of_other_code_is_left_alone(tmp_path):
    """A fork server this module did not start (other code of the process, another preload,
    unknown environment) is not used: the workers are spawned by the batch's process, and
    that server is still running afterwards."""
    ctx = mp.get_context("forkserver")
    mp.set_forkserver_preload([])
    proc = ctx.Process(target=os.getpid)
    proc.start()
    proc.join()
    foreign = _server_pid()
    try:
        assert foreign is not None
        reports = run_batch([str(tmp_path / "f.ngc")], BatchOptions(jobs=1, runner=fork_probe))
        assert reports[0]["ppid"] == os.getpid()  # spawned
        assert reports[0]["warmed_by"] is None
        assert _server_pid() == foreign and os.path.exists(f"/proc/{foreign}")
    finally:
        from multiprocessing import forkserver

        forkserver._forkserver._stop()


def test_the_cli_leaves_no_server_behind(tmp_path):
    """The CLI starts the server before it reads the machine file; a bad machine file (exit
    2 before any file) and a normal run both end with the server stopped."""
    bad = tmp_path / "m.toml"
    bad.write_text("[geometry]\nleg_length = -3.0\n")
    res = CliRunner().invoke(main, ["batch", str(SAMPLES / "pocket.ngc"), "--machine", str(bad)])
    assert res.exit_code == 2
    assert _server_pid() is None and not batch._OWN_SERVER
    res = CliRunner().invoke(main, ["batch", str(SAMPLES / "pocket.ngc"), "-j", "1"])
    assert res.exit_code == 0, res.output
    assert _server_pid() is None and not batch._OWN_SERVER


def _import_server_module(env_value):
    env = {k: v for k, v in os.environ.items() if k != "ORTHOPOST_BATCH_SERVER"}
    if env_value is not None:
        env["ORTHOPOST_BATCH_SERVER"] = env_value
    code = ("import sys, orthopost._batch_server\n"
            "print(sorted(m for m in ('orthopost', 'numba') if m in sys.modules))")
    got = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    return got.returncode, got.stdout.strip()


def test_the_server_module_is_inert_outside_the_server():
    """Imported without the server's mark it loads nothing (no numba) and exits normally."""
    code, out = _import_server_module(None)
    assert code == 0 and out == "['orthopost']"


def test_a_server_that_finds_another_orthopost_package_ends_and_the_pool_spawns(tmp_path,
                                                                                monkeypatch):
    """A server whose ``import orthopost`` finds another package than the parent's (its
    sys.path starts with its working folder) ends at once, warming nothing; a batch whose
    server does that spawns its workers instead, and its files are run as usual."""
    from orthopost._batch_server import WRONG_PACKAGE

    spec = json.dumps({"package": str(tmp_path / "elsewhere" / "orthopost"), "post": False})
    code, out = _import_server_module(spec)
    assert code == WRONG_PACKAGE and out == ""
    monkeypatch.setattr(batch, "__file__", str(tmp_path / "elsewhere" / "orthopost" / "batch.py"))
    files = [str(SAMPLES / "pocket.ngc"), str(tmp_path / "f.ngc")]
    reports = run_batch(files, BatchOptions(jobs=2, runner=fork_probe))
    assert [r["ppid"] for r in reports] == [os.getpid()] * 2  # spawned
    assert _server_pid() is None and not batch._OWN_SERVER


def test_a_server_that_does_not_answer_in_time_is_killed_and_the_pool_spawns(tmp_path,
                                                                             monkeypatch):
    """The first worker's start waits for the server's start-up at most STARTUP_LIMIT (as a
    spawned worker's start-up is bounded); a server not ready by then (here: 0.05 s, less
    than an interpreter with numpy takes) is killed, and the workers are spawned."""
    monkeypatch.setattr(batch, "STARTUP_LIMIT", 0.05)
    files = [str(SAMPLES / "pocket.ngc"), str(tmp_path / "f.ngc")]
    reports = run_batch(files, BatchOptions(jobs=2, runner=fork_probe))
    assert [r["ppid"] for r in reports] == [os.getpid()] * 2  # spawned
    assert [r["warmed_by"] for r in reports] == [None, None]
    assert _server_pid() is None and not batch._OWN_SERVER
