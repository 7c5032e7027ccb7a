"""``--fixture`` / ``--stock`` options and their check, for the commands that run programs.

Usage in a command (``check``, ``post``)::

    @fixture_options
    def command(..., fixtures, ...):
        meshes = load_fixtures_or_exit(fixtures)     # before the programs run
        ...
        diags = fixture_diagnostics(result, meshes)  # per program, after pipeline.run

``fixtures`` is a tuple of :class:`FixtureSpec` built from the repeated
``--fixture`` / ``--stock`` options and the shared placement options.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import click

from ._options import EXIT_INPUT, print_diagnostics

__all__ = ["FixtureSpec", "fixture_options", "load_fixtures_or_exit", "fixture_diagnostics"]


@dataclass(frozen=True)
class FixtureSpec:
    path: str
    role: str  # "fixture" or "stock"
    units: str
    rotate_z: float
    offset: tuple[float, float, float]


def _offset(ctx, param, value):
    if value is None:
        return (0.0, 0.0, 0.0)
    try:
        out = tuple(float(v) for v in value.split(","))
    except ValueError:
        out = ()
    if len(out) != 3:
        raise click.BadParameter(f"expected X,Y,Z in mm, got {value!r}")
    return out


def fixture_options(f):
    """Adds --fixture, --stock, --fixture-units, --fixture-rotate, --fixture-offset; passes ``fixtures``."""
    from ..geometry.fixture import UNITS

    def build(fn):
        def wrapper(*args, fixture_files=(), stock_files=(), fixture_units="mm", fixture_rotate=0.0,
                    fixture_offset=(0.0, 0.0, 0.0), **kwargs):
            specs = [FixtureSpec(p, "fixture", fixture_units, fixture_rotate, fixture_offset) for p in fixture_files]
            specs += [FixtureSpec(p, "stock", fixture_units, fixture_rotate, fixture_offset) for p in stock_files]
            return fn(*args, fixtures=tuple(specs), **kwargs)

        # keeps the options of decorators applied below this one (click's __click_params__)
        return functools.update_wrapper(wrapper, fn)

    g = build(f)
    g = click.option("--fixture-offset", callback=_offset, default=None, metavar="X,Y,Z",
                     help="Where the mesh files' origin goes, machine coordinates, mm.")(g)
    g = click.option("--fixture-rotate", type=float, default=0.0, metavar="DEG",
                     help="Rotation of the mesh files about machine +Z, degrees (before the offset).")(g)
    g = click.option("--fixture-units", type=click.Choice(sorted(UNITS)), default="mm", show_default=True,
                     help="Length unit of the mesh files.")(g)
    g = click.option("--stock", "stock_files", multiple=True, type=click.Path(dir_okay=False),
                     help="Stock mesh: the bars and carriages must not touch it (the tool cuts it).")(g)
    g = click.option("--fixture", "fixture_files", multiple=True, type=click.Path(dir_okay=False),
                     help="Fixture mesh (STL, PLY, OBJ, GLB): no bar, carriage or tool may touch it.")(g)
    return g


def load_fixtures_or_exit(specs):
    """Read every mesh; print its diagnostics; exit 2 when one cannot be used."""
    from ..diagnostics import has_errors
    from ..geometry.fixture import load_fixture

    out, bad = [], False
    for s in specs:
        fx, diags = load_fixture(s.path, units=s.units, rotate_z=s.rotate_z, offset=s.offset, role=s.role)
        print_diagnostics(diags)
        bad |= has_errors(diags) or fx is None
        if fx is not None:
            out.append(fx)
    if bad:
        raise SystemExit(EXIT_INPUT)
    return tuple(out)


def fixture_diagnostics(result, fixtures) -> list:
    """CL001 diagnostics of one pipeline result against every fixture / stock mesh."""
    from ..geometry.interference import interference

    diags = []
    for fx in fixtures:
        diags.extend(interference(result.toolpath, result.samples, result.joints, result.machine, fx))
    return diags
