"""The machine model: every parameter of an Orthoglide, with its unit and provenance.

Units are the package's internal ones throughout: mm, s, N, MPa (= N/mm²),
N·mm for torques, rad for angles (machine files give angles in degrees; the
loader converts them once).

Each field's ``metadata`` carries what the loader, ``orthopost machine show``
and ``docs/machine.md`` need: the TOML key, the unit, the validation kind and
the provenance of the default value ([seed] from the seed paper, [derived]
computed from the model, [assumed] an engineering choice to be overridden by a
real machine file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = [
    "Geometry",
    "Joints",
    "Bars",
    "Limits",
    "Motion",
    "Frame",
    "Workspace",
    "Post",
    "Body",
    "Machine",
    "SECTIONS",
]


def _p(unit: str, kind: str, doc: str, provenance: str = "assumed", scale: float = 1.0):
    """Field metadata: ``kind`` is the validation rule (see ``machine.load``);
    ``scale`` converts the file's unit into the internal one (degrees -> rad)."""
    return {"unit": unit, "kind": kind, "doc": doc, "provenance": provenance, "scale": scale}


def _vec(*v):
    return field(default_factory=lambda: tuple(v))


@dataclass(frozen=True)
class Geometry:
    leg_length: float = field(default=310.0, metadata=_p(
        "mm", "positive", "parallelogram bar length L", "seed: the Orthoglide prototype's"))
    parallelogram_spacing: float = field(default=100.0, metadata=_p(
        "mm", "positive", "distance d between the two bars of a parallelogram", "seed"))
    revolute_axes: tuple = field(
        default=((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
        metadata=_p("", "axes3", "u_i: revolute (short-side) axis of leg i, unit, perpendicular to e_i",
                    "assumed: cyclic u_x = e_y, u_y = e_z, u_z = e_x"))


@dataclass(frozen=True)
class Joints:
    stroke_min: tuple = field(default=(126.55, 126.55, 126.55), metadata=_p(
        "mm", "vec3", "lower end of each actuator's stroke (rho_i)",
        "derived: L/sqrt(6) = 126.557 mm is what the prescribed cube needs"))
    stroke_max: tuple = field(default=(383.08, 383.08, 383.08), metadata=_p(
        "mm", "vec3", "upper end of each actuator's stroke (rho_i)",
        "derived: L(1 + sqrt(2)/6) = 383.068 mm is what the prescribed cube needs"))
    encoder_offset: tuple = field(default=(0.0, 0.0, 0.0), metadata=_p(
        "mm", "vec3", "actuator command = rho_i - offset_i (rho_i = L at the isotropic point)",
        "assumed: zero"))
    velocity_max: tuple = field(default=(1200.0, 1200.0, 1200.0), metadata=_p(
        "mm/s", "vec3+", "actuator velocity limit",
        "assumed: 1.2 m/s, recalled from the Orthoglide literature, not verified"))
    acceleration_max: tuple = field(default=(17000.0, 17000.0, 17000.0), metadata=_p(
        "mm/s^2", "vec3+", "actuator acceleration limit",
        "assumed: 17 m/s^2, recalled from the Orthoglide literature, not verified"))
    jerk_max: tuple = field(default=(500000.0, 500000.0, 500000.0), metadata=_p(
        "mm/s^3", "vec3+", "actuator jerk limit", "assumed: 500 m/s^3"))


@dataclass(frozen=True)
class Bars:
    section_area: float = field(default=144.0, metadata=_p(
        "mm^2", "positive", "cross-section S of one bar", "seed: 12 x 12 mm"))
    second_moment: float = field(default=1728.0, metadata=_p(
        "mm^4", "positive", "second moment of area I of one bar (buckling)",
        "derived: 12^4/12 for the 12 x 12 mm section"))
    youngs_modulus: float = field(default=70000.0, metadata=_p(
        "MPa", "positive", "Young's modulus E of the bar material", "assumed: aluminium"))
    allowable_stress: float = field(default=100.0, metadata=_p(
        "MPa", "positive", "allowable axial stress in a bar", "assumed: aluminium"))
    design_torque: float = field(default=10000.0, metadata=_p(
        "N*mm", "nonnegative", "torque C about a parallelogram's normal carried by its bars",
        "seed: 10 N*m"))
    tool_force: float = field(default=200.0, metadata=_p(
        "N", "nonnegative", "design tool force |f| (bar forces are the worst case over its direction)",
        "assumed"))


@dataclass(frozen=True)
class Limits:
    psi_min: float = field(default=0.5, metadata=_p(
        "", "positive", "lowest admissible velocity transmission factor", "seed's design rule"))
    psi_max: float = field(default=2.0, metadata=_p(
        "", "positive", "highest admissible velocity transmission factor", "seed's design rule"))
    kappa_max: float = field(default=4.0, metadata=_p(
        "", "positive", "highest admissible condition number psi_max/psi_min",
        "derived: psi_max/psi_min"))
    alpha_max: float = field(default=math.radians(14.0), metadata=_p(
        "deg", "positive", "parallelogram angle design limit |alpha_i|", "seed", scale=math.pi / 180))
    serial_margin: float = field(default=0.05, metadata=_p(
        "", "positive", "smallest admissible n_i.e_i (cosine of the leg to its axis's normal plane)",
        "assumed"))
    parallel_margin: float = field(default=0.05, metadata=_p(
        "", "positive", "smallest admissible |det N| (legs coplanar at 0)", "assumed"))


@dataclass(frozen=True)
class Motion:
    rapid_feed: float = field(default=60000.0, metadata=_p(
        "mm/min", "positive", "Cartesian rapid (G0) feed", "assumed: 60 m/min"))
    max_feed: float = field(default=60000.0, metadata=_p(
        "mm/min", "positive", "highest programmable Cartesian feed", "assumed"))
    cartesian_acceleration: float = field(default=5000.0, metadata=_p(
        "mm/s^2", "positive", "tool acceleration of a Cartesian controller (--feed programmed)",
        "assumed"))
    cartesian_jerk: float = field(default=100000.0, metadata=_p(
        "mm/s^3", "positive", "tool jerk of a Cartesian controller (--feed-mode programmed --jerk-limit)",
        "assumed: 100 m/s^3"))
    servo_period: float = field(default=0.001, metadata=_p(
        "s", "positive", "controller servo period (shorter blocks are flagged)", "assumed: 1 ms"))


@dataclass(frozen=True)
class Frame:
    rotation: tuple = field(
        default=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        metadata=_p("", "rotation", "rows: machine X, Y, Z axes expressed in the kinematic frame K",
                    "assumed: machine X, Y, Z along e_x, e_y, e_z"))
    origin: tuple = field(default=(-26.75, -26.75, -26.75), metadata=_p(
        "mm", "vec3", "machine zero in the kinematic frame K",
        "assumed: the centre of the prescribed cube"))
    tool_direction: tuple = field(default=(0.0, 0.0, 1.0), metadata=_p(
        "", "unit3", "direction (machine frame) along which tool length offsets apply",
        "assumed: machine +Z, as G43"))


@dataclass(frozen=True)
class Workspace:
    prescribed_min: tuple = field(default=(-126.5569, -126.5569, -126.5569), metadata=_p(
        "mm", "vec3", "prescribed workspace cube, lower corner in K",
        "derived: -L/sqrt(6) = -126.55697, rounded inward (psi stays within its bounds)"))
    prescribed_max: tuple = field(default=(73.0677, 73.0677, 73.0677), metadata=_p(
        "mm", "vec3", "prescribed workspace cube, upper corner in K",
        "derived: L*sqrt(2)/6 = 73.06770, rounded inward (psi stays within its bounds)"))


@dataclass(frozen=True)
class Post:
    axis_letters: tuple = field(default=("X", "Y", "Z"), metadata=_p(
        "", "letters3", "words of the joint-space program for actuators 1..3", "assumed"))
    precision: int = field(default=4, metadata=_p(
        "digits", "digits", "decimals of joint coordinates in the joint-space program", "assumed"))
    chord_tolerance: float = field(default=0.001, metadata=_p(
        "mm", "positive", "deviation allowed between joint-space interpolation and the path",
        "assumed: 1 um"))
    line_numbers: bool = field(default=False, metadata=_p(
        "", "bool", "number the blocks of the joint-space program (N words)", "assumed"))
    line_number_start: int = field(default=10, metadata=_p("", "count", "first N number", "assumed"))
    line_number_step: int = field(default=10, metadata=_p("", "count", "N number step", "assumed"))
    preamble: str = field(default="", metadata=_p(
        "", "text", "lines written after the header of the joint-space program", "assumed"))
    postamble: str = field(default="", metadata=_p(
        "", "text", "lines written before the final M2", "assumed"))


@dataclass(frozen=True)
class Body:
    """Collision geometry of the moving parts (orthopost.geometry.interference)."""

    bar_radius: float = field(default=8.5, metadata=_p(
        "mm", "positive", "radius of the capsule modelling one parallelogram bar",
        "assumed: circumscribes the 12 x 12 mm bar section (8.49 mm)"))
    carriage_size: tuple = field(default=(100.0, 140.0, 50.0), metadata=_p(
        "mm", "vec3+", "carriage box edge lengths along e_i, u_i and e_i x u_i, centred on rho_i e_i",
        "assumed: spans the parallelogram's spacing d plus the bars"))
    tool_length: float = field(default=60.0, metadata=_p(
        "mm", "positive", "tool tip below the platform point, against tool_direction (the G43 length)",
        "assumed"))
    tool_radius: float = field(default=5.0, metadata=_p(
        "mm", "positive", "radius of the tool (a ball-end capsule whose lowest point is the tip)",
        "assumed"))


#: TOML section name -> dataclass, in display order.
SECTIONS: dict[str, type] = {
    "geometry": Geometry,
    "joints": Joints,
    "bars": Bars,
    "limits": Limits,
    "motion": Motion,
    "frame": Frame,
    "workspace": Workspace,
    "post": Post,
    "body": Body,
}


@dataclass(frozen=True)
class Machine:
    """A validated Orthoglide description (build with :func:`orthopost.machine.load_machine`).

    The array properties are read-only numpy views, in internal units.
    """

    name: str = "orthoglide"
    description: str = ""
    geometry: Geometry = field(default_factory=Geometry)
    joints: Joints = field(default_factory=Joints)
    bars: Bars = field(default_factory=Bars)
    limits: Limits = field(default_factory=Limits)
    motion: Motion = field(default_factory=Motion)
    frame: Frame = field(default_factory=Frame)
    workspace: Workspace = field(default_factory=Workspace)
    post: Post = field(default_factory=Post)
    body: Body = field(default_factory=Body)
    #: where it came from: "<embedded orthoglide>" or the file path
    source: str = "<embedded orthoglide>"
    #: SHA-256 of the machine file's bytes (of the embedded file for the default)
    sha256: str = ""

    # -- convenient array forms ------------------------------------------------
    @property
    def L(self) -> float:
        """Leg length, mm."""
        return self.geometry.leg_length

    def _arr(self, value) -> np.ndarray:
        a = np.array(value, dtype=np.float64)
        a.setflags(write=False)
        return a

    @property
    def revolute_axes(self) -> np.ndarray:
        """(3, 3) float: row i is u_i, the revolute axis of leg i (unit, in K)."""
        return self._arr(self.geometry.revolute_axes)

    @property
    def stroke(self) -> np.ndarray:
        """(2, 3) float, mm: rows are lower and upper ends of rho_1..3."""
        return self._arr((self.joints.stroke_min, self.joints.stroke_max))

    @property
    def velocity_max(self) -> np.ndarray:
        """(3,) float, mm/s."""
        return self._arr(self.joints.velocity_max)

    @property
    def acceleration_max(self) -> np.ndarray:
        """(3,) float, mm/s²."""
        return self._arr(self.joints.acceleration_max)

    @property
    def jerk_max(self) -> np.ndarray:
        """(3,) float, mm/s³."""
        return self._arr(self.joints.jerk_max)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) float: rows are the machine axes in K, so p_K = p_machine @ rotation + origin."""
        return self._arr(self.frame.rotation)

    @property
    def origin(self) -> np.ndarray:
        """(3,) float, mm: machine zero in K."""
        return self._arr(self.frame.origin)

    def machine_to_kinematic(self, p: np.ndarray) -> np.ndarray:
        """Map (n, 3) machine-frame points (mm) into the kinematic frame K (mm)."""
        return np.asarray(p, dtype=np.float64) @ self.rotation + self.origin

    def kinematic_to_machine(self, p: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`machine_to_kinematic`."""
        return (np.asarray(p, dtype=np.float64) - self.origin) @ self.rotation.T

    @property
    def prescribed_box(self) -> np.ndarray:
        """(2, 3) float, mm in K: lower and upper corner of the prescribed cube."""
        return self._arr((self.workspace.prescribed_min, self.workspace.prescribed_max))

    def iter_parameters(self):
        """Yield ``(section, key, value_in_file_units, metadata)`` in display order."""
        for section, cls in SECTIONS.items():
            obj = getattr(self, section)
            for f in fields(cls):
                value = getattr(obj, f.name)
                scale = f.metadata.get("scale", 1.0)
                if scale != 1.0:
                    value = value / scale
                yield section, f.name, value, f.metadata
