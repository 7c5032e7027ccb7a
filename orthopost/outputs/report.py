"""The JSON report: one object per checked file plus a run summary.

The schema is published as ``orthopost/outputs/schemas/report.schema.json``
(rendered in docs/reports.md).  Reports are deterministic: no wall-clock
times, keys in a fixed order, floats as Python's shortest repr.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .._version import __version__
from ..diagnostics import Severity

__all__ = ["REPORT_VERSION", "INPUT_PREFIXES", "verdict", "file_report", "run_report", "report_bytes"]

REPORT_VERSION = 1

#: Diagnostic code prefixes that mean "bad input" (exit 2) rather than "a check failed" (exit 1).
INPUT_PREFIXES = ("IO", "MF", "GC")
#: ... except these, which are about outputs that could not be written: the file is then
#: "error" (orthopost could not finish it), not bad input
OUTPUT_CODES = ("IO004", "IO005")


def verdict(diagnostics) -> str:
    """``"invalid"`` (an input error), ``"error"`` (orthopost could not finish the file:
    time limit, crash, internal error, an output that could not be written),
    ``"fail"`` (a check error) or ``"pass"``."""
    errors = [d for d in diagnostics if d.severity >= Severity.ERROR]
    if any(d.code.startswith(INPUT_PREFIXES) and d.code not in OUTPUT_CODES for d in errors):
        return "invalid"
    if any(d.code.startswith("RN") or d.code in OUTPUT_CODES for d in errors):
        return "error"
    return "fail" if errors else "pass"


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _nanmax(a, axis=None):
    a = np.asarray(a, dtype=float)
    if a.size == 0 or np.all(np.isnan(a)):
        return None if axis is None else [None] * a.shape[1]
    with np.errstate(invalid="ignore"):
        r = np.nanmax(a, axis=axis)
    return _f(r) if axis is None else [_f(v) for v in r]


def _nanmin(a, axis=None):
    a = np.asarray(a, dtype=float)
    if a.size == 0 or np.all(np.isnan(a)):
        return None if axis is None else [None] * a.shape[1]
    r = np.nanmin(a, axis=axis)
    return _f(r) if axis is None else [_f(v) for v in r]


def extrema(result) -> dict:
    """The report's extrema of one Result (a whole program or a chunk)."""
    j, plan, m = result.joints, result.plan, result.machine
    u = getattr(plan, "utilisation", None)
    jerk_checked = u is not None and u.jerk_checked
    return {
        "psi_min": _nanmin(j.psi[:, 0]),
        "psi_max": _nanmax(j.psi[:, 2]),
        "kappa_max": _nanmax(j.kappa),
        "rho_min": _nanmin(j.rho, axis=0),
        "rho_max": _nanmax(j.rho, axis=0),
        "alpha_max_deg": _f(np.degrees(_nanmax(np.abs(j.alpha)) or 0.0)),
        "stress_max": _nanmax(j.stress),
        "velocity_utilisation": _nanmax(np.abs(plan.rho_dot) / m.velocity_max, axis=0),
        "acceleration_utilisation": (None if plan.mode == "constant" else
                                     _nanmax(np.abs(plan.rho_ddot) / m.acceleration_max, axis=0)),
        # the jerk-limited law (--jerk-limit) verifies jerk: its finite-difference peaks
        "jerk_checked": bool(jerk_checked),
        "jerk_utilisation": [_f(v) for v in u.jerk] if jerk_checked else None,
    }


def file_report(result) -> dict:
    """The report object of one file: a whole-file pipeline Result, or the
    ``orthopost.stream.Summary`` of a streamed run (the same object for the same program)."""
    if hasattr(result, "n_samples"):  # a Summary
        n_samples, mode, cycle = result.n_samples, result.mode, result.cycle_time
        ext, segments = result.extrema, result.segments
    else:
        n_samples, mode, cycle = len(result.samples), result.plan.mode, result.plan.cycle_time
        ext = extrema(result) if n_samples else None
        segments = len(result.toolpath)
    checks = []
    for c in result.checks:
        errs = [d for d in c.diagnostics if d.severity >= Severity.ERROR]
        warns = [d for d in c.diagnostics if d.severity == Severity.WARNING]
        checks.append({"name": c.name, "title": c.title, "applicable": c.applicable,
                       "passed": c.passed, "errors": len(errs), "warnings": len(warns)})
    diags = result.diagnostics
    return {
        "file": result.source.path,
        "sha256": result.source.sha256,
        "verdict": verdict(diags),
        "segments": segments,
        "samples": n_samples,
        "feed_mode": mode,
        "cycle_time": _f(cycle),
        "checks": checks,
        "extrema": ext,
        "diagnostics": [d.to_dict() for d in diags],
    }


def invalid_file_report(path: str, diagnostics, sha256: str | None = None) -> dict:
    """The report object of a file that could not be run at all (e.g. unreadable)."""
    return {"file": path, "sha256": sha256, "verdict": verdict(diagnostics) if diagnostics else "error",
            "segments": 0, "samples": 0, "feed_mode": None, "cycle_time": None, "checks": [],
            "extrema": None, "diagnostics": [d.to_dict() for d in diagnostics]}


def run_report(files: list[dict], machine) -> dict:
    """The whole report: machine, one object per file, summary."""
    count = {"pass": 0, "fail": 0, "invalid": 0, "error": 0}
    errors = warnings = 0
    for f in files:
        count[f["verdict"]] += 1
        for d in f["diagnostics"]:
            errors += d["severity"] == "error"
            warnings += d["severity"] == "warning"
    return {
        "orthopost": __version__,
        "report_version": REPORT_VERSION,
        "machine": {"name": machine.name, "source": machine.source, "sha256": machine.sha256},
        "files": files,
        "summary": {"files": len(files), "passed": count["pass"], "failed": count["fail"],
                    "invalid": count["invalid"], "unfinished": count["error"], "errors": errors,
                    "warnings": warnings},
    }


def report_bytes(report: dict) -> bytes:
    """Deterministic JSON encoding of a report (UTF-8, sorted nothing, 2-space indent)."""
    return (json.dumps(report, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")
