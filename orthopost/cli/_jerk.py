"""``--jerk-limit/--no-jerk-limit``, shared by ``check`` and ``post`` (the jerk-limited time law)."""

from __future__ import annotations

import click

jerk_option = click.option(
    "--jerk-limit/--no-jerk-limit", default=False, show_default=True,
    help="Also limit jerk: safe keeps every actuator within its jerk limit, programmed models a "
         "controller with the machine's Cartesian jerk limit (AV003 where an actuator exceeds its "
         "own). Slower plans; safe and programmed laws only.")


def apply_jerk(options, feed_mode: str, jerk_limit: bool):
    """``options`` with ``jerk`` set; a usage error (exit 2) for a law without a jerk limit."""
    if not jerk_limit:
        return options
    from dataclasses import replace

    from ..timing import JERK_MODES

    if feed_mode not in JERK_MODES:
        raise click.UsageError(f"--jerk-limit needs --feed-mode {' or '.join(JERK_MODES)}")
    return replace(options, jerk=True)
