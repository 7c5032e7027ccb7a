"""Options and helpers shared by the subcommands."""

from __future__ import annotations

import logging
import sys

import click

__all__ = ["machine_option", "verbosity_options", "load_machine_or_exit", "print_diagnostics",
           "write_or_exit", "EXIT_OK", "EXIT_FAIL", "EXIT_INPUT"]

EXIT_OK, EXIT_FAIL, EXIT_INPUT = 0, 1, 2

machine_option = click.option(
    "--machine", "machine_file", type=click.Path(dir_okay=False), default=None,
    help="Machine file (TOML) overlaying the embedded default 'orthoglide'.")


def verbosity_options(f):
    """-v / -q mapped to logging on stderr (stdout is kept for data)."""

    def set_level(ctx, param, value):
        if value:
            base = ctx.meta.get("orthopost.verbosity", 0)
            ctx.meta["orthopost.verbosity"] = base + (value if param.name == "verbose" else -value)
            level = {-2: logging.ERROR, -1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(
                max(-2, min(2, ctx.meta["orthopost.verbosity"])), logging.DEBUG)
            logging.basicConfig(stream=sys.stderr, level=level, format="orthopost: %(message)s")
        return value

    f = click.option("-v", "--verbose", count=True, expose_value=False, callback=set_level,
                     help="More messages on stderr (repeat for more).")(f)
    f = click.option("-q", "--quiet", count=True, expose_value=False, callback=set_level,
                     help="Fewer messages on stderr: errors only.")(f)
    return f


def quiet(ctx: click.Context | None = None) -> bool:
    ctx = ctx or click.get_current_context()
    return ctx.meta.get("orthopost.verbosity", 0) < 0


def print_diagnostics(diagnostics, *, min_severity=0) -> None:
    """Compiler-style lines on stderr (``file:line:col: error CODE: message``)."""
    q = quiet()
    for d in diagnostics:
        if d.severity >= min_severity and (not q or d.severity >= 2):
            click.echo(d.format(), err=True)


def load_machine_or_exit(path):
    """Load the machine (default when ``path`` is None); on errors print them and exit 2."""
    from ..machine import load_machine

    machine, diags = load_machine(path)
    print_diagnostics(diags)
    if machine is None:
        raise SystemExit(EXIT_INPUT)
    return machine


def write_or_exit(path, job) -> None:
    """Run ``job(path)`` (an atomic write); a refused or failed write is printed as its
    diagnostic (IO004 / IO005) and ends the command with exit code 2."""
    from ..outputs import write_guarded

    found = write_guarded(path, job)
    print_diagnostics(found)
    if any(d.severity >= 2 for d in found):
        raise SystemExit(EXIT_INPUT)
