"""The console script's entry point (``orthopost``, ``python -m orthopost``).

It exists so that a Ctrl-C while the command-line interface is still being imported (click,
the command table: a few tenths of a second) ends the way a Ctrl-C anywhere later does, with
one line on stderr and exit code 130, instead of Python's traceback. Only the interpreter's
own start-up and ``import orthopost`` (numpy and the machine model), before this module
runs, are outside it (docs/reliability.md).
"""
from __future__ import annotations

import sys

#: What an interrupted command prints (stderr) before it exits with code 130.
INTERRUPTED = "orthopost: interrupted; no output was changed by the unfinished step"


def main() -> None:
    """Import the click group and run it; Ctrl-C during the import exits 130."""
    try:
        from .cli import main as cli
    except KeyboardInterrupt:
        sys.stderr.write(INTERRUPTED + "\n")
        raise SystemExit(130) from None
    cli()
