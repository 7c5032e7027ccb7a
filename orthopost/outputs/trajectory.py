"""The planned joint trajectory, sampled at the controller's servo period.

``orthopost post --samples OUT.csv|.npz`` writes what the actuators are meant
to do at every servo tick: ``t`` (s), ``rho`` (mm), ``rho_dot`` (mm/s),
``rho_ddot`` (mm/s²) and the source ``line``.

Between two path samples the plan's motion is taken as uniformly accelerated
along the path (arrival speed ``plan.speed`` at the later sample, the step's
mean speed ``ds / dt`` -- exact for the constant-feed law, and for any law
that is piecewise uniformly accelerated between samples).  The tool point at
each tick is placed on the **analytic** segment (line or arc), then mapped
through inverse kinematics; rates come from the path derivatives::

    rho_dot  = rho'(s) s_dot
    rho_ddot = rho'(s) s_ddot + rho''(s) s_dot²

While the tool dwells (G4) the actuators stand still: ``rho_dot = rho_ddot = 0``.

``rho`` is the kinematic joint coordinate (``rho_i = L`` at the isotropic
point); the joint-space program's words are ``rho - encoder_offset``.
"""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass

import numpy as np

from ..gcode.toolpath import SegmentKind
from ..kinematics.orthoglide import inverse, leg_directions, path_derivatives
from .replay import path_points

__all__ = ["Trajectory", "TrajectoryFile", "TrajectoryWriter", "joint_trajectory",
           "write_trajectory", "read_trajectory", "COLUMNS"]

#: CSV columns, in order (units in the names)
COLUMNS = ("t_s", "rho1_mm", "rho2_mm", "rho3_mm", "rho_dot1_mm_s", "rho_dot2_mm_s",
           "rho_dot3_mm_s", "rho_ddot1_mm_s2", "rho_ddot2_mm_s2", "rho_ddot3_mm_s2", "line")

#: rows computed (and written) at a time, to bound memory on long programs
_CHUNK = 200_000


@dataclass(frozen=True)
class Trajectory:
    """Joint trajectory at ``k`` servo ticks.

    Attributes
    ----------
    t : (k,) float64, s, ``0, period, 2 period, ...`` up to the cycle time
    rho : (k, 3) float64, mm
    rho_dot : (k, 3) float64, mm/s
    rho_ddot : (k, 3) float64, mm/s²
    line : (k,) int32, source line of the segment being executed (or dwelt at)
    period : float, s
    """

    t: np.ndarray
    rho: np.ndarray
    rho_dot: np.ndarray
    rho_ddot: np.ndarray
    line: np.ndarray
    period: float

    def __len__(self) -> int:
        return len(self.t)


def _tick_count(total: float, period: float) -> int:
    """Ticks ``0, period, ...`` of a program lasting ``total`` s."""
    return int(np.floor(total / period * (1 + 1e-12))) + 1 if total > 0 else 1


def _ticks(result, period: float) -> np.ndarray:
    return np.arange(_tick_count(float(result.plan.cycle_time), period)) * period


def _dwell_lines(smp, tp) -> np.ndarray:
    """(n,) int32: the line of the last dwell at each sample (0 where none)."""
    n = len(smp)
    ks = np.flatnonzero(tp.kind == SegmentKind.DWELL)
    at = np.clip(smp.seg_first[ks] - 1, 0, n - 1)
    dwell_line = np.zeros(n, np.int32)
    dwell_line[at] = tp.line[ks]
    return dwell_line


def _state(result, tg: np.ndarray, t=None, dw=None, dwell_line=None):
    """Trajectory state at times ``tg`` (one block of ticks).

    ``t`` (arrival times), ``dw`` (every dwell at each sample) and ``dwell_line`` replace
    the result's own where given (a chunk's sample 0 is shared with the chunk before).
    """
    smp, plan, tp, m = result.samples, result.plan, result.toolpath, result.machine
    n = len(smp)
    t = plan.t if t is None else t
    dw = smp.dwell if dw is None else dw
    s = smp.s
    i = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, n - 1)
    dep = t[i] + dw[i]
    moving = (tg >= dep) & (i < n - 1)
    k = len(tg)
    rho = result.joints.rho[i].copy()
    rho_dot = np.zeros((k, 3))
    rho_ddot = np.zeros((k, 3))
    line = np.empty(k, np.int32)
    seg_here = smp.segment[np.minimum(i + 1, n - 1)]
    line[:] = tp.line[seg_here] if len(tp) else 0
    dwelling = (tg < dep) & (dw[i] > 0)
    if dwelling.any():
        dwell_line = _dwell_lines(smp, tp) if dwell_line is None else dwell_line
        line[dwelling] = dwell_line[i[dwelling]]
    mv = np.flatnonzero(moving)
    if len(mv):
        a = i[mv]
        b = a + 1
        dt = np.maximum(t[b] - dep[mv], 1e-300)
        ds = s[b] - s[a]
        tau = np.clip(tg[mv] - dep[mv], 0.0, dt)
        v_mean = ds / dt
        v1 = plan.speed[b]
        v0 = 2.0 * v_mean - v1
        # a step leaving a stop has v0 = 0 up to rounding: keep it accelerating from rest
        # (a rounding below 0 must not flip it to the flat profile, ds / 4 away)
        v0 = np.where((v0 < 0) & (v0 >= -1e-9 * np.abs(v1)), 0.0, v0)
        flat = ~(v0 >= 0) | ~np.isfinite(v1)
        v0 = np.where(flat, v_mean, v0)
        v1 = np.where(flat, v_mean, v1)
        acc = (v1 - v0) / dt
        s_loc = np.minimum(v0 * tau + 0.5 * acc * tau**2, ds)
        s_dot = v0 + acc * tau
        seg = smp.segment[b]
        ua = np.where(smp.segment[a] == seg, smp.u[a], 0.0)
        frac = np.divide(s_loc, ds, out=np.zeros_like(s_loc), where=ds > 0)
        u = ua + frac * (smp.u[b] - ua)
        pk, tan, cur = path_points(tp, m, seg, u)
        r, _ = inverse(pk, m.L)
        N = leg_directions(pk, r, m.L)
        d1, d2 = path_derivatives(N, tan, cur, m.L)
        rho[mv] = r
        rho_dot[mv] = d1 * s_dot[:, None]
        rho_ddot[mv] = d1 * acc[:, None] + d2 * (s_dot**2)[:, None]
        line[mv] = tp.line[seg]
    return rho, rho_dot, rho_ddot, line


def joint_trajectory(result, period: float | None = None) -> Trajectory:
    """Sample the planned joint trajectory every ``period`` seconds.

    Parameters
    ----------
    result : orthopost.pipeline.Result (every sample reachable)
    period : float, s (default ``machine.motion.servo_period``)
    """
    period = float(result.machine.motion.servo_period if period is None else period)
    if not period > 0:
        raise ValueError(f"period must be > 0, got {period}")
    if not np.isfinite(result.joints.rho).all():
        raise ValueError("some samples are unreachable: there is no joint trajectory")
    if len(result.samples) == 0:  # a program without motion: an empty trajectory
        e3 = np.zeros((0, 3))
        return Trajectory(np.zeros(0), e3, e3.copy(), e3.copy(), np.zeros(0, dtype=np.int32), period)
    tg = _ticks(result, period)
    parts = [_state(result, tg[j:j + _CHUNK]) for j in range(0, len(tg), _CHUNK)]
    rho, rd, rdd, line = (np.concatenate(x) for x in zip(*parts))
    return Trajectory(tg, rho, rd, rdd, line, period)


def _csv_bytes(tr: Trajectory, start: int, stop: int) -> bytes:
    sl = slice(start, stop)
    table = np.column_stack((tr.t[sl], tr.rho[sl], tr.rho_dot[sl], tr.rho_ddot[sl]))
    buf = io.StringIO()
    fmt = ["%.9f"] + ["%.9f"] * 3 + ["%.9g"] * 6
    body = np.column_stack((table, tr.line[sl]))
    np.savetxt(buf, body, fmt=fmt + ["%d"], delimiter=",")
    return buf.getvalue().encode("ascii")


@dataclass(frozen=True)
class TrajectoryFile:
    """What :func:`write_trajectory` wrote (``written`` False: a diagnostic says why)."""

    path: str
    written: bool
    n_rows: int
    diagnostics: tuple = ()


def write_trajectory(path, result, *, period: float | None = None, inputs=()) -> TrajectoryFile:
    """Write the joint trajectory to ``path`` atomically: CSV (``.csv``) or NPZ (``.npz``).

    CSV: a header row :data:`COLUMNS`, then one row per servo tick.  NPZ: arrays
    ``t``, ``rho``, ``rho_dot``, ``rho_ddot``, ``line``, and ``period``,
    ``source_sha256``, ``machine_sha256``.  Another suffix (``IO005``) or an
    unreachable sample (``PT005``) writes nothing and says so in ``diagnostics``;
    writing over one of ``inputs`` raises :class:`~orthopost.outputs.atomic.OutputRefused`.
    """
    from ..diagnostics import make
    from .atomic import atomic_write

    name = os.fspath(path)
    suffix = os.path.splitext(name)[1].lower()
    if suffix not in (".csv", ".npz"):
        return TrajectoryFile(name, False, 0, (make(
            "IO005", f"joint trajectory file must end in .csv or .npz: {name}", file=name),))
    if not np.isfinite(result.joints.rho).all():
        return TrajectoryFile(name, False, 0, (make(
            "PT005", "joint trajectory not written: some samples are unreachable",
            file=result.source.path),))
    tr = joint_trajectory(result, period)
    if suffix == ".csv":
        def write(f):
            f.write((",".join(COLUMNS) + "\n").encode("ascii"))
            for j in range(0, len(tr), _CHUNK):
                f.write(_csv_bytes(tr, j, j + _CHUNK))
    else:
        def write(f):
            np.savez_compressed(f, t=tr.t, rho=tr.rho, rho_dot=tr.rho_dot, rho_ddot=tr.rho_ddot,
                                line=tr.line, period=np.float64(tr.period),
                                source_sha256=np.str_(result.source.sha256),
                                machine_sha256=np.str_(result.machine.sha256))
    atomic_write(path, write, inputs=inputs)
    return TrajectoryFile(name, True, len(tr))


class TrajectoryWriter:
    """Write the joint trajectory chunk by chunk (the chunk contract of ``orthopost.stream``).

    ``add(chunk)`` for each chunk in program order (a whole-program Result is the
    one chunk of its program), then ``close(summary)``; ``abort()`` leaves no
    file and ``path`` as it was.  A chunk's ticks are those before the arrival at
    its last sample (the ticks at and after it need the next chunk's dwells); the
    last chunk's run to the program's end.  CSV rows go to the temporary file as
    they come; NPZ columns are spooled beside it and zipped at the close.  The
    output equals :func:`write_trajectory`'s on the whole program, however it is
    cut (CSV byte for byte; NPZ array for array).

    An unreachable sample (``PT005``) or another suffix than .csv / .npz (``IO005``)
    writes nothing: ``close`` returns a :class:`TrajectoryFile` with ``written``
    False and the diagnostic.  Writing over one of ``inputs`` raises
    :class:`~orthopost.outputs.atomic.OutputRefused` at once.
    """

    def __init__(self, path, *, period: float | None = None, inputs=()):
        from .atomic import check_not_input

        self.path = os.fspath(path)
        check_not_input(self.path, inputs)
        self.inputs = tuple(inputs)
        self.suffix = os.path.splitext(self.path)[1].lower()
        self._period = period
        self._refused = None  # the diagnostic that stops the file
        if self.suffix not in (".csv", ".npz"):
            from ..diagnostics import make

            self._refused = make("IO005", "joint trajectory file must end in .csv or .npz: "
                                 f"{self.path}", file=self.path)
        self._cm = self._f = None
        self._spools: dict = {}
        self._rows = 0
        self._next_tick = 0
        self._carry = None  # (arrival time, dwell total, dwell line) at the latest sample
        self._sha = None
        self._done = False

    # -- chunks ------------------------------------------------------------------------
    def _open(self, result):
        from .atomic import atomic_open

        self._cm = atomic_open(self.path, inputs=self.inputs)
        self._f = self._cm.__enter__()
        if self.suffix == ".csv":
            self._f.write((",".join(COLUMNS) + "\n").encode("ascii"))
        else:
            import tempfile

            folder = os.path.dirname(os.path.abspath(self.path))
            for name in ("t", "rho", "rho_dot", "rho_ddot", "line"):
                self._spools[name] = tempfile.TemporaryFile(dir=folder)
        self._sha = (result.source.sha256, result.machine.sha256)

    def add(self, chunk) -> None:
        """Write the ticks of the next chunk (see the class docstring)."""
        from ..diagnostics import make

        if self._done:
            raise ValueError("TrajectoryWriter: add() after close() or abort()")
        if self._refused is not None:
            return
        if not np.isfinite(chunk.joints.rho).all():
            self._refused = make("PT005", "joint trajectory not written: some samples are "
                                 "unreachable", file=chunk.source.path)
            return
        try:
            self._add(chunk)
        except BaseException:
            self.abort()
            raise

    def _add(self, chunk):
        period = float(chunk.machine.motion.servo_period if self._period is None else self._period)
        if not period > 0:
            raise ValueError(f"period must be > 0, got {period}")
        self._period = period
        if self._f is None:
            self._open(chunk)
        smp, plan, tp = chunk.samples, chunk.plan, chunk.toolpath
        n = len(smp)
        if n == 0:
            return
        span = getattr(chunk, "span", None)
        first = span is None or span.first_segment == 0
        last = span is None or span.last
        t = np.array(plan.t)
        dw = np.array(smp.dwell)
        lines = _dwell_lines(smp, tp)
        if not first:  # sample 0 is the previous chunk's last: its arrival, all its dwells
            t0, dw0, line0 = self._carry
            t[0] = t0
            own = np.flatnonzero((tp.kind == SegmentKind.DWELL) & (smp.seg_first == 1))
            total = dw0
            for d in own:  # in program order, as densify accumulates them
                total += float(tp.dwell[d])
            dw[0] = total
            lines[0] = lines[0] if own.size else line0
        self._carry = (float(t[-1]), float(dw[-1]), int(lines[-1]))
        if last:
            stop = _tick_count(float(plan.cycle_time), period)
        else:  # the ticks before the arrival at the last sample
            stop = int(np.ceil(t[-1] / period))
            while stop > 0 and (stop - 1) * period >= t[-1]:
                stop -= 1
            while stop * period < t[-1]:
                stop += 1
        for j in range(self._next_tick, stop, _CHUNK):
            tg = np.arange(j, min(j + _CHUNK, stop)) * period
            tr = Trajectory(tg, *_state(chunk, tg, t=t, dw=dw, dwell_line=lines), period)
            self._write(tr)
        self._next_tick = max(self._next_tick, stop)

    def _write(self, tr: Trajectory):
        self._rows += len(tr)
        if self.suffix == ".csv":
            self._f.write(_csv_bytes(tr, 0, len(tr)))
            return
        for name in ("t", "rho", "rho_dot", "rho_ddot"):
            self._spools[name].write(np.ascontiguousarray(getattr(tr, name), np.float64).tobytes())
        self._spools["line"].write(np.ascontiguousarray(tr.line, np.int32).tobytes())

    def close(self, summary=None) -> TrajectoryFile:
        """Finish the file and rename it over ``path`` (``summary`` is not needed: the
        last chunk knows the program's end)."""
        if self._done:
            raise ValueError("TrajectoryWriter: close() after close() or abort()")
        if self._refused is not None:
            self.abort()
            return TrajectoryFile(self.path, False, 0, (self._refused,))
        try:
            if self._f is None:  # no chunk at all (nothing ran): an empty trajectory
                raise ValueError("TrajectoryWriter: close() before any add()")
            if self.suffix == ".npz":
                self._zip()
            self._done = True
            self._cm.__exit__(None, None, None)
        except BaseException:
            self.abort()
            raise
        self._close_spools()
        return TrajectoryFile(self.path, True, self._rows)

    def _zip(self):
        """The spooled columns as ``np.savez_compressed`` lays them out."""
        import zipfile

        from numpy.lib import format as npformat

        k = self._rows
        shapes = {"t": (k,), "rho": (k, 3), "rho_dot": (k, 3), "rho_ddot": (k, 3), "line": (k,)}
        dtypes = {"line": np.dtype(np.int32)}
        with zipfile.ZipFile(self._f, mode="w", compression=zipfile.ZIP_DEFLATED,
                             allowZip64=True) as zf:
            for name, shape in shapes.items():
                dt = dtypes.get(name, np.dtype(np.float64))
                with zf.open(name + ".npy", "w", force_zip64=True) as out:
                    npformat.write_array_header_1_0(out, {"descr": npformat.dtype_to_descr(dt),
                                                          "fortran_order": False, "shape": shape})
                    sp = self._spools[name]
                    sp.seek(0)
                    while True:
                        block = sp.read(1 << 22)
                        if not block:
                            break
                        out.write(block)
            extra = {"period": np.float64(self._period), "source_sha256": np.str_(self._sha[0]),
                     "machine_sha256": np.str_(self._sha[1])}
            for name, value in extra.items():
                with zf.open(name + ".npy", "w", force_zip64=True) as out:
                    npformat.write_array(out, np.asanyarray(value), allow_pickle=False)

    def _close_spools(self):
        for sp in self._spools.values():
            with contextlib.suppress(OSError):
                sp.close()
        self._spools = {}

    def abort(self) -> None:
        """Drop the file: nothing is written, ``path`` keeps its old content."""
        if self._done:
            return
        self._done = True
        self._close_spools()
        if self._cm is not None:
            exc = RuntimeError("trajectory aborted")
            with contextlib.suppress(RuntimeError):
                self._cm.__exit__(RuntimeError, exc, None)


def read_trajectory(path) -> Trajectory:
    """Read a file written by :func:`write_trajectory` (CSV or NPZ)."""
    if os.fspath(path).lower().endswith(".npz"):
        with np.load(path) as z:
            return Trajectory(z["t"], z["rho"], z["rho_dot"], z["rho_ddot"], z["line"],
                              float(z["period"]))
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    period = float(a[1, 0] - a[0, 0]) if len(a) > 1 else float("nan")
    return Trajectory(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10], a[:, 10].astype(np.int32), period)
