"""Offsets: tool length (G43/G43.1/G43.2/G49), coordinate systems (G10 L2/L20,
G54..G59.3), G92 and its variants, G28/G30 and their stored positions.

Offsets and stored positions are mm.  Work offsets and stored positions live
in the numbered parameters (LinuxCNC's numbers: 5161-5163 G28, 5181-5183 G30,
5210-5213 G92, 5221 + 20 (n - 1) + axis for coordinate system n), so a
program reading or writing those parameters sees the same values.
"""

from __future__ import annotations

from .blocks import AXES, BlockError
from .toolpath import SegmentKind

__all__ = ["OffsetsMixin"]


class OffsetsMixin:
    """Part of the Interpreter; see :mod:`.motion` for the block steps."""

    # -- tool length -------------------------------------------------------------
    def _tool_length(self, st, b, gw, k):
        code, col = gw
        d = self.opts.tool_direction
        if code == 490:
            st.tlo = (0.0, 0.0, 0.0)
            return
        if code == 431:
            x = self._length_word(b, "x", k, 0.0)
            y = self._length_word(b, "y", k, 0.0)
            z = self._length_word(b, "z", k, 0.0)
            st.tlo = (x + z * d[0], y + z * d[1], z * d[2])
            return
        if "h" in b.w:
            h, hcol = b.w["h"]
            h = int(h)
        else:
            h, hcol = st.tool, col
        if h == 0:
            off = (0.0, 0.0, 0.0)
        else:
            tool = self.tools.get(h)
            if tool is None:
                raise BlockError("GC018", f"tool H{h} is not in the tool table"
                                 + ("" if self.tools else " (no tool table given)"), hcol)
            off = (tool.x + tool.z * d[0], tool.y + tool.z * d[1], tool.z * d[2])
        if code == 432:
            t = st.tlo
            st.tlo = (t[0] + off[0], t[1] + off[1], t[2] + off[2])
        else:
            st.tlo = off

    # -- coordinate systems --------------------------------------------------------
    def _g5x_params(self, n):
        base = 5201 + 20 * n
        return (self.param(base), self.param(base + 1), self.param(base + 2))

    def _g10(self, st, b, k):
        w = b.w
        col = b.g[0][1]
        if "l" not in w:
            raise BlockError("GC019", "G10 needs an L word (L2 or L20)", col, "G10")
        ell = int(w["l"][0])
        if ell not in (2, 20):
            raise BlockError("GC005", f"G10 L{ell} is not supported (only L2 and L20)", w["l"][1],
                             f"L{ell}")
        if "p" not in w:
            raise BlockError("GC019", f"G10 L{ell} needs a P word (coordinate system 0..9)", col)
        p, pcol = w["p"]
        if p != int(p) or not 0 <= p <= 9:
            raise BlockError("GC019", f"G10 P{p:g}: coordinate system must be 0..9", pcol)
        n = int(p) or st.coord
        base = 5201 + 20 * n
        if "r" in w:
            self.set_param(base + 9, w["r"][0])
        if ell == 20 and (self.param(base + 9) != 0.0 or st.rot != 0.0):
            raise BlockError("GC005", "G10 L20 with a rotated coordinate system is not supported",
                             b.g[0][1], "G10")
        for i, a in enumerate(AXES):
            if a not in w:
                continue
            v = w[a][0] * k
            if ell == 20:
                v = st.pos[i] - st.tlo[i] - st.g92[i] - v
            self.set_param(base + i, v)
        if n == st.coord:
            st.g5x = self._g5x_params(n)
            st.set_rotation(self.param(base + 9))

    def _g92(self, st, b, k, code):
        if code == 920:
            if not b.has_axes():
                raise BlockError("GC019", "G92 needs at least one axis word", b.g[0][1], "G92")
            g92 = list(st.g92)
            unrot = self.program_position(st)  # = Rz(-rot)(machine - g5x - tlo) - g92
            for i, a in enumerate(AXES):
                if a in b.w:
                    g92[i] = unrot[i] + st.g92[i] - b.w[a][0] * k
            st.g92 = tuple(g92)
            for i in range(3):
                self.set_param(5211 + i, g92[i])
            self.set_param(5210, 1.0)
        elif code == 921:
            st.g92 = (0.0, 0.0, 0.0)
            for i in range(3):
                self.set_param(5211 + i, 0.0)
            self.set_param(5210, 0.0)
        elif code == 922:
            st.g92 = (0.0, 0.0, 0.0)
            self.set_param(5210, 0.0)
        else:
            st.g92 = tuple(self.param(5211 + i) for i in range(3))
            self.set_param(5210, 1.0)

    def _home(self, st, b, k, code):
        col = b.g[0][1]
        given = [a in b.w for a in AXES]
        if any(given) and st.rot != 0.0:
            # rs274 mixes rotated and unrotated coordinates here: no clear reference
            raise BlockError("GC005", f"{'G28' if code == 280 else 'G30'} with axis words in a "
                             "rotated coordinate system is not supported", col)
        inter = self._to_machine(st, self._target(st, b, k))
        self._record(st, SegmentKind.RAPID, inter, col)
        base = 5161 if code == 280 else 5181
        if not any(given):
            given = [True, True, True]
        end = tuple(self.param(base + i) if given[i] else inter[i] for i in range(3))
        self._record(st, SegmentKind.RAPID, end, col)
