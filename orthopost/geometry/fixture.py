"""Fixture and stock meshes: reading, units and placement.

A fixture (vise, clamps, table) or stock is a triangle mesh in a CAD file
(STL, PLY, OBJ, GLB/glTF, OFF: whatever trimesh reads).  Mesh files carry no
unit, so the user states it; the part is then placed in **machine
coordinates** (the frame of the G-code with its work offsets applied, like the
Toolpath): rotated about the machine Z axis, then translated.

Array form: :attr:`Fixture.triangles` is ``(m, 3, 3)`` float64, mm, machine
frame (triangle, corner, xyz), read-only.

The role decides what is checked against it (:mod:`.interference`): a
``"fixture"`` must touch nothing, a ``"stock"`` is cut by the tool, so only
the bars and the carriages are checked against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..diagnostics import Diagnostic, make

__all__ = ["UNITS", "ROLES", "Fixture", "place", "fixture_from_triangles", "load_fixture"]

#: Mesh file units -> mm.
UNITS: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "inch": 25.4}

#: What a mesh is: checked against every body, or against all but the tool.
ROLES = ("fixture", "stock")


@dataclass(frozen=True)
class Fixture:
    """A placed fixture or stock mesh.

    Attributes
    ----------
    name : str, file name (for messages)
    triangles : (m, 3, 3) float64, mm, machine coordinates
    watertight : bool, the mesh is closed (depths inside it are meaningful)
    role : ``"fixture"`` or ``"stock"``
    """

    name: str
    triangles: np.ndarray
    watertight: bool
    role: str = "fixture"

    def __post_init__(self):
        if self.triangles.ndim != 3 or self.triangles.shape[1:] != (3, 3):
            raise ValueError(f"triangles must be (m, 3, 3), got {self.triangles.shape}")
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {self.role!r}")
        self.triangles.setflags(write=False)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64, mm, machine frame: lower and upper corner."""
        v = self.triangles.reshape(-1, 3)
        return np.stack((v.min(axis=0), v.max(axis=0)))

    def in_kinematic_frame(self, machine) -> np.ndarray:
        """(m, 3, 3) float64, mm: the triangles mapped into K."""
        return machine.machine_to_kinematic(self.triangles.reshape(-1, 3)).reshape(-1, 3, 3)


def place(vertices, scale: float = 1.0, rotate_z: float = 0.0, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Scale, rotate about +Z (degrees, counter-clockwise) and translate points (n, 3) -> (n, 3) mm."""
    v = np.asarray(vertices, dtype=np.float64) * float(scale)
    c, s = math.cos(math.radians(rotate_z)), math.sin(math.radians(rotate_z))
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return v @ rz.T + np.asarray(offset, dtype=np.float64)


def fixture_from_triangles(triangles, name: str = "<fixture>", role: str = "fixture",
                           watertight: bool | None = None) -> Fixture:
    """A :class:`Fixture` from (m, 3, 3) triangles already in machine coordinates (mm)."""
    tri = np.array(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if watertight is None:
        import trimesh

        watertight = bool(trimesh.Trimesh(**trimesh.triangles.to_kwargs(tri)).is_watertight)
    return Fixture(name, tri, watertight, role)


def load_fixture(path, *, units: str = "mm", rotate_z: float = 0.0, offset=(0.0, 0.0, 0.0),
                 role: str = "fixture") -> tuple[Fixture | None, list[Diagnostic]]:
    """Read a mesh file and place it in machine coordinates.

    Parameters
    ----------
    path : path-like, mesh file (STL, PLY, OBJ, GLB, OFF)
    units : str, key of :data:`UNITS`, the file's length unit
    rotate_z : float, degrees about machine +Z (applied first, about the file's origin)
    offset : (3,) float, mm, where the file's origin goes in machine coordinates
    role : ``"fixture"`` or ``"stock"``

    Returns
    -------
    fixture : Fixture or None (None when the file cannot be used)
    diagnostics : CL002 when unreadable or empty, CL003 when not watertight
    """
    import trimesh

    if units not in UNITS:
        raise ValueError(f"units must be one of {sorted(UNITS)}, got {units!r}")
    name = str(path)
    try:
        mesh = trimesh.load(Path(path), force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a bad file: all are user input
        return None, [make("CL002", f"cannot read {Path(path).name} as a mesh: {exc}", file=name)]
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0:
        return None, [make("CL002", f"{Path(path).name} holds no triangles", file=name)]
    diags = []
    watertight = bool(mesh.is_watertight)
    if not watertight:
        diags.append(make("CL003", f"{Path(path).name} is not watertight: it is checked as a thin shell "
                                   "(a body touching its surface is a contact; a body wholly inside it is not seen)",
                          file=name))
    verts = place(mesh.vertices, UNITS[units], rotate_z, offset)
    tri = verts[np.asarray(mesh.faces)]
    return Fixture(name, tri, watertight, role), diags
