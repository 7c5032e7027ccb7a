"""The console script's entry point (``orthopost``, ``python -m orthopost``).

It exists so that a Ctrl-C while the command-line interface is still being imported (click,
the command table: a few tenths of a second) ends the way a Ctrl-C anywhere later does, with
one line on stderr and exit code 130, instead of Python's traceback. Only the interpreter's
own start-up and ``import orthopost`` (numpy and the machine model), before this module
runs, are outside it (docs/reliability.md).

It also ends the process without the interpreter's teardown once the command has finished
(:func:`finish`): the shutdown steps that matter run as in a normal exit, then
``os._exit``.  The teardown itself (freeing every module's objects, with numba's typing
and target contexts among them, under repeated garbage collections) measured 0.3-0.6 s
of every command's wall time, for nothing the command's results depend on.

Before anything else it sets glibc's allocator up for the streamed runs' churn of
chunk-sized arrays (:func:`orthopost._stream_exec.keep_heap`: one heap, no mmap per
array, no automatic trim), before any thread has started.
"""
from __future__ import annotations

import sys

#: What an interrupted command prints (stderr) before it exits with code 130.
INTERRUPTED = "orthopost: interrupted; no output was changed by the unfinished step"


def main() -> None:
    """Import the click group and run it; Ctrl-C during the import exits 130."""
    try:
        from ._stream_exec import keep_heap

        keep_heap()
        from .cli import main as cli
    except KeyboardInterrupt:
        sys.stderr.write(INTERRUPTED + "\n")
        raise SystemExit(130) from None
    try:
        cli()
    except SystemExit as exc:
        finish(exc.code)
    finish(0)


def finish(code) -> None:
    """End the process with ``code`` (a ``SystemExit`` code) the way Python's own exit
    would, minus the interpreter's teardown.

    In the order of ``Py_FinalizeEx``: wait for the threads that are not daemons (the
    thread pools' ``atexit`` hooks let their idle workers end first), run the ``atexit``
    functions (logging's flush, coverage, ...), flush stdout and stderr; then
    ``os._exit``.  A ``str`` code is printed to stderr with status 1, as Python does.
    Every output file is closed and renamed by then (the writers are atomic).
    """
    import atexit
    import os
    import threading

    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code
    else:
        sys.stderr.write(f"{code}\n")
        status = 1
    try:
        threading._shutdown()  # what the interpreter's shutdown does first
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):  # closed, or a broken pipe
                pass
        os._exit(status % 256)
