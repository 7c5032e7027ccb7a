"""Diagnostics: problems in the user's program or machine file, as data.

A :class:`Diagnostic` is a record, never an exception: every stage returns the
diagnostics it found beside its output, so one run reports every problem of a
file.  Exceptions are reserved for misuse of the library and for bugs.

Every diagnostic has a code from :data:`CODES`, the single table that the docs
(``docs/diagnostics.md``) are rendered from.  Codes are grouped by the stage
that raises them:

======  ==========================================================
prefix  stage
======  ==========================================================
``IO``  reading files (encoding, missing file, refused output)
``MF``  machine file (TOML syntax, keys, values)
``GC``  G-code syntax and interpretation
``RC``  reachability (inverse kinematics domain, strokes)
``CN``  conditioning (transmission factors, condition number)
``AV``  actuator velocity / acceleration / jerk
``BS``  parallelogram bar stress and buckling
``PT``  time law and outputs (short blocks, plan verification)
``RN``  running a batch: time limits, worker crashes, internal errors
``WS``  workspace margin (information)
``CL``  collisions with fixture and stock meshes
======  ==========================================================
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

__all__ = [
    "Severity",
    "Diagnostic",
    "CodeInfo",
    "CODES",
    "make",
    "has_errors",
    "sort_key",
]


class Severity(enum.IntEnum):
    """How bad a diagnostic is.  ``ERROR`` fails ``orthopost check`` (exit 1)."""

    INFO = 0
    WARNING = 1
    ERROR = 2

    def __str__(self) -> str:  # "error", "warning", "info"
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class CodeInfo:
    """One row of the diagnostic code table."""

    code: str
    severity: Severity
    title: str
    check: str  # the check (JUnit test case) this code belongs to


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One problem found in a program or machine file.

    Attributes
    ----------
    code : str
        Key into :data:`CODES`, e.g. ``"RC002"``.
    severity : Severity
    message : str
        One sentence for a person, with the measured value and the limit.
    file : str or None
        Source path as given by the user (``"<stdin>"`` for a pipe).
    line, column : int or None
        1-based position in ``file``; ``column`` points at the offending word.
    text : str or None
        The offending source text (a word, or the line), for context.
    first_sample, worst_sample, last_sample : int or None
        Sample indices (into ``PathSamples``) of the violating run.
    value, limit : float or None
        Measured value at ``worst_sample`` and the limit it breaks, in ``unit``.
    unit : str or None
    time : float or None
        Planned machine time of ``worst_sample`` (s), once the time law ran.
    key : str or None
        Machine-file key the diagnostic is about (``MF`` codes).
    """

    code: str
    severity: Severity
    message: str
    file: str | None = None
    line: int | None = None
    column: int | None = None
    text: str | None = None
    first_sample: int | None = None
    worst_sample: int | None = None
    last_sample: int | None = None
    value: float | None = None
    limit: float | None = None
    unit: str | None = None
    time: float | None = None
    key: str | None = None

    @property
    def check(self) -> str:
        """Name of the check this diagnostic belongs to (``CODES[code].check``)."""
        return CODES[self.code].check

    def location(self) -> str:
        """``file:line:column`` (parts that are unknown are left out)."""
        parts = [self.file or "<input>"]
        if self.line is not None:
            parts.append(str(self.line))
            if self.column is not None:
                parts.append(str(self.column))
        return ":".join(parts)

    def format(self) -> str:
        """The compiler-style one-line form: ``file:line:col: error RC002: message``."""
        return f"{self.location()}: {self.severity} {self.code}: {self.message}"

    def with_(self, **changes) -> "Diagnostic":
        """A copy with some fields changed (e.g. ``time`` once it is known)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready mapping (``None`` fields kept, so the schema is fixed)."""
        return {
            "code": self.code,
            "severity": str(self.severity),
            "check": self.check,
            "message": self.message,
            "file": self.file,
            "line": self.line,
            "column": self.column,
            "text": self.text,
            "first_sample": self.first_sample,
            "worst_sample": self.worst_sample,
            "last_sample": self.last_sample,
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "time": self.time,
            "key": self.key,
        }


def _table(*rows: tuple[str, Severity, str, str]) -> dict[str, CodeInfo]:
    table = {}
    for code, sev, check, title in rows:
        if code in table:  # pragma: no cover - guards the table itself
            raise ValueError(f"duplicate diagnostic code {code}")
        table[code] = CodeInfo(code, sev, title, check)
    return table


E, W, I = Severity.ERROR, Severity.WARNING, Severity.INFO

#: The diagnostic code table.  Stages append codes here (and only here).
CODES: dict[str, CodeInfo] = _table(
    # -- input files
    ("IO001", E, "input", "file cannot be read"),
    ("IO002", E, "input", "file is not valid UTF-8 text"),
    ("IO003", E, "input", "file contains NUL bytes or binary data"),
    ("IO004", E, "output", "output would overwrite an input file"),
    ("IO005", E, "output", "output cannot be written"),
    ("IO006", E, "input", "file is not a readable MCAP trace"),
    ("IO007", E, "input", "input file too large"),
    # -- machine file
    ("MF001", E, "machine", "machine file is not valid TOML"),
    ("MF002", W, "machine", "unknown key in machine file"),
    ("MF003", E, "machine", "value has the wrong type"),
    ("MF004", E, "machine", "value out of range (zero, negative, NaN or infinite)"),
    ("MF005", E, "machine", "reversed limits (lower bound above upper bound)"),
    ("MF006", E, "machine", "vector is not a unit vector / axes not orthonormal"),
    ("MF007", E, "machine", "home (isotropic) pose is singular or outside the strokes"),
    # -- G-code
    ("GC001", E, "gcode", "unknown or malformed word"),
    ("GC002", E, "gcode", "bad number"),
    ("GC003", E, "gcode", "word repeated in one block"),
    ("GC004", E, "gcode", "two words of one modal group in one block"),
    ("GC005", E, "gcode", "unsupported G-code or M-code"),
    ("GC006", E, "gcode", "feed move with no feed rate set"),
    ("GC007", E, "gcode", "arc specification is invalid"),
    ("GC008", E, "gcode", "arc end radius differs from start radius"),
    ("GC009", E, "gcode", "unterminated or nested comment"),
    ("GC010", E, "gcode", "line too long"),
    ("GC011", W, "gcode", "program has no motion"),
    ("GC012", W, "gcode", "words after the program end are ignored"),
    ("GC013", E, "gcode", "motion word without coordinates"),
    ("GC014", E, "gcode", "expression or parameter error"),
    ("GC015", E, "gcode", "control flow error (O-word)"),
    ("GC016", E, "gcode", "loop or call limit reached"),
    ("GC017", E, "gcode", "file access refused (outside the search path)"),
    ("GC018", E, "gcode", "tool table error"),
    ("GC019", E, "gcode", "coordinate system or offset error"),
    ("GC020", E, "gcode", "canned cycle error"),
    ("GC021", I, "gcode", "message from the program (MSG comment)"),
    ("GC022", W, "gcode", "program ends without M2, M30 or a closing %"),
    ("GC023", E, "gcode", "path needs more samples than the limit (a coordinate far too large?)"),
    # -- reachability
    ("RC001", E, "reach", "point outside the inverse-kinematics domain (a leg cannot reach)"),
    ("RC002", E, "reach", "actuator stroke exceeded"),
    ("RC003", E, "reach", "too close to a serial singularity (leg perpendicular to its axis)"),
    ("RC004", E, "reach", "too close to a parallel singularity (legs nearly coplanar)"),
    # -- conditioning
    ("CN001", E, "conditioning", "velocity transmission factor outside the psi bounds"),
    ("CN002", E, "conditioning", "condition number above the kappa limit"),
    ("CN003", W, "conditioning", "parallelogram angle beyond its design limit"),
    # -- actuators
    ("AV001", E, "actuator-velocity", "actuator velocity limit exceeded at the programmed feed"),
    ("AV002", E, "actuator-acceleration", "actuator acceleration limit exceeded"),
    ("AV003", E, "actuator-jerk", "actuator jerk limit exceeded"),
    ("AV004", W, "actuator-velocity", "feed reduced below the programmed feed to respect an actuator limit"),
    # -- bar stress
    ("BS001", E, "bar-stress", "bar stress above the allowable stress"),
    ("BS002", E, "bar-stress", "compressive bar force above the Euler buckling load"),
    # -- running (batch): orthopost's own failures on one file
    ("RN001", E, "run", "time limit exceeded on this file"),
    ("RN002", E, "run", "worker process died on this file"),
    ("RN003", E, "run", "internal error in orthopost on this file"),
    # -- plan and outputs
    ("PT001", W, "plan", "block shorter than the servo period"),
    ("PT002", E, "plan", "planned trajectory fails verification"),
    ("PT003", E, "plan", "joint-space program deviates beyond the chord tolerance"),
    ("PT004", E, "plan", "joint-space program drives an actuator beyond its velocity limit"),
    ("PT005", E, "output", "joint-space program cannot be written or read back as planned"),
    # -- collisions with the fixture / stock (orthopost.geometry)
    ("WS001", I, "workspace-margin", "smallest margin to the well-conditioned workspace edge"),
    ("CL001", E, "collision", "a machine body (bar, carriage or tool) touches the fixture or stock"),
    ("CL002", E, "collision", "fixture or stock file cannot be read as a mesh"),
    ("CL003", W, "collision", "fixture or stock mesh is not watertight (checked as a thin shell)"),
)
del E, W, I


def make(code: str, message: str, severity: Severity | None = None, **fields) -> Diagnostic:
    """Build a diagnostic; its severity defaults to the code table's."""
    info = CODES[code]  # KeyError here is a bug in orthopost, not user error
    return Diagnostic(code, info.severity if severity is None else severity, message, **fields)


def has_errors(diagnostics) -> bool:
    """True if any diagnostic is of ``ERROR`` severity."""
    return any(d.severity >= Severity.ERROR for d in diagnostics)


def sort_key(d: Diagnostic):
    """Stable report order: file, line, column, code."""
    return (d.file or "", d.line or 0, d.column or 0, d.code, d.first_sample or 0)
