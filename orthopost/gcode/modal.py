"""The dialect as data: modal groups, supported and unsupported codes.

G codes are keyed by ten times their number (``G61.1`` -> 611), as RS-274/NGC
interpreters do, so that decimal codes are exact integers.

This table *is* the dialect's documentation; ``docs/gcode-dialect.md`` renders
the same lists (a test checks they agree).
"""

from __future__ import annotations

__all__ = ["G_GROUPS", "M_GROUPS", "G_UNSUPPORTED", "M_UNSUPPORTED", "LETTERS_UNSUPPORTED",
           "G_AXIS_USERS", "g_name", "SUPPORTED_G", "SUPPORTED_M"]


def g_name(code10: int) -> str:
    """``611 -> "G61.1"``."""
    return f"G{code10 // 10}" if code10 % 10 == 0 else f"G{code10 // 10}.{code10 % 10}"


#: Supported G codes -> modal group (group numbers as in RS-274/NGC; 0 = non-modal).
G_GROUPS: dict[int, int] = {
    # group 0: non-modal
    40: 0,   # G4 dwell
    100: 0,  # G10 L2 / L20: set coordinate system
    280: 0, 281: 0,  # G28 / G28.1
    300: 0, 301: 0,  # G30 / G30.1
    530: 0,  # G53 motion in machine coordinates
    920: 0, 921: 0, 922: 0, 923: 0,  # G92, G92.1, G92.2, G92.3
    # group 1: motion
    0: 1, 10: 1, 20: 1, 30: 1, 730: 1, 740: 1, 800: 1, 810: 1, 820: 1, 830: 1, 850: 1, 860: 1,
    840: 1, 870: 1, 890: 1,
    # group 2: plane
    170: 2, 180: 2, 190: 2,
    # group 3: distance mode
    900: 3, 910: 3,
    # group 4: arc IJK distance mode
    901: 4, 911: 4,
    # group 5: feed rate mode
    930: 5, 940: 5,
    # group 6: units
    200: 6, 210: 6,
    # group 7: cutter radius compensation (only "off")
    400: 7,
    # group 8: tool length offset
    430: 8, 431: 8, 432: 8, 490: 8,
    # group 10: canned cycle return mode
    980: 10, 990: 10,
    # group 12: coordinate system
    540: 12, 550: 12, 560: 12, 570: 12, 580: 12, 590: 12, 591: 12, 592: 12, 593: 12,
    # group 13: path control
    610: 13, 611: 13, 640: 13,
    # group 14: spindle speed mode (constant RPM only)
    970: 14,
}

#: Group-0 codes that take axis words (a block may hold only one user of axis words).
G_AXIS_USERS = frozenset({100, 280, 300, 530, 920})

#: Recognised but unsupported G codes, with the reason given in the diagnostic.
G_UNSUPPORTED: dict[int, str] = {
    50: "G5 cubic splines", 51: "G5.1 quadratic splines", 52: "G5.2 NURBS", 53: "G5.3 NURBS",
    70: "G7 lathe diameter mode", 80: "G8 lathe radius mode",
    171: "G17.1 UV plane", 181: "G18.1 WU plane", 191: "G19.1 VW plane",
    330: "G33 spindle-synchronized motion", 331: "G33.1 rigid tapping",
    382: "G38.2 probing", 383: "G38.3 probing", 384: "G38.4 probing", 385: "G38.5 probing",
    410: "G41 cutter radius compensation", 411: "G41.1 dynamic cutter compensation",
    420: "G42 cutter radius compensation", 421: "G42.1 dynamic cutter compensation",
    520: "G52 local coordinate offset",
    760: "G76 threading cycle",
    880: "G88 boring cycle with manual retract",
    700: "G70 lathe finishing cycle", 710: "G71 lathe roughing cycle", 720: "G72 lathe facing cycle",
    950: "G95 feed per revolution", 960: "G96 constant surface speed",
}

#: Supported M codes -> modal group (4 stopping, 6 tool change, 7 spindle, 8 coolant,
#: 9 override switches).
M_GROUPS: dict[int, int] = {
    0: 4, 1: 4, 2: 4, 30: 4, 60: 4,
    6: 6,
    3: 7, 4: 7, 5: 7,
    7: 8, 8: 8, 9: 8,
    48: 9, 49: 9,
}

M_UNSUPPORTED: dict[int, str] = {
    19: "M19 spindle orientation", 50: "M50 feed override control",
    51: "M51 spindle override control", 52: "M52 adaptive feed", 53: "M53 feed stop control",
    61: "M61 set current tool without a change",
    62: "M62 digital output", 63: "M63 digital output", 64: "M64 digital output",
    65: "M65 digital output", 66: "M66 wait on input", 67: "M67 analog output",
    68: "M68 analog output", 70: "M70 save modal state", 71: "M71 invalidate modal state",
    72: "M72 restore modal state", 73: "M73 save and autorestore modal state",
}
# M100..M199 are user-defined programs: unsupported (reported by the interpreter).

#: Word letters orthopost refuses, with the reason (a 3-axis machine).
LETTERS_UNSUPPORTED: dict[str, str] = {
    "a": "rotary axis A", "b": "rotary axis B", "c": "rotary axis C",
    "u": "axis U", "v": "axis V", "w": "axis W",
    "e": "word E", "d": "word D (cutter compensation)",
    "@": "polar coordinate radius (@)", "^": "polar coordinate angle (^)",
}

SUPPORTED_G = tuple(sorted(G_GROUPS))
SUPPORTED_M = tuple(sorted(M_GROUPS))
