"""Checks that need meshes and envelopes (orthopost.geometry): fixture and stock
interference (CL codes) and the margin to the well-conditioned workspace (WS001).

Both are opt-in: interference runs when fixtures are given, the margin when
asked for (``orthopost check`` asks by default); otherwise they do not apply.
"""

from __future__ import annotations

from ..diagnostics import make

__all__ = ["check_collision", "check_margin"]


def check_collision(ctx) -> list | None:
    if not ctx.fixtures:
        return None
    from ..geometry.interference import interference

    out = []
    for fx in ctx.fixtures:
        out.extend(interference(ctx.toolpath, ctx.samples, ctx.joints, ctx.machine, fx))
    return out


def check_margin(ctx) -> list | None:
    if not ctx.margin or len(ctx.samples) == 0:
        return None
    from ..geometry.workspace import _program_margin

    # program_margin without its (n,) array of every measured margin: only the worst is reported
    m = _program_margin(ctx, ctx.margin_to_beat, False)
    if m is None:
        return []
    return [make("WS001", m.message(), file=m.file, line=m.line, column=m.column,
                 first_sample=m.sample, worst_sample=m.sample, last_sample=m.sample,
                 value=float(m.value), limit=0.0, unit="mm")]
