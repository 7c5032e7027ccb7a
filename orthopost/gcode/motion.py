"""Executing a checked block on a copy of the state (the interpreter's step 3).

:class:`MotionMixin` is the part of :class:`~.interpreter.Interpreter` that
turns a :class:`~.blocks.Block` into state changes, segment records and
events, in RS-274/NGC's order of execution.  Tolerances of arc checks are
LinuxCNC's (``interp_internal.hh``), converted to mm.
"""

from __future__ import annotations

import math

from .blocks import AXES, BlockError
from .cycles import G83_RAPID_DELTA_MM, expand_cycle
from .modal import g_name
from .offsets import OffsetsMixin
from .toolpath import Event, PathMode, SegmentKind

__all__ = ["MotionMixin", "PLANE_AXES", "ARC_RADIUS_TOLERANCE", "ARC_SPIRAL_ABS_TOLERANCE",
           "ARC_SPIRAL_REL_TOLERANCE"]

#: Plane (G code x 10) -> machine axis indices of (first, second, normal) axis.
PLANE_AXES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
#: Plane -> letters of the centre offsets along (first, second) axis.
PLANE_IJK = {170: ("i", "j"), 180: ("k", "i"), 190: ("j", "k")}
_UNIT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

#: Smallest arc radius (in): LinuxCNC RADIUS_TOLERANCE_INCH, 0.00005 in; mm: x 25.4.
ARC_RADIUS_TOLERANCE = {"inch": 0.00005, "mm": 0.00005 * 25.4}
#: End radius may differ from start radius by this much (LinuxCNC
#: CENTER_ARC_RADIUS_TOLERANCE_INCH/MM = 2 * 0.001 * sqrt 2 in, 2 * 0.01 * sqrt 2 mm):
#: values rounded to 0.001 in / 0.01 mm pass.
ARC_SPIRAL_ABS_TOLERANCE = {"inch": 2 * 0.001 * math.sqrt(2), "mm": 2 * 0.01 * math.sqrt(2)}
#: ... unless the relative difference is below this (LinuxCNC SPIRAL_RELATIVE_TOLERANCE);
#: a difference above 100 x the absolute tolerance always fails.
ARC_SPIRAL_REL_TOLERANCE = 0.001

_TWO_PI = 2.0 * math.pi


def _same_point(a0, b0, a1, b1) -> bool:
    """Equal up to rounding (1e-12 relative, mm): what rs274 sees as equal program words."""
    eps = 1e-12 * max(1.0, abs(a0), abs(b0), abs(a1), abs(b1))
    return abs(a1 - a0) <= eps and abs(b1 - b0) <= eps


_CYCLES = frozenset((730, 740, 810, 820, 830, 840, 850, 860, 870, 890))


class MotionMixin(OffsetsMixin):
    """Block execution; expects the attributes set by the Interpreter."""

    # -- helpers -------------------------------------------------------------
    @staticmethod
    def program_position(st):
        """Program coordinates (mm) of the current machine position."""
        g5x, g92, tlo, m = st.g5x, st.g92, st.tlo, st.pos
        x, y, z = m[0] - g5x[0] - tlo[0], m[1] - g5x[1] - tlo[1], m[2] - g5x[2] - tlo[2]
        c, s = st.rot_cs
        if s != 0.0:
            x, y = c * x + s * y, -s * x + c * y
        return (x - g92[0], y - g92[1], z - g92[2])

    def _record(self, st, kind, end, col, **extra):
        rec = {"kind": kind, "start": st.pos, "end": end, "line": self.cur_line,
               "column": col or 1, "path_mode": st.path_mode, "blend_tolerance": st.blend_p,
               "tool": st.tool}
        rec.update(extra)
        self.new_records.append(rec)
        st.pos = end

    def _event(self, kind, words):
        self.new_events.append((len(self.new_records), Event(0, self.cur_line, kind, words)))

    def _target(self, st, b, k):
        """Program-coordinate target (mm) of the block's X/Y/Z words."""
        cur = self.program_position(st)
        out = list(cur)
        w = b.w
        inc = st.distance == 910
        for i, a in enumerate(AXES):
            if a in w:
                v = w[a][0] * k
                out[i] = cur[i] + v if inc else v
        return tuple(out)

    @staticmethod
    def _to_machine(st, p):
        """Machine coordinates (mm) of program point ``p``: Rz(rot) (p + g92) + g5x + tlo."""
        g5x, g92, tlo = st.g5x, st.g92, st.tlo
        x, y, z = p[0] + g92[0], p[1] + g92[1], p[2] + g92[2]
        c, s = st.rot_cs
        if s != 0.0:
            x, y = c * x - s * y, s * x + c * y
        return (x + g5x[0] + tlo[0], y + g5x[1] + tlo[1], z + g5x[2] + tlo[2])

    @staticmethod
    def _rotate(st, v):
        c, s = st.rot_cs
        return v if s == 0.0 else (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])

    def _length_word(self, b, letter, k, default=None):
        if letter in b.w:
            return b.w[letter][0] * k
        return default

    # -- the steps -------------------------------------------------------------
    def execute(self, st, b):
        g, m, w = b.g, b.m, b.w
        k_old = st.k
        motion_g = g.get(1)
        g0 = g.get(0)
        # axis words belong to a group-0 code (G10, G28, G30, G92) or G43.1 if present
        axis_owner = g0 is not None and g0[0] in (100, 280, 300, 920)
        if g.get(8, (None,))[0] == 431:
            axis_owner = True
        if axis_owner and motion_g is not None and b.has_axes():
            raise BlockError("GC004", f"{g_name(motion_g[0])} and {g_name((g0 or g[8])[0])} both "
                             "use the axis words", motion_g[1], g_name(motion_g[0]))
        self._check_word_users(st, b, motion_g, g0, axis_owner)
        # 1-2: feed mode, feed rate
        if 5 in g:
            st.feed_mode = g[5][0]
            st.feed = 0.0  # rs274 resets the feed rate on G93/G94
        if "f" in w:
            f, col = w["f"]
            if f < 0:
                raise BlockError("GC002", f"negative feed rate F{f:g}", col)
            if st.feed_mode == 940:
                st.feed = f * k_old
        # 3-5: spindle speed, tool select, tool change
        if "s" in w:
            s, col = w["s"]
            if s < 0:
                raise BlockError("GC002", f"negative spindle speed S{s:g}", col)
            st.speed = s
            self._event("spindle", f"S{s:g}")
        if "t" in w:
            t, col = w["t"]
            if t < 0:
                raise BlockError("GC002", f"negative tool number T{t:g}", col)
            if self.tools and int(t) not in self.tools and t != 0:
                raise BlockError("GC018", f"tool T{int(t)} is not in the tool table", col)
            st.selected_tool = int(t)
            self._event("tool", f"T{int(t)}")
        if 6 in m:
            st.tool = st.selected_tool
            self._event("tool", f"T{st.tool} M6")
        # 6-7: spindle, coolant
        if 7 in m:
            st.spindle = m[7][0]
            self._event("spindle", f"M{m[7][0]}" + (f" S{st.speed:g}" if m[7][0] != 5 else ""))
        if 8 in m:
            c = m[8][0]
            st.coolant = frozenset() if c == 9 else st.coolant | {c}
            self._event("coolant", f"M{c}")
        # 8: dwell
        if g0 is not None and g0[0] == 40:
            if "p" not in w:
                raise BlockError("GC013", "G4 needs a P word (seconds)", g0[1], "G4")
            p = w["p"][0]
            if p < 0:
                raise BlockError("GC002", f"negative dwell time P{p:g}", w["p"][1])
            self._record(st, SegmentKind.DWELL, st.pos, g0[1], dwell=p)
        # 9-10: plane, units
        if 2 in g:
            st.plane = g[2][0]
        if 6 in g:
            st.k = 25.4 if g[6][0] == 200 else 1.0
        k = st.k
        # 11-12: cutter compensation (G40 only), tool length offset
        if 8 in g:
            self._tool_length(st, b, g[8], k)
        # 13: coordinate system
        if 12 in g:
            code = g[12][0]
            n = {540: 1, 550: 2, 560: 3, 570: 4, 580: 5, 590: 6, 591: 7, 592: 8, 593: 9}[code]
            st.coord = n
            st.g5x = self._g5x_params(n)
            st.set_rotation(self.param(5201 + 20 * n + 9))
        # 14: path control
        if 13 in g:
            code, col = g[13]
            st.path_mode = {610: PathMode.EXACT_PATH, 611: PathMode.EXACT_STOP,
                            640: PathMode.BLEND}[code]
            if code == 640:
                st.blend_p = self._length_word(b, "p", k, float("nan"))
                st.blend_q = self._length_word(b, "q", k, float("nan"))
            else:
                st.blend_p = st.blend_q = float("nan")
        # 15-17: distance modes, retract mode
        if 3 in g:
            st.distance = g[3][0]
        if 4 in g:
            st.ijk_abs = g[4][0] == 901
        if 10 in g:
            st.retract_old_z = g[10][0] == 980
        # 18: non-modal codes
        g53 = False
        if g0 is not None:
            code = g0[0]
            if code == 100:
                self._g10(st, b, k)
            elif code in (280, 300):
                self._home(st, b, k, code)
            elif code in (281, 301):
                base = 5161 if code == 281 else 5181
                for i in range(3):
                    self.set_param(base + i, st.pos[i])
            elif code in (920, 921, 922, 923):
                self._g92(st, b, k, code)
            elif code == 530:
                g53 = True
        # 19: motion
        self._motion(st, b, k, motion_g, axis_owner, g53)
        # 20: stops
        if 4 in m:
            code = m[4][0]
            if code in (2, 30):
                st.ended = True
                self._event("stop", f"M{code}")
            else:
                self._event("stop", f"M{code}")

    def _check_word_users(self, st, b, motion_g, g0, axis_owner):
        """Every R, P, Q, L, I, J, K, H word needs a code that uses it (as rs274 checks)."""
        w = b.w
        if motion_g is not None:
            mt = motion_g[0]
        elif b.has_axes() and not axis_owner:
            mt = st.motion
        else:
            mt = None
        g0c = g0[0] if g0 is not None else None
        g13 = b.g.get(13, (None,))[0]
        g8 = b.g.get(8, (None,))[0]
        arc = mt in (20, 30)
        cycle = mt in _CYCLES
        users = {
            "r": arc or cycle or g0c == 100,
            "p": arc or mt in (740, 820, 840, 860, 890) or g0c in (40, 100) or g13 == 640,
            "q": mt in (730, 830) or g0c == 100 or g13 == 640,
            "l": g0c == 100 or (cycle and mt != 740),
            "i": arc or mt == 870, "j": arc or mt == 870, "k": arc or mt == 870,
            "h": g8 in (430, 432),
        }
        for letter, ok in users.items():
            if letter in w and not ok:
                raise BlockError("GC001", f"{letter.upper()} word with no code that uses it",
                                 w[letter][1], letter.upper())

    # -- motion ----------------------------------------------------------------------
    def _motion(self, st, b, k, motion_g, axis_owner, g53):
        prev_motion = st.motion
        if motion_g is not None:
            code, col = motion_g
            st.motion = code
            if code == 800:
                st.cycle_il = None
                if b.has_axes() and not axis_owner:
                    raise BlockError("GC013", "axis words with G80 (no motion)", b.axis_col())
                return
        elif b.has_axes() and not axis_owner:
            code, col = st.motion, b.axis_col()
            if code == 800:
                raise BlockError("GC013", "axis words without a motion mode (G80 in force)", col)
        else:
            if g53:
                raise BlockError("GC013", "G53 needs G0 or G1 with axis words", b.g[0][1], "G53")
            return
        if code not in (730, 740, 810, 820, 830, 840, 850, 860, 870, 890):
            st.cycle_il = None
        if g53:
            if code not in (0, 10):
                raise BlockError("GC013", "G53 works with G0 or G1 only", b.g[0][1], "G53")
            if st.distance == 910:
                raise BlockError("GC019", "G53 cannot be used in incremental mode (G91)",
                                 b.g[0][1], "G53")
            end = tuple(b.w[a][0] * k if a in b.w else st.pos[i] for i, a in enumerate(AXES))
        if code == 0:
            if not g53:
                end = self._to_machine(st, self._target(st, b, k))
            self._record(st, SegmentKind.RAPID, end, col)
        elif code == 10:
            if not g53:
                end = self._to_machine(st, self._target(st, b, k))
            feed, inv = self._feed(st, b, col, math.dist(st.pos, end))
            self._record(st, SegmentKind.LINE, end, col, feed=feed, inverse_time=inv)
        elif code in (20, 30):
            self._arc(st, b, k, code, col)
        else:
            self._cycle(st, b, k, code, col, continuing=prev_motion == code)

    def _feed(self, st, b, col, length):
        if st.feed_mode == 930:
            if "f" not in b.w:
                raise BlockError("GC006", "inverse time mode (G93) needs an F word on every feed "
                                 "move", col)
            f = b.w["f"][0]
            if f <= 0:
                raise BlockError("GC006", "feed move with zero inverse-time feed", b.w["f"][1])
            # rs274: rate = max(0.1, length * F), in program units per minute
            return max(0.1 * st.k, f * length), True
        if st.feed <= 0.0:
            raise BlockError("GC006", "feed move with no feed rate set (F)", col)
        return st.feed, False

    def _arc(self, st, b, k, code, col):
        ia, ib, ic = PLANE_AXES[st.plane]
        la, lb = PLANE_IJK[st.plane]
        w = b.w
        other = ({"i", "j", "k"} - {la, lb}).pop()
        if other in w:
            raise BlockError("GC007", f"{other.upper()} word given for an arc in the "
                             f"{g_name(st.plane)} plane", w[other][1], other.upper())
        start = self.program_position(st)
        end = self._target(st, b, k)
        a0, b0 = start[ia], start[ib]
        a1, b1 = end[ia], end[ib]
        units = "inch" if k != 1.0 else "mm"
        turns = 1
        if "p" in w:
            p, pcol = w["p"]
            if p != int(p) or p < 1:
                raise BlockError("GC007", f"arc P{p:g}: number of turns must be a positive integer",
                                 pcol)
            turns = int(p)
        if "r" in w:
            if la in w or lb in w:
                raise BlockError("GC007", "arc with both R and I/J/K", w["r"][1], "R")
            ca, cb = self._arc_r(a0, b0, a1, b1, w["r"][0] * k, code, w["r"][1], units)
        else:
            if la not in w and lb not in w:
                raise BlockError("GC007", f"arc needs R or {la.upper()}/{lb.upper()} words", col)
            oa = w[la][0] * k if la in w else 0.0
            ob = w[lb][0] * k if lb in w else 0.0
            if st.ijk_abs:
                ca, cb = (oa if la in w else a0), (ob if lb in w else b0)
                if la in w and lb in w:
                    ca, cb = oa, ob
            else:
                ca, cb = a0 + oa, b0 + ob
            r0 = math.hypot(ca - a0, cb - b0)
            r1 = math.hypot(ca - a1, cb - b1)
            tol = ARC_RADIUS_TOLERANCE[units] * (25.4 if units == "inch" else 1.0)
            if r0 < tol or r1 < tol:
                raise BlockError("GC007", f"zero-radius arc (r = {r0:.4f} mm)", col)
            err = abs(r0 - r1)
            abs_tol = ARC_SPIRAL_ABS_TOLERANCE[units] * (25.4 if units == "inch" else 1.0)
            if err > 100.0 * abs_tol or (err / max(r0, r1) > ARC_SPIRAL_REL_TOLERANCE
                                         and err > abs_tol):
                raise BlockError("GC008", f"arc end radius {r1:.4f} mm differs from start radius "
                                 f"{r0:.4f} mm by {err:.4g} mm (tolerance {abs_tol:.4g} mm)", col)
        t0 = math.atan2(b0 - cb, a0 - ca)
        t1 = math.atan2(b1 - cb, a1 - ca)
        if _same_point(a0, b0, a1, b1):
            # a full circle; the start went through mm and offsets, so it may differ from
            # the end word by a rounding error that must not turn 2 pi into ~0
            t1 = t0
        if code == 30:
            if t1 <= t0:
                t1 += _TWO_PI
            sweep = t1 - t0 + (turns - 1) * _TWO_PI
        else:
            if t1 >= t0:
                t1 -= _TWO_PI
            sweep = t1 - t0 - (turns - 1) * _TWO_PI
        center = [0.0, 0.0, 0.0]
        center[ia], center[ib], center[ic] = ca, cb, start[ic]
        center_m = self._to_machine(st, tuple(center))
        end_m = self._to_machine(st, end)
        # path length for G93: helix
        r = math.hypot(a0 - ca, b0 - cb)
        length = math.hypot(r * sweep, end[ic] - start[ic])
        feed, inv = self._feed(st, b, col, length)
        self._record(st, SegmentKind.ARC, end_m, col, center=center_m,
                     normal=self._rotate(st, _UNIT[ic]),
                     sweep=sweep, feed=feed, inverse_time=inv)

    @staticmethod
    def _arc_r(a0, b0, a1, b1, radius, code, col, units):
        if _same_point(a0, b0, a1, b1):
            raise BlockError("GC007", "R-format arc with its end point equal to its start "
                             "(use I/J/K for full circles)", col, "R")
        abs_r = abs(radius)
        ma, mb = (a0 + a1) / 2.0, (b0 + b1) / 2.0
        half = math.hypot(ma - a1, mb - b1)
        tol = ARC_RADIUS_TOLERANCE[units] * (25.4 if units == "inch" else 1.0)
        if half - abs_r > tol:
            raise BlockError("GC007", f"arc radius {abs_r:.4f} mm is too small to reach the end "
                             f"point ({half:.4f} mm away from the chord middle)", col, "R")
        if half / abs_r > 1.0 - 1e-12:
            half = abs_r
        if (code == 20 and radius > 0) or (code == 30 and radius < 0):
            theta = math.atan2(b1 - b0, a1 - a0) - math.pi / 2
        else:
            theta = math.atan2(b1 - b0, a1 - a0) + math.pi / 2
        off = abs_r * math.cos(math.asin(half / abs_r))
        return ma + off * math.cos(theta), mb + off * math.sin(theta)

    def _cycle(self, st, b, k, code, col, continuing):
        """One canned-cycle block; ``continuing``: the same cycle was the motion mode."""
        w = b.w
        ia, ib, ic = PLANE_AXES[st.plane]
        axis_letter = AXES[ic]
        if code in (740, 840) and st.plane != 170:
            # rs274 2.9 swaps the axes of G74/G84 outside G17: no reference to follow
            raise BlockError("GC005", f"{g_name(code)} outside the G17 plane is not supported",
                             col, g_name(code))
        if st.feed_mode == 930:
            raise BlockError("GC020", "canned cycles cannot run in inverse time (G93)", col)
        if st.feed <= 0.0:
            raise BlockError("GC006", "canned cycle with no feed rate set (F)", col)
        if "r" in w:
            r = w["r"][0]
        elif continuing:
            r = st.cycle_r
        else:
            raise BlockError("GC020", f"{g_name(code)} needs an R word (retract plane)", col)
        if axis_letter in w:
            bottom = w[axis_letter][0]
        elif continuing:
            bottom = st.cycle_cc
        else:
            raise BlockError("GC020", f"{g_name(code)} needs a {axis_letter.upper()} word "
                             "(bottom)", col)
        repeats = 1
        if "l" in w:
            repeats = int(w["l"][0])
            if repeats < 1:
                raise BlockError("GC020", f"cycle repeat count L{repeats} must be at least 1",
                                 w["l"][1])
        p = st.cycle_p
        if code in (740, 840) and "p" in w:
            p = w["p"][0]
        if code in (820, 860, 890):
            if "p" in w:
                p = w["p"][0]
            elif not continuing:
                raise BlockError("GC020", f"{g_name(code)} needs a P word (dwell)", col)
        q = st.cycle_q
        if code in (730, 830):
            if "q" in w:
                q = w["q"][0]
            elif not continuing:
                raise BlockError("GC020", f"{g_name(code)} needs a Q word (peck)", col)
        ijk = st.cycle_ijk
        if code == 870:
            got = [w[c][0] if c in w else None for c in "ijk"]
            if not continuing and None in got:
                raise BlockError("GC020", "G87 needs I, J and K words", col)
            ijk = tuple(g if g is not None else o for g, o in zip(got, st.cycle_ijk))
        # the expansion runs in program units, as rs274 does (its peck loops accumulate
        # there; the same arithmetic gives the same number of pecks)
        cur = self.program_position(st)
        # rounded to 1e-10 program units: a position that came from a word (Z-10.4) is
        # that word's double again after mm -> units, so the level comparisons
        # (current above R?) decide as rs274's do
        cur_p = (round(cur[ia] / k, 10), round(cur[ib] / k, 10), round(cur[ic] / k, 10))
        il = st.cycle_il if st.cycle_il is not None else cur_p[2]
        inc = st.distance == 910
        words_abs = tuple(w[AXES[i]][0] if AXES[i] in w else None for i in (ia, ib))
        words_inc = tuple(w[AXES[i]][0] if AXES[i] in w else 0.0 for i in (ia, ib))
        ijk_plane = ijk
        if code == 870:
            # I/J are offsets along the plane's axes (always incremental), K the top of the bore
            ijk_plane = {170: ijk, 180: (ijk[2], ijk[0], ijk[1]), 190: (ijk[1], ijk[2], ijk[0])}[
                st.plane]
        feed = st.feed
        spindle_dir = st.spindle

        def emit(kind, arg):
            if kind in ("rapid", "feed"):
                p3 = [0.0, 0.0, 0.0]
                p3[ia], p3[ib], p3[ic] = arg[0] * k, arg[1] * k, arg[2] * k
                end = self._to_machine(st, tuple(p3))
                if kind == "rapid":
                    self._record(st, SegmentKind.RAPID, end, col)
                else:
                    self._record(st, SegmentKind.LINE, end, col, feed=feed, inverse_time=False)
            elif kind == "dwell":
                self._record(st, SegmentKind.DWELL, st.pos, col, dwell=arg)
            elif kind == "spindle_stop":
                self._event("spindle", "M5")
            elif kind == "spindle_restart":
                self._event("spindle", f"M{spindle_dir}")
            elif kind == "spindle_start":
                self._event("spindle", f"M{arg}")

        _, il = expand_cycle(code, cur=cur_p, words_abs=words_abs, words_inc=words_inc,
                             incremental=inc, retract_old_z=st.retract_old_z, il=il, r=r,
                             bottom=bottom, repeats=repeats, p=p, q=q, ijk=ijk_plane,
                             spindle=st.spindle, emit=emit,
                             rapid_delta=G83_RAPID_DELTA_MM / k)
        st.cycle_il = il
        st.cycle_r = r
        st.cycle_cc = bottom
        st.cycle_p = p
        st.cycle_q = q
        st.cycle_ijk = ijk
