"""``orthopost machine show``: print the machine with units and provenance."""

from __future__ import annotations

import json

import click

from ._options import load_machine_or_exit, machine_option, verbosity_options


@click.group("machine")
def command():
    """Inspect machine files."""


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, str):
        return json.dumps(value)
    return str(value).lower() if isinstance(value, bool) else str(value)


@command.command("show")
@machine_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON (internal units) instead of text.")
@verbosity_options
def show(machine_file, as_json):
    """Print every machine parameter with its unit and provenance.

    \b
    Examples:
      orthopost machine show
      orthopost machine show --machine samples/machines/orthoglide.toml --json
    """
    m = load_machine_or_exit(machine_file)
    if as_json:
        out = {"name": m.name, "description": m.description, "source": m.source, "sha256": m.sha256}
        for section, key, value, meta in m.iter_parameters():
            out.setdefault(section, {})[key] = {"value": value, "unit": meta["unit"],
                                                "provenance": meta["provenance"]}
        click.echo(json.dumps(out, indent=2))
        return
    click.echo(f"machine {m.name!r}: {m.description}")
    click.echo(f"  source {m.source}  sha256 {m.sha256}")
    current = None
    for section, key, value, meta in m.iter_parameters():
        if section != current:
            click.echo(f"[{section}]")
            current = section
        unit = f" {meta['unit']}" if meta["unit"] else ""
        click.echo(f"  {key:<24} = {_fmt(value)}{unit}    # {meta['doc']} [{meta['provenance']}]")
