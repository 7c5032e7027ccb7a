"""What every check shares: its inputs, its result, and turning masks into diagnostics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..diagnostics import Diagnostic, Severity, make
from .._runs import MAX_RUNS, runs

__all__ = ["CheckContext", "CheckResult", "axis_of", "screen_buffers", "diagnose_runs",
           "diagnose"]


@dataclass(frozen=True)
class CheckContext:
    """The stage outputs a check reads (toolpath, samples, joints, plan, machine),
    plus what opt-in checks need: fixture / stock meshes, whether to measure the
    workspace margin."""

    toolpath: object
    samples: object
    joints: object
    plan: object
    machine: object
    fixtures: tuple = ()
    margin: bool = False
    #: the smallest margin found so far elsewhere in the same program (mm; streamed chunks):
    #: the margin's ray casting runs only where this part's first-order worst could beat it
    margin_to_beat: float | None = None
    #: how many more diagnostics of a (code, unit) the program may still list (a streamed
    #: run's per-program cap, ``orthopost._runs.MAX_RUNS`` over its chunks); None: no limit
    #: but the check's own ``MAX_RUNS``.  Used by :func:`diagnose_runs`.
    room: dict | None = None


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check over one program.

    ``passed`` is False when any of its diagnostics is an error.  A check
    function returns ``None`` when it does not apply to the run.
    """

    name: str
    title: str
    diagnostics: tuple[Diagnostic, ...]
    #: False when the check does not apply to this run (e.g. accelerations under
    #: the constant-feed law, which has none); it then has no diagnostics.
    applicable: bool = True

    @property
    def passed(self) -> bool:
        return not any(d.severity >= Severity.ERROR for d in self.diagnostics)


class _LazyAxis:
    """``axis[w]``: the worst actuator (0..2) of sample ``w``, computed only for the
    samples a diagnostic is written for (the worst of each run), not for all n.

    ``badness3`` is the (n, 3) badness, or a function of ``w`` giving its row (3,)."""

    def __init__(self, badness3):
        self._b = badness3 if callable(badness3) else badness3.__getitem__

    def __getitem__(self, w) -> int:
        # np.argmax with NaN as -inf, on three Python floats (a few us per diagnostic less)
        b = [float(v) for v in self._b(w)]
        b = [-math.inf if v != v else v for v in b]
        return max(range(len(b)), key=b.__getitem__)  # the first of equal maxima


def axis_of(row) -> _LazyAxis:
    """``axis[w]`` for a check whose badness per actuator at sample ``w`` is ``row(w)`` (3,)
    (the worst of the three is computed by a compiled screen, ``checks/_kernels.py``)."""
    return _LazyAxis(row)


def diagnose(ctx: CheckContext, code: str, mask, badness, describe) -> list[Diagnostic]:
    """One diagnostic per run of ``mask`` (see :func:`orthopost._runs.runs`).

    ``describe(worst_sample) -> (message, value, limit, unit)`` words the run
    at its worst sample.
    """
    tp, smp = ctx.toolpath, ctx.samples
    first, last, worst = runs(np.asarray(mask), smp.segment, np.asarray(badness, dtype=float))
    out = []
    for k, (f, l, w) in enumerate(zip(first, last, worst)):
        if k == MAX_RUNS:
            out[-1] = out[-1].with_(message=out[-1].message
                                    + f" ({len(first) - MAX_RUNS} more such places not listed)")
            break
        seg = int(smp.segment[w])
        message, value, limit, unit = describe(int(w))
        out.append(make(code, message, file=tp.source.path, line=int(tp.line[seg]),
                        column=int(tp.column[seg]), first_sample=int(f), worst_sample=int(w),
                        last_sample=int(l), value=float(value), limit=float(limit), unit=unit))
    return out


def screen_buffers(q: int):
    """``(runs, values, count)`` for a compiled screen of ``q`` codes (checks/_kernels.py):
    room for the first ``MAX_RUNS`` runs of each code, which is all a check lists."""
    return (np.empty((q, 3, MAX_RUNS), dtype=np.int64), np.empty((q, MAX_RUNS)),
            np.empty(q, dtype=np.int64))


def diagnose_runs(ctx: CheckContext, code: str, runs, values, count, describe) -> list[Diagnostic]:
    """One diagnostic per run a compiled screen found, as :func:`diagnose` makes them.

    runs : (3, cap) int64, first, last and worst sample of the first runs; values : (cap,)
    the badness at each worst sample; count : how many runs in all.
    ``describe(worst_sample, badness) -> (message, value, limit, unit)``; past
    ``MAX_RUNS`` runs the last one listed says how many more there are.
    """
    tp, smp = ctx.toolpath, ctx.samples
    total = int(count)
    shown = min(total, MAX_RUNS, runs.shape[1])
    out = []
    if not shown:
        return out
    # Python ints and floats for all listed runs at once (numpy scalars one by one cost
    # microseconds per diagnostic, and a chunk may list hundreds)
    room = getattr(ctx, "room", None)
    if room is not None:  # the program's cap is (nearly) full: list fewer, count the rest
        unit = describe(int(runs[2, 0]), float(values[0]))[3]
        shown = max(1, min(shown, room.get((code, unit), MAX_RUNS)))
    first, last, worst = (runs[i, :shown].tolist() for i in range(3))
    segs = np.asarray(smp.segment)[runs[2, :shown]]
    lines, columns = np.asarray(tp.line)[segs].tolist(), np.asarray(tp.column)[segs].tolist()
    vals = values[:shown].tolist()
    path = tp.source.path
    for k in range(shown):
        message, value, limit, unit = describe(worst[k], vals[k])
        out.append(make(code, message, file=path, line=int(lines[k]), column=int(columns[k]),
                        first_sample=first[k], worst_sample=worst[k], last_sample=last[k],
                        value=float(value), limit=float(limit), unit=unit))
    if total > shown:
        out[-1] = out[-1].with_(message=out[-1].message
                                + f" ({total - shown} more such places not listed)")
    return out
