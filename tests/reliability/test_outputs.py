"""Outputs under faults: SIGKILL at random moments, a full disk, writing over an input.

The guarantee (orthopost/outputs/atomic.py, docs/reliability.md): a reader of
an output path sees the previous complete file or the complete new one, never
a partial file; the only debris a killed run can leave is a temporary file
named ``.<output name>.<8 random characters>.tmp`` beside the output.
"""

from __future__ import annotations

import errno
import io
import os
import random
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import orthopost
from orthopost.cli import main
from tests.conftest import SAMPLES
from tests.reliability._util import ORTHOPOST, hsm_program

OUTPUTS = {"program": "out.ngc", "trace": "out.mcap", "report": "out.json", "samples": "out.npz"}
#: atomic.py's temporary name: mkstemp(prefix=".<basename>.", suffix=".tmp"), 8 random characters
# an output's temporary file, or the joint-space program's spooled body (JointProgramWriter)
TMP_RE = re.compile(r"^\.(?P<name>.+?)\.[A-Za-z0-9_]{8}(\.body)?\.tmp$")


def post_args(src: Path, out: Path) -> list[str]:
    return ["post", str(src), "-o", str(out / OUTPUTS["program"]),
            "--trace", str(out / OUTPUTS["trace"]), "--json", str(out / OUTPUTS["report"]),
            "--samples", str(out / OUTPUTS["samples"]), "-q"]


def _first_difference(got, ref) -> str:
    """Where ``got`` first differs from the reference output, for the failure message."""
    if got is None:
        return ""
    i = next((k for k, (a, b) in enumerate(zip(got, ref)) if a != b), min(len(got), len(ref)))
    return (f" (new is {len(ref)} bytes; first difference at byte {i}: "
            f"{got[max(0, i - 40):i + 40]!r} vs {ref[max(0, i - 40):i + 40]!r})")


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.fixture(scope="module")
def kill_setup(tmp_path_factory):
    """Inputs, the previous outputs (program A) and the reference new ones (program B)."""
    root = tmp_path_factory.mktemp("kill")
    src = root / "in"
    src.mkdir()
    prog_a, prog_b = src / "a.ngc", src / "b.ngc"
    prog_a.write_bytes((SAMPLES / "pocket.ngc").read_bytes())
    # large enough that writing its outputs takes a noticeable part of a run (~1-3 s)
    prog_b.write_text(hsm_program(700, seed=3))

    prev = root / "prev"
    prev.mkdir()
    r = subprocess.run([*ORTHOPOST, *post_args(prog_a, prev)], capture_output=True)
    assert r.returncode == 0, r.stderr.decode()
    # the previous outputs carry A's name (a real user re-posts into the same names)
    previous = snapshot(prev)

    # reference run of B, watching the folder to learn when writing starts
    ref = root / "ref"
    ref.mkdir()
    t0 = time.perf_counter()
    p = subprocess.Popen([*ORTHOPOST, *post_args(prog_b, ref)], stderr=subprocess.PIPE)
    first_tmp = None
    while p.poll() is None:
        if first_tmp is None and any(n.endswith(".tmp") for n in os.listdir(ref)):
            first_tmp = time.perf_counter() - t0
        time.sleep(0.002)
    total = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr.read().decode()
    new = snapshot(ref)
    assert set(new) == set(OUTPUTS.values()) == set(previous)
    for name in new:
        assert new[name] != previous[name], name  # A's and B's outputs can be told apart
    return prog_b, previous, new, first_tmp if first_tmp is not None else 0.5 * total, total


@pytest.mark.slow
@pytest.mark.parametrize("sig, trials", [(signal.SIGKILL, 24), (signal.SIGINT, 12)])
def test_signals_at_random_moments_leave_old_or_new_outputs_never_partial(kill_setup, tmp_path,
                                                                          sig, trials):
    """SIGKILL may leave a temporary file (nothing can clean up); SIGINT (Ctrl-C) leaves none."""
    prog_b, previous, new, write_start, total = kill_setup
    rng = random.Random(20261212 + sig)
    mid_write = early = finished_some = 0
    for trial in range(trials):
        out = tmp_path / f"t{trial}"
        out.mkdir()
        had_previous = trial % 3 != 0  # a third of the runs start with no outputs at all
        if had_previous:
            for name, data in previous.items():
                (out / name).write_bytes(data)
        # most kills inside the write phase, some before it (computing), some after the end
        delay = rng.uniform(max(0.0, write_start - 0.3), 1.1 * total)
        if trial == trials - 1:  # and one well after the end: a run that got its outputs out
            delay = 2.0 * total + 1.0  # (on a loaded host every random delay can fall short)
        err = tmp_path / f"t{trial}.stderr"
        with open(err, "wb") as err_file:
            p = subprocess.Popen([*ORTHOPOST, *post_args(prog_b, out)],
                                 stdout=subprocess.DEVNULL, stderr=err_file)
            time.sleep(delay)
            p.send_signal(sig)
            p.wait(timeout=60)
        if sig == signal.SIGINT:  # Ctrl-C: a message and exit 130, never a traceback
            stderr = err.read_text()
            # ... once orthopost's code runs: a signal inside the interpreter's own start-up
            # (importing numpy and the package, ~0.1 s) gets Python's KeyboardInterrupt report
            # (or, earlier still, while the interpreter imports its site module: a fatal
            # init_import_site error); with start-up now ~1 s, kills land there more often
            starting = (stderr.rstrip().endswith("KeyboardInterrupt") and "orthopost/cli" not in
                        stderr and ("<frozen runpy>" in stderr
                                    or "init_import_site: Failed to import the site module" in stderr))
            assert "Traceback" not in stderr or starting, stderr
            # -SIGINT: the signal came during Python's start-up, before any handler existed
            # (1: the fatal init_import_site error of a signal inside the site import)
            site = "init_import_site" in stderr
            assert p.returncode in (0, 130, -signal.SIGINT) or (site and p.returncode == 1), (
                p.returncode, stderr)
            if p.returncode == 130:
                assert "orthopost: interrupted" in stderr
        now = snapshot(out)
        for name in OUTPUTS.values():
            got = now.get(name)
            allowed = [new[name]] + ([previous[name]] if had_previous else [None])
            assert any(got == a for a in allowed), (
                f"trial {trial} (killed after {delay:.2f} s): {name} is "
                f"{'missing' if got is None else f'{len(got)} bytes, neither old nor new'}"
                f"{_first_difference(got, new[name])}")
            finished_some += got == new[name]
        strays = set(now) - set(OUTPUTS.values())
        for name in strays:
            m = TMP_RE.match(name)
            assert m and m.group("name") in OUTPUTS.values(), f"unexpected file {name} after a kill"
        if sig != signal.SIGKILL:
            assert not strays, f"trial {trial}: {sorted(strays)} left after {sig.name}"
        mid_write += bool(strays)
        early += any(now.get(n) != new[n] for n in OUTPUTS.values())
    # the test exercised what it claims: signals came before the end (some output not new yet),
    # SIGKILL at least once in the middle of a write (a temporary file left), and some runs
    # got new outputs out
    assert early >= 1, "every run had finished before its signal"
    assert mid_write >= 1 or sig != signal.SIGKILL, "no SIGKILL landed during a write"
    assert finished_some >= 1


# -- full disk -----------------------------------------------------------------------------

def _reference_outputs(tmp_path, subprocess_run: bool = False) -> dict[str, bytes]:
    """Outputs of an uninterrupted post of pocket.ngc, made the way the test under it runs
    (in this process, or as a subprocess like the CLI test)."""
    ref = tmp_path / "ref"
    ref.mkdir()
    if subprocess_run:
        r = subprocess.run([*ORTHOPOST, *post_args(SAMPLES / "pocket.ngc", ref)], capture_output=True)
        assert r.returncode == 0, r.stderr.decode()
        return snapshot(ref)
    rep = orthopost.post(SAMPLES / "pocket.ngc", ref / OUTPUTS["program"],
                         trace=ref / OUTPUTS["trace"], report=ref / OUTPUTS["report"],
                         samples=ref / OUTPUTS["samples"])
    assert rep.verdict == "pass" and len(rep.written) == 4
    return snapshot(ref)


def _check_full_disk(out: Path, rep_or_diags, refs: dict, previous: dict, stderr: str = ""):
    diags = list(rep_or_diags)
    failed = {Path(d.file).name for d in diags if d.code == "IO005"}
    assert failed, "nothing failed: the disk was not full enough"
    for d in diags:
        if d.code == "IO005":
            assert "No space left on device" in d.message and d.file
    now = snapshot(out)
    for name in OUTPUTS.values():
        got = now.get(name)
        if name in failed:
            assert got == previous.get(name), f"{name}: a failed write changed the file"
        else:
            assert got == refs[name], f"{name} written but not the complete file"
    assert set(now) <= set(OUTPUTS.values()), f"temporary files left: {set(now) - set(OUTPUTS.values())}"


class _Disk:
    """A simulated disk of ``capacity`` bytes shared by every file atomic.py opens."""

    def __init__(self, capacity: int):
        self.free = capacity

    def fdopen(self, fd, mode="rb", *args, **kwargs):
        disk = self

        class Raw(io.FileIO):
            def write(self, b):
                b = memoryview(b).cast("B")
                if len(b) > disk.free:
                    if disk.free == 0:
                        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                    b = b[:disk.free]  # a short write, then ENOSPC on the next call
                n = super().write(b)
                disk.free -= n
                return n

        assert "w" in mode
        return io.BufferedWriter(Raw(fd, "wb"))

    def os_module(self):
        """The ``os`` module as the trace's direct writes see it (``_trace_mcap.os``): its
        ``os.write`` on a descriptor takes the same disk's room (the trace bypasses the
        file object atomic.py opens when it can write through ``O_DIRECT``)."""
        disk = self

        class _Os:
            def __getattr__(self, name):
                return getattr(os, name)

            @staticmethod
            def write(fd, b):
                b = memoryview(b).cast("B")
                if len(b) > disk.free:
                    if disk.free == 0:
                        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                    b = b[:disk.free]
                n = os.write(fd, b)
                disk.free -= n
                return n

        return _Os()

    def install(self, monkeypatch):
        """Every output write on this disk: atomic.py's files and the trace's direct writes."""
        from orthopost.outputs import _trace_mcap, atomic

        monkeypatch.setattr(atomic.os, "fdopen", self.fdopen)
        monkeypatch.setattr(_trace_mcap, "os", self.os_module())


@pytest.mark.parametrize("with_previous", [False, True])
def test_simulated_full_disk_is_io005_exit_2_and_no_partial_file(tmp_path, monkeypatch, with_previous):
    refs = _reference_outputs(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    previous = {}
    if with_previous:
        previous = {n: b"previous " + n.encode() for n in OUTPUTS.values()}
        for n, b in previous.items():
            (out / n).write_bytes(b)
    # room for the report and the program, not for the trace or the samples
    disk = _Disk(len(refs["out.json"]) + len(refs["out.ngc"]) + 1000)
    disk.install(monkeypatch)
    res = CliRunner().invoke(main, post_args(SAMPLES / "pocket.ngc", out)[:-1])
    monkeypatch.undo()
    assert res.exit_code == 2, res.output
    assert "IO005" in res.output and "No space left on device" in res.output
    assert "Traceback" not in res.output
    # and through the library: the same diagnostics, no exception
    _Disk(len(refs["out.json"]) + 1000).install(monkeypatch)
    out2 = tmp_path / "out2"
    out2.mkdir()
    for n, b in previous.items():
        (out2 / n).write_bytes(b)
    rep = orthopost.post(SAMPLES / "pocket.ngc", out2 / OUTPUTS["program"],
                         trace=out2 / OUTPUTS["trace"], report=out2 / OUTPUTS["report"],
                         samples=out2 / OUTPUTS["samples"])
    monkeypatch.undo()
    _check_full_disk(out2, rep.diagnostics, refs, previous)
    assert {Path(p).name for p in rep.written} == {"out.json"}
    _check_full_disk(out, _diags_from_cli(res.output), refs, previous)


def _diags_from_cli(text: str):
    """IO005 lines of the CLI's stderr as light records (file, code, message)."""
    from types import SimpleNamespace

    out = []
    for line in text.splitlines():
        m = re.match(r"^(?P<file>[^:]+): error (?P<code>IO005): (?P<msg>.*)$", line)
        if m:
            out.append(SimpleNamespace(file=m["file"], code=m["code"], message=m["msg"]))
    return out


def _mount_tmpfs(folder: Path, size: int) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                       capture_output=True)
    return r.returncode == 0


@pytest.mark.parametrize("with_previous", [False, True])
def test_real_full_disk_on_a_tiny_tmpfs(tmp_path, with_previous):
    refs = _reference_outputs(tmp_path, subprocess_run=True)
    out = tmp_path / "tiny"
    out.mkdir()
    # whole pages: room for the report and the program, not for the trace
    size = ((len(refs["out.json"]) + len(refs["out.ngc"])) // 4096 + 3) * 4096
    assert size < len(refs["out.mcap"]), "the sample trace is too small for this test"
    if not _mount_tmpfs(out, size):
        pytest.skip("cannot mount a tmpfs here (needs root and mount); "
                    "test_simulated_full_disk_is_io005_exit_2_and_no_partial_file covers ENOSPC")
    try:
        previous = {}
        if with_previous:
            previous = {n: b"previous " + n.encode() for n in OUTPUTS.values()}
            for n, b in previous.items():
                (out / n).write_bytes(b)
        r = subprocess.run([*ORTHOPOST, *post_args(SAMPLES / "pocket.ngc", out)[:-1]],
                           capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr
        _check_full_disk(out, _diags_from_cli(r.stderr), refs, previous)
    finally:
        subprocess.run(["umount", str(out)], check=True)


# -- never over an input -------------------------------------------------------------------

@pytest.mark.parametrize("option", ["-o", "--trace", "--json", "--samples"])
@pytest.mark.parametrize("spelling", ["same", "dotted", "absolute", "symlink", "hardlink"])
def test_post_refuses_to_write_over_its_input_by_any_spelling(tmp_path, monkeypatch, option, spelling):
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "part.ngc"
    data = (SAMPLES / "pocket.ngc").read_bytes()
    src.write_bytes(data)
    target = {"same": "part.ngc", "dotted": "./sub/../part.ngc", "absolute": str(src),
              "symlink": "link.ngc", "hardlink": "hard.ngc"}[spelling]
    (tmp_path / "sub").mkdir()
    if spelling == "symlink":
        os.symlink(src, tmp_path / "link.ngc")
    if spelling == "hardlink":
        os.link(src, tmp_path / "hard.ngc")
    args = ["post", "part.ngc", "-o", "joints.ngc"]
    if option == "-o":
        args = ["post", "part.ngc", "-o", target]
    else:
        args += [option, target]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    assert "IO004" in res.output
    assert src.read_bytes() == data
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_check_reports_refuse_the_input_and_the_machine_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "part.ngc"
    data = (SAMPLES / "pocket.ngc").read_bytes()
    src.write_bytes(data)
    mach = tmp_path / "m.toml"
    mtext = b"[geometry]\nleg_length = 310.0\n"
    mach.write_bytes(mtext)
    for opt in ("--json", "--junit", "--sarif"):
        for target in ("part.ngc", "m.toml"):
            res = CliRunner().invoke(main, ["check", "part.ngc", "--machine", "m.toml", opt, target])
            assert res.exit_code == 2 and "IO004" in res.output, (opt, target, res.output)
    res = CliRunner().invoke(main, ["post", "part.ngc", "--machine", "m.toml", "-o", "m.toml"])
    assert res.exit_code == 2 and "IO004" in res.output
    assert src.read_bytes() == data and mach.read_bytes() == mtext
