"""Load and validate machine files (TOML).

A machine file overlays the embedded default ``orthoglide.toml``: it gives the
keys it changes.  Every problem is a :class:`~orthopost.diagnostics.Diagnostic`
naming the key (``MF`` codes); the loader never raises on bad user input.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..diagnostics import Diagnostic, has_errors, make
from .model import SECTIONS, Machine

__all__ = ["load_machine", "default_machine", "DEFAULT_MACHINE_FILE"]

DEFAULT_MACHINE_FILE = "orthoglide.toml"
_TOP_KEYS = {"name": str, "description": str}


def _default_bytes() -> bytes:
    return resources.files(__package__).joinpath(DEFAULT_MACHINE_FILE).read_bytes()


def _locate(text: str, section: str | None, key: str) -> int | None:
    """Best-effort 1-based line of ``key`` in ``section`` (tomllib gives no positions)."""
    current = None
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        m = re.match(r"\[\s*([A-Za-z0-9_.-]+)\s*\]", line)
        if m:
            current = m.group(1)
            if section is None and current == key:  # a whole table, e.g. an unknown [section]
                return no
            continue
        if current == section and re.match(rf"{re.escape(key)}\s*=", line):
            return no
    return None


class _Checker:
    """Validates one value by the ``kind`` of its field metadata."""

    def __init__(self, file: str, text: str):
        self.file, self.text, self.diagnostics = file, text, []

    def err(self, code: str, section: str | None, key: str, message: str) -> None:
        dotted = f"{section}.{key}" if section else key
        self.diagnostics.append(make(
            code, f"{dotted}: {message}", file=self.file,
            line=_locate(self.text, section, key), key=dotted))

    def number(self, section, key, v, unit) -> float | None:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err("MF003", section, key, f"expected a number ({unit or 'no unit'}), got {v!r}")
            return None
        v = float(v)
        if not math.isfinite(v):
            self.err("MF004", section, key, f"must be finite, got {v}")
            return None
        return v

    def vec(self, section, key, v, unit, n=3) -> tuple | None:
        if not isinstance(v, list) or len(v) != n:
            self.err("MF003", section, key, f"expected a list of {n} numbers ({unit}), got {v!r}")
            return None
        out = [self.number(section, key, x, unit) for x in v]
        return None if any(x is None for x in out) else tuple(out)

    def check(self, section: str, key: str, v, meta):
        kind, unit = meta["kind"], meta["unit"]
        if kind in ("positive", "nonnegative"):
            x = self.number(section, key, v, unit)
            if x is None:
                return None
            if x < 0 or (kind == "positive" and x == 0):
                self.err("MF004", section, key,
                         f"must be {'> 0' if kind == 'positive' else '>= 0'} {unit}, got {x:g}")
                return None
            return x * meta["scale"]
        if kind in ("vec3", "vec3+", "unit3"):
            x = self.vec(section, key, v, unit)
            if x is None:
                return None
            if kind == "vec3+" and min(x) <= 0:
                self.err("MF004", section, key, f"every component must be > 0 {unit}, got {list(x)}")
                return None
            if kind == "unit3" and abs(np.linalg.norm(x) - 1) > 1e-9:
                self.err("MF006", section, key, f"must be a unit vector, |v| = {np.linalg.norm(x):.6g}")
                return None
            return x
        if kind in ("axes3", "rotation"):
            if not isinstance(v, list) or len(v) != 3:
                self.err("MF003", section, key, f"expected 3 rows of 3 numbers, got {v!r}")
                return None
            rows = [self.vec(section, key, r, unit) for r in v]
            if any(r is None for r in rows):
                return None
            m = np.array(rows)
            if np.abs(np.linalg.norm(m, axis=1) - 1).max() > 1e-9:
                self.err("MF006", section, key, "every row must be a unit vector")
                return None
            if kind == "axes3" and np.abs(np.diag(m)).max() > 1e-9:
                self.err("MF006", section, key, "u_i must be perpendicular to e_i (row i, column i = 0)")
                return None
            if kind == "rotation" and (np.abs(m @ m.T - np.eye(3)).max() > 1e-9
                                       or np.linalg.det(m) < 0):
                self.err("MF006", section, key, "must be a proper rotation (orthonormal rows, det = +1)")
                return None
            return tuple(rows)
        if kind == "letters3":
            if (not isinstance(v, list) or len(v) != 3
                    or not all(isinstance(c, str) and re.fullmatch(r"[A-Za-z]", c) for c in v)
                    or len({c.upper() for c in v}) != 3):
                self.err("MF003", section, key, f"expected 3 different single letters, got {v!r}")
                return None
            if {c.upper() for c in v} & set("FGMNOPT"):
                self.err("MF004", section, key, "axis letters cannot be F, G, M, N, O, P or T")
                return None
            return tuple(c.upper() for c in v)
        if kind in ("digits", "count"):
            lo, hi = (0, 9) if kind == "digits" else (0, 10**9)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                wrong_type = isinstance(v, bool) or not isinstance(v, int)
                self.err("MF003" if wrong_type else "MF004", section, key,
                         f"expected a whole number from {lo} to {hi}, got {v!r}")
                return None
            return v
        if kind == "bool":
            if not isinstance(v, bool):
                self.err("MF003", section, key, f"expected true or false, got {v!r}")
                return None
            return v
        if kind == "text":
            if not isinstance(v, str):
                self.err("MF003", section, key, f"expected a string, got {v!r}")
                return None
            return v
        raise AssertionError(f"unknown field kind {kind}")  # pragma: no cover


def _cross_checks(m: Machine, chk: _Checker) -> None:
    """Relations between values: ordered limits, a usable home pose."""
    pairs = [
        ("joints", "stroke_min", "stroke_max", m.joints.stroke_min, m.joints.stroke_max),
        ("limits", "psi_min", "psi_max", (m.limits.psi_min,), (m.limits.psi_max,)),
        ("workspace", "prescribed_min", "prescribed_max", m.workspace.prescribed_min,
         m.workspace.prescribed_max),
    ]
    for section, lo_key, hi_key, lo, hi in pairs:
        if any(a >= b for a, b in zip(lo, hi)):
            chk.err("MF005", section, lo_key, f"must be below {section}.{hi_key} ({list(lo)} vs {list(hi)})")
    lim = m.limits
    if lim.kappa_max < 1:
        chk.err("MF004", "limits", "kappa_max", f"must be >= 1, got {lim.kappa_max:g}")
    # at the isotropic (home) pose J = I: every psi is 1, so the bounds must admit 1
    if not lim.psi_min <= 1.0 <= lim.psi_max:
        key = "psi_min" if lim.psi_min > 1.0 else "psi_max"
        chk.err("MF007", "limits", key, f"psi bounds [{lim.psi_min:g}, {lim.psi_max:g}] exclude the "
                "home pose, where every transmission factor is 1")
    if not lim.alpha_max < np.pi / 2:
        chk.err("MF004", "limits", "alpha_max",
                f"must be below 90 deg (a parallelogram singularity), got {np.degrees(lim.alpha_max):g}")
    if not lim.serial_margin < 1.0:
        chk.err("MF004", "limits", "serial_margin",
                f"must be below 1 (n_i.e_i is at most 1), got {lim.serial_margin:g}")
    if not lim.parallel_margin < 1.0:
        chk.err("MF004", "limits", "parallel_margin",
                f"must be below 1 (|det N| is 1 at the home pose), got {lim.parallel_margin:g}")
    L = m.geometry.leg_length
    lo, hi = np.array(m.joints.stroke_min), np.array(m.joints.stroke_max)
    if np.any(lo > L) or np.any(hi < L):
        chk.err("MF007", "joints", "stroke_min",
                f"the isotropic (home) pose rho_i = L = {L:g} mm lies outside the strokes")
    box = np.array([m.workspace.prescribed_min, m.workspace.prescribed_max])
    # every corner of the prescribed cube must be within every leg's reach:
    # leg i reaches p when the two other coordinates satisfy p_j^2 + p_k^2 <= L^2
    corners = np.array([[box[i, 0], box[j, 1], box[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    sq = corners**2
    reach = np.stack([sq[:, 1] + sq[:, 2], sq[:, 0] + sq[:, 2], sq[:, 0] + sq[:, 1]], axis=1)
    if np.any(reach > L * L):
        far = corners[np.argmax(reach.max(axis=1))]
        chk.err("MF004", "workspace", "prescribed_max",
                f"the prescribed cube's corner {far.round(3).tolist()} mm is beyond the legs' "
                f"reach (L = {L:g} mm)")


def _build(data: dict, file: str, text: str, base: Machine | None) -> tuple[Machine | None, list[Diagnostic]]:
    chk = _Checker(file, text)
    base = base or Machine()
    kwargs = {}
    for key, value in data.items():
        if key in _TOP_KEYS:
            if not isinstance(value, str):
                chk.err("MF003", None, key, f"expected a string, got {value!r}")
            else:
                kwargs[key] = value
        elif key in SECTIONS:
            if not isinstance(value, dict):
                chk.err("MF003", None, key, f"expected a [{key}] table")
                continue
            cls = SECTIONS[key]
            known = {f.name: f for f in fields(cls)}
            current = {f.name: getattr(getattr(base, key), f.name) for f in fields(cls)}
            for k, v in value.items():
                if k not in known:
                    chk.err("MF002", key, k, f"unknown key (known: {', '.join(known)})")
                    continue
                checked = chk.check(key, k, v, known[k].metadata)
                if checked is not None:
                    current[k] = checked
            kwargs[key] = cls(**current)
        else:
            chk.err("MF002", None, key, f"unknown key or section (known: {', '.join([*_TOP_KEYS, *SECTIONS])})")
    machine = Machine(**{**{s: getattr(base, s) for s in SECTIONS}, "name": base.name,
                         "description": base.description, **kwargs})
    _cross_checks(machine, chk)
    return machine, chk.diagnostics


def _parse(raw: bytes, file: str, base: Machine | None):
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return None, [make("IO002", f"machine file is not UTF-8 ({exc.reason} at byte {exc.start})", file=file)]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+), column (\d+)", str(exc))
        return None, [make("MF001", f"invalid TOML: {exc}", file=file,
                           line=int(m.group(1)) if m else None, column=int(m.group(2)) if m else None)]
    machine, diags = _build(data, file, text, base)
    if has_errors(diags):
        return None, diags
    return replace(machine, source=file, sha256=hashlib.sha256(raw).hexdigest()), diags


_DEFAULT: Machine | None = None


def default_machine() -> Machine:
    """The embedded ``orthoglide`` machine (validated like any file; cached)."""
    global _DEFAULT
    if _DEFAULT is None:
        machine, diags = _parse(_default_bytes(), f"<embedded {DEFAULT_MACHINE_FILE}>", None)
        if machine is None or diags:  # pragma: no cover - the package ships a valid file
            raise RuntimeError("embedded machine file is invalid: " + "; ".join(d.format() for d in diags))
        _DEFAULT = machine
    return _DEFAULT


def load_machine(path: str | Path | None = None, *, text: str | None = None
                 ) -> tuple[Machine | None, list[Diagnostic]]:
    """Load a machine file over the embedded default.

    Parameters
    ----------
    path : path-like or None
        TOML machine file; ``None`` gives the embedded default.
    text : str, optional
        TOML text to use instead of reading ``path`` (``path`` then only names it).

    Returns
    -------
    machine : Machine or None
        ``None`` when an error-level diagnostic was found.
    diagnostics : list of Diagnostic
        Warnings (unknown keys) and errors, each naming its key.
    """
    if path is None and text is None:
        return default_machine(), []
    name = str(path) if path is not None else "<machine>"
    if text is not None:
        raw = text.encode("utf-8")
    else:
        try:
            raw = Path(path).read_bytes()
        except OSError as exc:
            return None, [make("IO001", f"cannot read machine file: {exc.strerror}", file=name)]
    return _parse(raw, name, default_machine())
