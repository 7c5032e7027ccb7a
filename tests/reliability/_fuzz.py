"""What every input must satisfy, and generators of inputs: shared by tests/reliability/test_fuzz.py
and bench/fuzz.py.

Invariants (docs/reliability.md):

- no exception escapes :func:`orthopost.gcode.interpret` or :func:`orthopost.check`: every
  problem is a diagnostic whose code is in :data:`orthopost.diagnostics.CODES`;
- every error diagnostic names the file it was given and a line ``1 <= line <= lines + 1``;
- a Toolpath without errors has finite coordinates;
- the Report's verdict follows from its diagnostics: ``invalid`` iff an IO/MF/GC error,
  else ``error`` iff an RN error, else ``fail`` iff any error, else ``pass``.

Generators: :func:`programs` (hypothesis, grammar-based: G0-G3 with IJK/R, F, comments, N,
units, modes, expressions, with mutations that make them near-valid) and :func:`mutate`
(byte-level mutations of a seed program, driven by a ``random.Random``).
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np

from orthopost.diagnostics import CODES, Severity
from orthopost.gcode import GcodeOptions
from orthopost.pipeline import Options

__all__ = ["KNOWN_BUGS", "known_bug", "FUZZ_GCODE", "FUZZ_OPTIONS", "check_toolpath", "check_report", "corpus", "mutate",
           "programs", "decode_and_interpret", "InvariantBroken"]

#: limits low enough that one input costs milliseconds (the limits themselves are tested in
#: test_limits.py at their defaults or scaled down)
FUZZ_GCODE = GcodeOptions(max_loop_iterations=500, max_blocks=20_000)
FUZZ_OPTIONS = Options(gcode=FUZZ_GCODE, max_samples=200_000)

LINUXCNC_NCFILES = Path("/usr/share/linuxcnc/ncfiles")


class InvariantBroken(AssertionError):
    """An invariant of the module docstring does not hold for one input."""


#: Bugs found by fuzzing and reported to the owner of the code (exception type, file, function).
#: The CI slice discards inputs that hit one of these (so that the committed suite passes); the
#: runner (bench/fuzz.py) reports them.  Remove an entry when its bug is fixed.
KNOWN_BUGS: list = [
    # (exception type, file, function) of a crash found and not yet fixed; empty now
    # (the N-word crash on "N1..2", "N.", "N\u00b2" was fixed in gcode/lexer.py)
]


def known_bug(exc: BaseException) -> bool:
    """True if ``exc`` was raised at one of :data:`KNOWN_BUGS`' sites."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return False
    last = frames[-1]
    return any(type(exc).__name__ == t and last.filename.replace("\\", "/").endswith(f)
               and last.name == fn for t, f, fn in KNOWN_BUGS)


def _n_lines(text: str) -> int:
    return text.count("\n") + 1


def check_diagnostics(diags, file: str, n_lines: int) -> None:
    for d in diags:
        if d.code not in CODES:
            raise InvariantBroken(f"unknown code {d.code}: {d}")
        if d.severity >= Severity.ERROR:
            if d.file != file:
                raise InvariantBroken(f"error does not name the file {file!r}: {d.format()}")
            if not isinstance(d.line, int) or not 1 <= d.line <= n_lines + 1:
                raise InvariantBroken(f"error without a valid line (1..{n_lines + 1}): {d.format()}")


def check_toolpath(tp, file: str, text: str) -> None:
    """The invariants of an interpreted program (a :class:`~orthopost.gcode.Toolpath`)."""
    check_diagnostics(tp.diagnostics, file, _n_lines(text))
    if not any(d.severity >= Severity.ERROR for d in tp.diagnostics) and len(tp):
        for name in ("start", "end"):
            a = getattr(tp, name)
            if not np.isfinite(a).all():
                raise InvariantBroken(f"Toolpath.{name} is not finite and no error says why")


def expected_verdict(diags) -> str:
    errors = [d.code for d in diags if d.severity >= Severity.ERROR]
    if any(c[:2] in ("IO", "MF", "GC") for c in errors):
        return "invalid"
    if any(c.startswith("RN") for c in errors):
        return "error"
    return "fail" if errors else "pass"


def check_report(rep, file: str, text: str) -> None:
    """The invariants of :func:`orthopost.check`'s Report for ``text`` named ``file``."""
    check_diagnostics(rep.diagnostics, file, _n_lines(text))
    want = expected_verdict(rep.diagnostics)
    if rep.verdict != want:
        raise InvariantBroken(f"verdict {rep.verdict!r}, diagnostics say {want!r}: "
                              f"{[d.code for d in rep.diagnostics]}")
    if rep.passed != (want == "pass"):
        raise InvariantBroken("Report.passed disagrees with the verdict")


def decode_and_interpret(data: bytes, file: str, options: GcodeOptions = FUZZ_GCODE):
    """What :func:`orthopost.gcode.read_program` does with a file's bytes, without the file."""
    from orthopost.gcode import interpret
    from orthopost.gcode.source import decode

    text, diags = decode(data, file)
    if text is None:
        check_diagnostics(diags, file, data.count(b"\n") + 1)
        if not diags or diags[0].code not in ("IO002", "IO003"):
            raise InvariantBroken(f"undecodable bytes without IO002/IO003: {diags}")
        return None, diags
    tp = interpret(text, file, options)
    check_toolpath(tp, file, text)
    return tp, tp.diagnostics


# -- seed corpus and byte-level mutations ---------------------------------------------------

def corpus(max_bytes: int = 16_000, linuxcnc: bool = True) -> list[tuple[str, bytes]]:
    """Seed programs: samples/programs/*.ngc and LinuxCNC's sample programs (if installed)."""
    from tests.conftest import SAMPLES

    files = sorted(SAMPLES.glob("*.ngc"))
    if linuxcnc and LINUXCNC_NCFILES.is_dir():
        files += sorted(LINUXCNC_NCFILES.glob("*.ngc"))
    out = []
    for f in files:
        data = f.read_bytes()
        if 0 < len(data) <= max_bytes:
            out.append((f.name, data))
    return out


_SPICE = [b"(", b")", b"[", b"]", b"#", b"#<", b">", b";", b"%", b"/", b"\x00", b"\xff", b"\xc3",
          b"\xe2\x82\xac", b"\r", b"\n", b"1e308", b"nan", b"inf", b"-", b".", b"..", b"9" * 400,
          b"G2", b"G3", b"R", b"I", b"J", b"K", b"F0", b"o100 while [1]", b"o100 endwhile",
          b"o<x> call", b"o<../../etc/passwd> call", b"G20", b"G91", b"M2", b"*", b"/0", b"**"]


def mutate(data: bytes, rng: random.Random, n: int | None = None) -> bytes:
    """Apply ``n`` (default 1-4) random byte-level mutations to ``data``."""
    b = bytearray(data)
    for _ in range(n if n is not None else rng.randint(1, 4)):
        op = rng.randrange(7)
        i = rng.randint(0, len(b))
        if op == 0 and b:  # flip bits of one byte
            i = min(i, len(b) - 1)
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1:  # insert random bytes
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == 2:  # delete a range
            del b[i:i + rng.randint(1, 32)]
        elif op == 3:  # duplicate a range
            j = rng.randint(0, len(b))
            lo, hi = min(i, j), min(max(i, j), min(i, j) + 200)
            b[i:i] = b[lo:hi]
        elif op == 4:  # insert a G-code-ish token
            b[i:i] = rng.choice(_SPICE)
        elif op == 5:  # truncate
            del b[i:]
        else:  # replace a digit run's digit
            if b:
                i = min(i, len(b) - 1)
                b[i] = rng.choice(b"0123456789.-+eE ")
    return bytes(b)


# -- grammar-based programs (hypothesis) ----------------------------------------------------

def programs():
    """Hypothesis strategy of program texts: valid programs and near-valid mutants of them."""
    from hypothesis import strategies as st

    coord = st.one_of(
        st.integers(-120, 120).map(str),
        st.floats(-120, 120, allow_nan=False).map(lambda v: f"{v:.3f}"),
        st.floats(-5, 5, allow_nan=False).map(lambda v: f"{v:.4f}"),
    )
    bad_number = st.sampled_from(["", "-", "+", ".", "1..2", "1.2.3", "--1", "1e5", "1E-3", "nan",
                                  "inf", "-inf", "9" * 400, "0x10", "1,5", "1_000", "١٢"])
    risky_expr = st.sampled_from(["[SQRT[-1]]", "[1/0]", "[#<name>]", "[ATAN[1]/[0]]",
                                  "[EXP[1000]]", "[LN[0]]", "[1+]", "[2**0.5]", "[#1 MOD 0]"])
    expr = st.one_of(
        coord.map(lambda c: f"[{c}]"),
        st.tuples(coord, st.sampled_from(["+", "-", "*"]), coord)
        .map(lambda t: f"[{t[0]}{t[1]}{t[2]}]"),
        st.sampled_from(["[#1]", "[#1+1]", "[SIN[30]*10]", "[#<_x>*2]", "[ABS[-3]]", "[10 MOD 3]"]),
    )
    value = st.one_of(coord, coord, coord, expr)
    feed = st.one_of(st.integers(1, 5000).map(str), st.integers(1, 5000).map(str),
                     st.sampled_from(["0", "-100", "1e9"]))
    axes = st.lists(st.sampled_from("XYZ"), min_size=0, max_size=3, unique=True)

    def words(letters, vals):
        return st.tuples(st.just(letters), vals).map(lambda t: [f"{a}{v}" for a, v in zip(*t)])

    def some(letters, min_size=0):
        return st.lists(st.sampled_from(letters), min_size=min_size, max_size=len(letters),
                        unique=True).flatmap(
            lambda a: words(a, st.lists(value, min_size=len(a), max_size=len(a))))

    straight = st.tuples(st.sampled_from(["G0", "G1", "G00", "G01", ""]), some("XYZ")).map(
        lambda t: [t[0], *t[1]] if t[0] else t[1])
    # arcs that are valid in G17 (R at least half of the longest chord of the +-120 mm cube,
    # or a full circle about a centre offset), and free-form ones that mostly are not
    arc_r = st.tuples(st.sampled_from(["G2", "G3"]), coord, coord,
                      st.floats(175, 400).map(lambda r: f"{r:.3f}"),
                      st.one_of(st.just([]), coord.map(lambda z: [f"Z{z}"]))).map(
        lambda t: [t[0], f"X{t[1]}", f"Y{t[2]}", *t[4], f"R{t[3]}"])
    circle = st.tuples(st.sampled_from(["G2", "G3"]), st.floats(0.5, 30).map(lambda v: f"{v:.3f}"),
                       coord).map(lambda t: [t[0], f"I{t[1]}", f"J{t[2]}"])
    arc_any = st.tuples(st.sampled_from(["G2", "G3", "G02", "G03"]), some("XYZ"),
                        st.one_of(some("IJK"), value.map(lambda v: [f"R{v}"])),
                        st.one_of(st.just([]), st.integers(-1, 3).map(lambda p: [f"P{p}"]))).map(
        lambda t: [t[0], *t[1], *t[2], *t[3]])
    motion = st.one_of(straight, straight, straight, arc_r, arc_r, circle, circle, arc_any)
    modal = st.sampled_from(["G17", "G20", "G21", "G90", "G91", "G94", "G61", "G64", "G64 P0.01",
                             "M3 S1000", "M5", "M8", "M9", "G40", "G49", "G54"])
    risky = st.sampled_from(["G18", "G19", "G93", "G4 P0.5", "G92 X0", "G92.1", "T1 M6",
                             "G43 H1", "G80", "G28", "G53 G0 Z0", "G81 R1 Z-1", "M0", "M1",
                             "G5.1 X1 I1 J1", "G38.2 Z-1", "G41 D1", "M98", "G7", "G33 Z1 K1"])
    comment = st.one_of(st.text(alphabet=st.characters(blacklist_characters="()\n\r\x00",
                                                       max_codepoint=0x2FF), max_size=20)
                        .map(lambda s: f"({s})"),
                        st.text(alphabet=st.characters(blacklist_characters="\n\r",
                                                       max_codepoint=0x2FF), max_size=20)
                        .map(lambda s: f";{s}"),
                        st.sampled_from(["(MSG, hello)", "(DEBUG, #1)", "(PRINT, x)"]))
    assign = st.tuples(st.sampled_from(["#1", "#2", "#<name>", "#<_x>", "#5220", "#0", "#99999"]),
                       value).map(lambda t: [f"{t[0]}={t[1]}"])
    block = st.tuples(
        st.one_of(st.just([]), st.integers(0, 99999).map(lambda n: [f"N{n}"])),
        st.lists(modal, max_size=1),
        st.one_of(motion, motion, st.just([]), assign),
        st.one_of(st.just([]), feed.map(lambda f: [f"F{f}"])),
        st.one_of(st.just([]), st.just([]), comment.map(lambda c: [c])),
    ).map(lambda t: [*t[0], *t[1], *t[2], *t[3], *t[4]])
    header = st.sampled_from([[], ["G21 G90 G17 G94 F1000"], ["G21 G90 G17 G94 F1000"],
                              ["G20 G90 F40"], ["%", "G21 F300"],
                              ["G21 G91 F500"], ["G17 G21 G90 G64 P0.01 F2000 M3 S12000"]])
    footer = st.sampled_from([["M2"], ["M30"], [], ["%"], ["M2", "G1 X1"]])
    valid = st.tuples(header, st.lists(block, min_size=0, max_size=15), footer).map(
        lambda t: [*t[0], *(" ".join(b) for b in t[1]), *t[2]])

    def mutated(lines, draw_ops):
        lines = list(lines) or [""]
        for op, i, arg in draw_ops:
            i %= len(lines)
            toks = lines[i].split(" ")
            k = arg[0] % max(len(toks), 1)
            if op == "drop":
                del toks[k:k + 1]
            elif op == "dup":
                toks.insert(k, toks[k] if toks else "G1")
            elif op == "badnum":
                t = toks[k] if toks else "X"
                toks[k] = (t[:1] or "X") + arg[1]
            elif op == "open":
                toks.insert(k, arg[2])
            elif op == "junk":
                toks.insert(k, arg[3])
            elif op == "dupline":
                lines.insert(i, lines[i])
            lines[i] = " ".join(toks)
        return lines

    ops = st.lists(st.tuples(
        st.sampled_from(["drop", "dup", "badnum", "open", "junk", "dupline"]),
        st.integers(0, 10_000),
        st.tuples(st.integers(0, 100), bad_number,
                  st.sampled_from(["(", ")", "[", "]", "((", "(a(b)c)", "[[1]", "#", "#<", "O",
                                   "o100 while [1]", "o100 endwhile", "o100 sub", "o100 call",
                                   "o<../../etc/passwd> call", "/", "%"]),
                  st.one_of(st.text(max_size=6), risky, risky_expr.map(lambda e: f"X{e}")))),
        max_size=4)
    # programs meant to be clean (positive feeds, well-formed arcs, no mutation): without
    # them the mixed generator above makes a clean program with arcs only rarely
    clean_block = st.tuples(
        st.lists(st.sampled_from(["G17", "G61", "G64", "G64 P0.01", "M3 S1000", "M8", "G54"]),
                 max_size=1),
        st.one_of(straight, arc_r, circle),
        st.one_of(st.just([]), st.integers(1, 5000).map(lambda f: [f"F{f}"])),
    ).map(lambda t: [*t[0], *t[1], *t[2]])
    clean = st.tuples(st.sampled_from([["G21 G90 G17 G94 F1000"], ["G20 G90 F40"],
                                       ["G21 G91 F500"]]),
                      st.lists(clean_block, min_size=3, max_size=12),
                      st.sampled_from([["M2"], ["M30"]])).map(
        lambda t: "\n".join([*t[0], *(" ".join(b) for b in t[1]), *t[2]]) + "\n")
    mixed = st.tuples(valid, ops).map(lambda t: "\n".join(mutated(*t)) + "\n")
    return st.one_of(clean, mixed, mixed, mixed)
