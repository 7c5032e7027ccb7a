"""``orthopost plot``: pictures (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

import click

from ._options import (EXIT_INPUT, load_machine_or_exit, machine_option, print_diagnostics,
                       verbosity_options, write_or_exit)
from .workspace import psi_bounds_option

__all__ = ["command"]


def _floats(ctx, param, value):
    if value is None:
        return None
    try:
        out = tuple(float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected comma-separated numbers, got {value!r}") from None
    if not out or len(out) > 8:
        raise click.BadParameter("give 1 to 8 slice heights")
    return out


@click.group("plot")
def command():
    """Pictures of the machine and of programs."""


@command.command("workspace")
@machine_option
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="PNG file to write.")
@click.option("--program", type=click.Path(dir_okay=False, exists=False), default=None,
              help="NC program whose path is drawn over the maps.")
@click.option("--slices", callback=_floats, default=None, metavar="Z1,Z2,...",
              help="Heights z in K (mm) of the slices (default: the prescribed cube's bottom, middle, top).")
@psi_bounds_option
@click.option("--kappa-max", type=click.FloatRange(min=1.0), default=None,
              help="Condition number limit (default: the machine file's).")
@click.option("--resolution", type=click.FloatRange(min=0.25), default=2.0, show_default=True,
              help="Map grid step, mm.")
@click.option("--dpi", type=click.IntRange(30, 600), default=100, show_default=True)
@verbosity_options
def workspace(machine_file, output, program, slices, psi_bounds, kappa_max, resolution, dpi):
    """Slices of the psi and kappa maps with the prescribed cube (and a program's path).

    \b
    Examples:
      orthopost plot workspace -o maps.png
      orthopost plot workspace -o maps.png --program samples/programs/pocket.ngc --slices -60,-27,10
    """
    try:
        import matplotlib  # noqa: F401
    except ModuleNotFoundError:
        click.echo("orthopost plot needs matplotlib: pip install 'orthopost[plot]'", err=True)
        raise SystemExit(EXIT_INPUT) from None
    from ..geometry.plot import slice_maps, workspace_png
    from ..outputs.atomic import atomic_write

    machine = load_machine_or_exit(machine_file)
    path_k = None
    if program is not None:
        path_k = _program_path(program, machine)
    maps = slice_maps(machine, slices, resolution, psi_bounds, kappa_max)
    png = workspace_png(machine, maps, path_k, psi_bounds, kappa_max, dpi=dpi)
    write_or_exit(output, lambda p: atomic_write(p, png, inputs=[machine_file, program]))
    click.echo(f"wrote {output}", err=True)


def _program_path(program, machine):
    """The program's samples in K (interpreter, densify; no kinematics needed)."""
    from ..densify import densify
    from ..diagnostics import has_errors
    from ..gcode import GcodeOptions, read_program

    toolpath = read_program(program, GcodeOptions())
    print_diagnostics(toolpath.diagnostics)
    if has_errors(toolpath.diagnostics) and not len(toolpath):
        raise SystemExit(EXIT_INPUT)
    samples = densify(toolpath)
    return machine.machine_to_kinematic(samples.p)
