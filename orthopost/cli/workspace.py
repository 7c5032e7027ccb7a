"""``orthopost workspace``: the machine's reachable and well-conditioned workspace as meshes."""

from __future__ import annotations

from pathlib import Path

import click

from ._options import EXIT_INPUT, load_machine_or_exit, machine_option, verbosity_options, write_or_exit

__all__ = ["command", "psi_bounds_option", "parse_psi_bounds", "MAX_NODES", "check_resolution"]

#: Largest workspace grid (nodes): ~70 bytes a node while sampling, so ~0.6 GB.
MAX_NODES = 8_000_000

FORMATS = {".stl": "stl", ".ply": "ply", ".glb": "glb", ".obj": "obj", ".off": "off"}


def parse_psi_bounds(ctx, param, value):
    """Click callback: ``"0.5,2"`` -> (0.5, 2.0), or None."""
    if value is None:
        return None
    try:
        lo, hi = (float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected two numbers 'LOW,HIGH', got {value!r}") from None
    if not (0 < lo < hi) or hi == float("inf"):
        raise click.BadParameter(f"need 0 < LOW < HIGH (finite), got {value!r}")
    return lo, hi


psi_bounds_option = click.option(
    "--psi-bounds", callback=parse_psi_bounds, default=None, metavar="LOW,HIGH",
    help="Velocity transmission factor bounds (default: the machine file's limits).")


def check_resolution(machine, resolution: float) -> None:
    """Raise click.BadParameter when the grid would exceed :data:`MAX_NODES`."""
    import numpy as np

    from ..geometry.workspace import grid_bounds

    _, shape = grid_bounds(machine, resolution)
    n = int(np.prod(shape))
    if n > MAX_NODES:
        span = max(shape) * resolution
        least = span / (MAX_NODES ** (1 / 3) - 1)
        raise click.BadParameter(f"{resolution:g} mm needs {n:,} grid nodes (limit {MAX_NODES:,}); "
                                 f"use {least:.2f} mm or more", param_hint="--resolution")


def _targets(output: Path, kind: str) -> list[tuple[Path, tuple[str, ...]]]:
    """Files to write and the meshes each holds."""
    names = ("reachable", "conditioned") if kind == "both" else (kind,)
    if output.suffix.lower() == ".glb" or len(names) == 1:
        return [(output, names)]
    return [(output.with_name(f"{output.stem}-{n}{output.suffix}"), (n,)) for n in names]


@click.command("workspace")
@machine_option
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Mesh file: .stl, .ply, .obj, .off (mm) or .glb (metres, glTF's unit).")
@psi_bounds_option
@click.option("--kappa-max", type=click.FloatRange(min=1.0), default=None,
              help="Condition number limit (default: the machine file's).")
@click.option("--resolution", type=click.FloatRange(min=0.1), default=None,
              help="Grid spacing, mm (default 4).")
@click.option("--kind", type=click.Choice(["both", "reachable", "conditioned"]), default="both",
              show_default=True, help="Which workspace to write.")
@click.option("--frame", type=click.Choice(["machine", "kinematic"]), default="machine", show_default=True,
              help="Coordinates of the mesh: G-code machine frame or the kinematic frame K.")
@verbosity_options
def command(machine_file, output, psi_bounds, kappa_max, resolution, kind, frame):
    """Write the reachable and the well-conditioned workspace as watertight meshes.

    Reachable: every leg within its inverse-kinematics domain and its stroke.
    Conditioned: reachable, every psi within the bounds and kappa within its
    limit.  With two meshes and a single-mesh format, OUT-reachable.EXT and
    OUT-conditioned.EXT are written; a .glb holds both as named nodes.
    Volume and bounding box of each mesh go to standard output.

    \b
    Examples:
      orthopost workspace -o ws.glb
      orthopost workspace -o cond.stl --kind conditioned --psi-bounds 0.6,1.8 --resolution 3
    """
    import numpy as np

    try:
        import scipy  # noqa: F401
        import skimage  # noqa: F401
    except ModuleNotFoundError as exc:
        click.echo(f"orthopost workspace needs {exc.name}: pip install 'orthopost[geometry]'", err=True)
        raise SystemExit(EXIT_INPUT) from None
    from ..geometry.workspace import DEFAULT_RESOLUTION, kinematic_to_machine_matrix, workspace_meshes
    from ..outputs.atomic import atomic_write

    out = Path(output)
    if out.suffix.lower() not in FORMATS:
        raise click.BadParameter(f"unknown mesh format {out.suffix!r} (use {', '.join(FORMATS)})",
                                 param_hint="--output")
    machine = load_machine_or_exit(machine_file)
    resolution = DEFAULT_RESOLUTION if resolution is None else resolution
    check_resolution(machine, resolution)
    env = workspace_meshes(machine, resolution, psi_bounds, kappa_max)
    T = kinematic_to_machine_matrix(machine) if frame == "machine" else np.eye(4)
    meshes = {}
    for name in ("reachable", "conditioned"):
        mesh = getattr(env, name).copy()
        mesh.apply_transform(T)
        meshes[name] = mesh
    lo, hi = env.field.psi_bounds
    click.echo(f"# frame {frame}, resolution {resolution:g} mm, psi in [{lo:g}, {hi:g}], "
               f"kappa <= {env.field.kappa_max:g}")
    click.echo("workspace\tvolume_cm3\twatertight\ttriangles\tmin_x\tmin_y\tmin_z\tmax_x\tmax_y\tmax_z")
    for name, mesh in meshes.items():
        if not len(mesh.faces):
            click.echo(f"{name}\t0\t-\t0" + "\t-" * 6)
            continue
        b = mesh.bounds
        click.echo(f"{name}\t{mesh.volume / 1e3:.1f}\t{str(mesh.is_watertight).lower()}\t{len(mesh.faces)}\t"
                   + "\t".join(f"{v:.2f}" for v in (*b[0], *b[1])))
    for path, names in _targets(out, kind):
        data = _export(path, [(n, meshes[n]) for n in names])
        write_or_exit(path, lambda p, data=data: atomic_write(p, data, inputs=[machine_file]))
        click.echo(f"wrote {path} ({', '.join(names)})", err=True)


def _export(path: Path, named) -> bytes:
    import numpy as np
    import trimesh

    ext = path.suffix.lower()
    if ext == ".glb":
        scene = trimesh.Scene()
        colors = {"reachable": (90, 160, 230, 90), "conditioned": (60, 200, 90, 160)}
        for name, mesh in named:
            m = mesh.copy()
            m.apply_scale(0.001)  # glTF is in metres
            m.visual.face_colors = colors[name]
            scene.add_geometry(m, node_name=name, geom_name=name)
        return scene.export(file_type="glb")
    (name, mesh), = named
    data = mesh.export(file_type=FORMATS[ext])
    return data.encode() if isinstance(data, str) else bytes(np.asarray(data) if not isinstance(data, bytes) else data)
