"""Atomic output files: a reader sees the old file or the whole new one, never half.

Every output of orthopost (report, joint-space program, trace) is written
through :func:`atomic_write` or :func:`atomic_open`:

1. refuse if the target is one of the run's input files (same file on disk,
   compared with :func:`os.path.samefile`, so a different spelling of the path
   or a hard link is caught too);
2. write a temporary file in the target's own folder (so the final rename
   never crosses file systems);
3. flush and ``fsync`` it, then :func:`os.replace` it over the target (atomic
   on POSIX and Windows), then ``fsync`` the folder where the OS allows;
4. on any exception, delete the temporary file and leave the target as it was.

The temporary file is named ``.<target name>.<8 random characters>.tmp`` (``mkstemp``).
A process killed where no cleanup can run (SIGKILL, power loss) may leave one behind,
beside an untouched target: orthopost never reads or reuses it, and it is safe to delete
(docs/reliability.md).

Refusals are :class:`OutputRefused` (an ``OSError`` carrying the diagnostic
code ``IO004``) so the CLI can turn them into a diagnostic and exit code 2.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import BinaryIO

__all__ = ["OutputRefused", "atomic_open", "atomic_write", "check_not_input"]

PathLike = str | os.PathLike


class OutputRefused(OSError):
    """The output path is an input of the same run (diagnostic code ``IO004``)."""

    code = "IO004"


def _same_file(a: PathLike, b: PathLike) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (or cannot be stat'ed): not the same file
        return False


def check_not_input(path: PathLike, inputs: Iterable[PathLike | None] = ()) -> None:
    """Raise :class:`OutputRefused` if ``path`` names the same file as one of ``inputs``.

    ``None`` entries and pseudo-paths such as ``"-"`` or ``"<stdin>"`` are ignored.
    """
    for src in inputs:
        if src is None or str(src) in ("-", "<stdin>", ""):
            continue
        if _same_file(path, src) or os.path.abspath(path) == os.path.abspath(src):
            raise OutputRefused(f"refusing to write {os.fspath(path)!s}: it is an input file ({os.fspath(src)!s})")


@contextlib.contextmanager
def atomic_open(path: PathLike, *, inputs: Iterable[PathLike | None] = ()) -> Iterator[BinaryIO]:
    """Context manager yielding a binary file that replaces ``path`` on success.

    >>> with atomic_open("out.bin") as f:   # doctest: +SKIP
    ...     f.write(b"data")

    If the block raises, the temporary file is removed and ``path`` is untouched.
    """
    path = os.fspath(path)
    check_not_input(path, inputs)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        # keep the usual permissions of a new file (mkstemp makes it 0600)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)


def _umask() -> int:
    # reading the umask means setting it; done under a lock so that threads
    # writing outputs at the same time never see the temporary value
    with _UMASK_LOCK:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


_UMASK_LOCK = threading.Lock()


def _fsync_folder(folder: str) -> None:
    # makes the rename itself durable; not possible on every OS / file system
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write(path: PathLike, data: bytes | Callable[[BinaryIO], object], *,
                 inputs: Iterable[PathLike | None] = ()) -> None:
    """Write ``data`` (bytes, or a function called with the open binary file) to ``path`` atomically.

    Parameters
    ----------
    path : path of the output file
    data : bytes, or ``write_fn(f)`` that writes into the binary file ``f``
    inputs : paths of the run's input files; writing over one of them raises
        :class:`OutputRefused` before anything is written
    """
    with atomic_open(path, inputs=inputs) as f:
        if callable(data):
            data(f)
        else:
            f.write(data)
