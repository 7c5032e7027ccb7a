"""The ``orthopost`` command line (click).  One module per subcommand; shared
options in :mod:`orthopost.cli._options`.  Heavy imports happen inside commands."""

from __future__ import annotations

import importlib

import click

from .._version import __version__

#: subcommand name -> module (each module defines ``command``, a click command or group)
COMMANDS = {
    "check": "check",
    "post": "post",
    "machine": "machine",
    "toolpath": "toolpath",
    "trace": "trace",
    "workspace": "workspace",
    "plot": "plot",
    "batch": "batch",
}

EPILOG = """\b
Examples:
  orthopost check samples/programs/pocket.ngc
  orthopost post samples/programs/pocket.ngc -o pocket-joints.ngc --trace pocket.mcap
  orthopost machine show --machine samples/machines/orthoglide.toml
"""


class _Group(click.Group):
    """Loads subcommand modules lazily, and only those that exist."""

    def list_commands(self, ctx):
        return [n for n in COMMANDS if self._load(n) is not None]

    def get_command(self, ctx, name):
        return self._load(name)

    def invoke(self, ctx):
        """Run the subcommand; Ctrl-C (SIGINT) ends it with a one-line message and exit 130,
        never a traceback.  Every output is atomic, so an interrupted run leaves the old
        outputs as they were (docs/reliability.md)."""
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            from .._entry import INTERRUPTED
            click.echo(INTERRUPTED, err=True)
            ctx.exit(130)

    @staticmethod
    def _load(name):
        if name not in COMMANDS:
            return None
        try:
            mod = importlib.import_module(f"{__name__}.{COMMANDS[name]}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{COMMANDS[name]}":
                return None
            raise
        return mod.command


@click.group(cls=_Group, epilog=EPILOG, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="orthopost")
def main():
    """Validate and post-process G-code for the Orthoglide parallel kinematic machine.

    Exit codes: 0 all checks pass, 1 a check failed, 2 bad input or usage,
    130 interrupted (Ctrl-C).
    """
    _one_blas_thread()


def _one_blas_thread() -> None:
    """Keep numpy's BLAS on one thread for the command's life.

    The stages multiply tall (n, 3) arrays by 3x3 matrices; OpenBLAS splits such a product
    over its threads, which on a busy 2-core host measured 170 ms against 1.5 ms on one
    thread (docs/performance.md).  Our own parallel work runs on numba's threads.  The
    environment (``OPENBLAS_NUM_THREADS`` and the like) cannot do this here: numpy has
    loaded BLAS before the CLI runs; threadpoolctl sets the live limit (~2 ms).
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")
