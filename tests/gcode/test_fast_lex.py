"""The fast path's tokenizer (orthopost/gcode/_fast_lex.py): per-letter groups and line data.

Oracle: a plain Python reading written here (comments removed with a regex, words split
with a regex, numbers read with ``float``), independent of the numpy tokenizer.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from orthopost.gcode import _fast_lex
from orthopost.gcode._fast_lex import LETTER_ORDER, Bail, tokenize
from tests.conftest import gen_hsm

_COMMENT = re.compile(r"\([^()]*\)|;.*")
_WORD = re.compile(r"([A-Za-z])([-+]?[0-9.]+)")


def oracle(text: str):
    """(letter index, value, line, byte offset, signed, text) of every word, in source order."""
    out = []
    offset = 0
    for ln, line in enumerate(text.split("\n")):
        blanked = _COMMENT.sub(lambda m: " " * len(m.group()), line)
        for m in _WORD.finditer(blanked):
            num = m.group(2)
            out.append((LETTER_ORDER.index(m.group(1).upper()), float(num), ln,
                        offset + m.start(), num[0] in "+-", num))
        offset += len(line) + 1
    return out


def check(text: str, w=None):
    w = tokenize(text) if w is None else w
    words = oracle(text)
    for c in range(len(LETTER_ORDER)):
        mine = [x for x in words if x[0] == c]
        g = w.groups[c]
        assert g.line.dtype == np.int32 and g.pos.dtype == np.int32
        assert g.value.dtype == np.float64 and g.signed.dtype == bool
        assert g.line.tolist() == [x[2] for x in mine]
        assert g.value.tolist() == [x[1] for x in mine]
        assert g.pos.tolist() == [x[3] for x in mine]
        assert g.signed.tolist() == [x[4] for x in mine]
        assert w.counts[c] == len(mine)
        lines = [x[2] for x in mine]
        assert bool(w.twice[c]) == (len(set(lines)) < len(lines)), LETTER_ORDER[c]
        assert bool(w.point_first[c]) == any(x[5].startswith(".") for x in mine)
        assert bool(w.signed_any[c]) == any(x[4] for x in mine)
        firsts = {}
        for x in words:
            firsts.setdefault(x[2], x[3])
        assert w.first_count[c] == sum(firsts[x[2]] == x[3] for x in mine)
    # source order, merged from the groups on demand
    assert w.letter.tolist() == [65 + x[0] for x in words]
    assert w.value.tolist() == [x[1] for x in words]
    assert w.line.tolist() == [x[2] for x in words]
    assert w.pos.tolist() == [x[3] for x in words]
    assert w.signed.tolist() == [x[4] for x in words]
    firsts = {}
    for i, x in enumerate(words):
        firsts.setdefault(x[2], (i, x[3]))
    assert w.word_lines.tolist() == sorted(firsts)
    assert w.first_pos.tolist() == [firsts[k][1] for k in sorted(firsts)]
    assert w.first_word.tolist() == [firsts[k][0] for k in sorted(firsts)]
    assert w.word_line_range == ((len(firsts), min(firsts), max(firsts)) if firsts
                                 else (0, -1, -1))
    starts = [0]
    for line in text.split("\n")[:-1] if text.endswith("\n") else text.split("\n"):
        starts.append(starts[-1] + len(line) + 1)
    assert w.line_start.tolist() == starts
    assert w.line_start.dtype == w.word_lines.dtype == w.first_pos.dtype == np.int32
    return w


def _hsm(lines, seed):
    return gen_hsm().generate(lines, seed=seed)


@pytest.mark.parametrize("threads", [1, 2])
def test_generated_program_in_many_chunks(monkeypatch, threads):
    text = _hsm(20_000, 3)
    monkeypatch.setattr(_fast_lex, "CHUNK_BYTES", 4096)  # ~130 chunks, merged
    monkeypatch.setattr(_fast_lex, "THREADS", threads)
    w = check(text)
    assert len(w.comments) == text.count("(")
    assert w.percent_lines.tolist() == [i for i, ln in enumerate(text.split("\n")) if ln == "%"]


def test_small_programs():
    check("")
    check("G1 X1")  # no final line feed
    check("\n\n\nX1\n\n")
    check("N10 G1 X1 X2 (x9) ; y8\ng2 x-1 y+2.5 i.5 j-.25\n")
    w = check("%\n(50% X9) X1 ; Y2 (%)\nY3 (a)(b) Z4\n%\n")
    assert w.percent_lines.tolist() == [0, 3]
    assert w.comments == [(1, 1, "50% X9"), (1, 13, " Y2 (%)"), (2, 4, "a"), (2, 7, "b")]
    w = check("G90 G21 M3 M8\nX1 Y2 Y3\n")
    assert w.twice.tolist() == [c in "GMY" for c in LETTER_ORDER]
    w = check("N.5 X-.5 Y.25\nZ0.5 I+.1\n")
    assert w.point_first.tolist() == [c in "NY" for c in LETTER_ORDER]


def test_bytes_input_reads_like_text():
    text = _hsm(2_000, 1)
    a, b = tokenize(text), tokenize(text.encode("ascii"))
    for c in range(len(LETTER_ORDER)):
        for f in ("line", "value", "pos", "signed"):
            assert np.array_equal(getattr(a.groups[c], f), getattr(b.groups[c], f))
    assert a.comments == b.comments
    assert np.array_equal(a.line_start, b.line_start)


def test_source_order_fields_can_be_dropped():
    w = tokenize("X1 Y2\n")
    w.value = None
    assert w.value is None
    assert w.letter.tolist() == [65 + LETTER_ORDER.index("X"), 65 + LETTER_ORDER.index("Y")]


@pytest.mark.parametrize("where", [0, 1, 3])
def test_a_huge_line_bails_before_its_chunk_is_built(monkeypatch, where):
    """Chunks never exceed CHUNK_BYTES + max_line_length + 1: a longer line stops the cutting."""
    monkeypatch.setattr(_fast_lex, "CHUNK_BYTES", 64)
    lines = ["G1 X1 F100"] * 5
    lines.insert(where, "X1 (" + "c" * 3000 + ")")
    text = "\n".join(lines) + "\n"
    with pytest.raises(Bail, match="longer than max_line_length"):
        _fast_lex._cuts(text, 64, 252)
    with pytest.raises(Bail, match="longer than max_line_length"):
        tokenize(text, 252)
    text = text.replace("c" * 3000, "c" * 240)  # within the limit: cut, read
    cut = _fast_lex._cuts(text, 64, 252)
    assert max(np.diff(cut)) <= 64 + 252 + 1 and cut[-1] == len(text)
    assert all(text[k - 1] == "\n" for k in cut[1:])
    check(text)
    with pytest.raises(Bail, match="longer than max_line_length"):  # the chunk's own check
        tokenize(text.replace("c" * 240, "c" * 250), 252)


words_st = st.lists(st.tuples(
    st.sampled_from("GMXYZIJKRFSNPQTHxyzg"),
    st.sampled_from(["", "-", "+"]),
    st.text("0123456789", max_size=6),
    st.sampled_from(["", "."]),
    st.text("0123456789", max_size=6),
    st.sampled_from([" ", "", "  ", " (c) ", "\n", "\n\n", " ;x\n"]),
), max_size=60)


@settings(max_examples=150, deadline=None)
@given(words_st, st.sampled_from([16, 64, 1 << 19]))
def test_random_programs(words, chunk):
    text = ""
    for letter, sign, a, point, b, sep in words:
        if not a + b:  # a digit somewhere (".5", "5.", "5")
            a = "7"
        text += f"{letter}{sign}{a}{point}{b}" + (sep if sep.strip() or "\n" in sep else " ")
    old = _fast_lex.CHUNK_BYTES
    _fast_lex.CHUNK_BYTES = chunk
    try:
        w = tokenize(text)
    except Bail as exc:  # only a number of 16 characters or more is refused here
        assert "16 characters" in exc.args[0] or "2**53" in exc.args[0], exc
        return
    finally:
        _fast_lex.CHUNK_BYTES = old
    check(text, w)


@pytest.mark.parametrize("threads", [1, 2])
def test_letters_not_stored_are_still_read_checked_and_counted(monkeypatch, threads):
    """``store`` leaves a letter's group empty; its counts and flags, and every other
    letter's words, are what the full reading gives (the regex oracle through ``check``)."""
    text = _hsm(5_000, 4) + "N.5 X-1\nN-3 Y2\n"
    monkeypatch.setattr(_fast_lex, "CHUNK_BYTES", 2048)
    monkeypatch.setattr(_fast_lex, "THREADS", threads)
    full = check(text)
    store = np.ones(len(LETTER_ORDER), bool)
    store[[LETTER_ORDER.index("N"), LETTER_ORDER.index("Z")]] = False
    w = tokenize(text, store=store)
    words = oracle(text)
    for c in range(len(LETTER_ORDER)):
        g = w.groups[c]
        if store[c]:
            assert g.value.tolist() == [x[1] for x in words if x[0] == c]
            assert g.pos.tolist() == [x[3] for x in words if x[0] == c]
        else:
            assert len(g.line) == len(g.value) == len(g.pos) == len(g.signed) == 0
        assert w.counts[c] == sum(x[0] == c for x in words)
    for f in ("counts", "twice", "point_first", "signed_any", "first_count", "line_start",
              "word_lines", "first_pos"):
        assert np.array_equal(getattr(w, f), getattr(full, f)), f
    assert w.counts[LETTER_ORDER.index("N")] == sum(x[0] == LETTER_ORDER.index("N")
                                                    for x in words) > 4000
    assert w.signed_any[LETTER_ORDER.index("N")] and w.point_first[LETTER_ORDER.index("N")]
    assert w.comments == full.comments
    with pytest.raises(Bail, match="two points"):  # an unstored letter's number is still read
        tokenize("N1.2.3 X1\n", store=store)


@pytest.mark.parametrize("bad,reason", [(b"\r", "a carriage return"), (b"\x00", "non-ASCII"),
                                        (b"\xc3\xa9", "non-ASCII"), (b"\xff", "non-ASCII")])
@pytest.mark.parametrize("where", ["word", "paren", "semicolon", "line"])
def test_bytes_outside_ascii_lf_text_bail_even_in_comments(bad, reason, where):
    """The bytes path has no other check: a CR, NUL or non-ASCII byte anywhere is refused
    (read_program then decodes the file for the general interpreter)."""
    body = {"word": b"G0 X1" + bad + b"\n", "paren": b"G0 X1 (a" + bad + b"b)\n",
            "semicolon": b"G0 X1 ; a" + bad + b"b\n", "line": bad + b"\n"}[where]
    good = body.replace(bad, b"")
    text = b"G1 X2 F100 (ok)\n" * 50 + body + b"M2\n"
    tokenize(text.replace(body, good))  # the same without the byte reads
    with pytest.raises(Bail, match=reason):
        tokenize(text)


@pytest.mark.parametrize("threads", [1, 2])
def test_without_detail_the_words_and_flags_are_the_full_reads(monkeypatch, threads):
    """``detail=False`` drops the per-word signs and the per-line arrays only: the range of
    the lines with words is still the oracle's (also with empty pieces at both ends)."""
    text = "\n\n(c)\n" + _hsm(3_000, 6) + "X-1\n\n;c\n\n"
    monkeypatch.setattr(_fast_lex, "CHUNK_BYTES", 1024)
    monkeypatch.setattr(_fast_lex, "THREADS", threads)
    full = check(text)
    w = tokenize(text, detail=False)
    assert w.word_lines is None and w.first_pos is None
    assert w.word_line_range == full.word_line_range
    lines = [x[2] for x in oracle(text)]
    assert w.word_line_range[1:] == (min(lines), max(lines)) == (6, text.count("\n") - 4)
    for c in range(len(LETTER_ORDER)):
        for f in ("line", "value", "pos"):
            assert np.array_equal(getattr(w.groups[c], f), getattr(full.groups[c], f))
        assert w.groups[c].signed is None
    for f in ("counts", "twice", "point_first", "signed_any", "first_count", "line_start"):
        assert np.array_equal(getattr(w, f), getattr(full, f)), f
    assert tokenize("\n(x)\n", detail=False).word_line_range == (0, -1, -1)
