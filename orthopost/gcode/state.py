"""The modal state of the interpreter (:class:`State`), copied per block."""

from __future__ import annotations

from .toolpath import PathMode

__all__ = ["State"]

ZERO3 = (0.0, 0.0, 0.0)


class State:
    """Everything a block can change besides parameters.  Lengths in mm.

    ``pos`` is the machine position of the controlled point; ``g5x``, ``g92``
    and ``tlo`` are the active offsets (3-tuples, mm), ``rot`` the XY rotation
    of the coordinate system (deg): ``pos = Rz(rot) (program + g92) + g5x + tlo``;
    ``k`` is the unit factor
    (1 for G21, 25.4 for G20).  G codes are stored times ten.
    """

    def __init__(self):
        self.pos = ZERO3
        self.k = 1.0
        self.distance = 900
        self.ijk_abs = False
        self.plane = 170
        self.feed_mode = 940
        self.motion = 800
        self.path_mode = PathMode.EXACT_PATH
        self.blend_p = float("nan")
        self.blend_q = float("nan")
        self.retract_old_z = False  # G99 is rs274's initial retract mode
        self.coord = 1
        self.g5x = ZERO3
        self.rot = 0.0  # XY rotation of the active coordinate system (deg, G10 L2 R)
        self.rot_cs = (1.0, 0.0)  # its (cos, sin)
        self.g92 = ZERO3
        self.tlo = ZERO3
        self.feed = 0.0  # mm/min (G94)
        self.speed = 0.0
        self.spindle = 5  # 3 cw, 4 ccw, 5 off
        self.coolant = frozenset()
        self.tool = 0
        self.selected_tool = 0
        self.cycle_r = 0.0
        self.cycle_cc = 0.0
        self.cycle_p = 0.0
        self.cycle_q = 0.0
        self.cycle_ijk = ZERO3
        self.cycle_il = None  # initial level of a run of canned cycles
        self.ended = False

    def copy(self) -> "State":
        # a plain dict copy: this runs once per block
        new = object.__new__(State)
        new.__dict__ = self.__dict__.copy()
        return new

    def set_rotation(self, deg: float):
        import math
        self.rot = deg
        r = math.radians(deg)
        self.rot_cs = (1.0, 0.0) if deg == 0.0 else (math.cos(r), math.sin(r))

    @property
    def offset(self):
        """g5x + g92 + tlo (mm): program + offset = machine."""
        a, b, c = self.g5x, self.g92, self.tlo
        return (a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2])
