"""Fuzzing (CI slice): grammar-based programs and byte-level mutations of real programs, through
the interpreter and the whole pipeline.  The invariants are in tests/reliability/_fuzz.py; the
long runner is bench/fuzz.py.

Hypothesis runs derandomized here (the same examples every run, so CI cannot flake); the
runner explores new inputs.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import orthopost
from orthopost.gcode import interpret
from tests.reliability._fuzz import (FUZZ_GCODE, FUZZ_OPTIONS, LINUXCNC_NCFILES, check_report,
                                     check_toolpath, corpus, decode_and_interpret, known_bug,
                                     mutate, programs)


class _Known(Exception):
    """An input that hits a bug listed in _fuzz.KNOWN_BUGS (already reported)."""


def guarded(call, *args, **kwargs):
    try:
        return call(*args, **kwargs)
    except Exception as exc:
        if known_bug(exc):
            raise _Known from exc
        raise


def discard_known(f):
    """Hypothesis: an input hitting a known, reported bug is discarded (``assume(False)``)."""
    import functools

    from hypothesis import assume

    @functools.wraps(f)
    def run(*args, **kwargs):
        try:
            return f(*args, **kwargs)
        except _Known:
            assume(False)
    return run

CI = settings(derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much])


@settings(CI, max_examples=300)
@given(programs())
@discard_known
def test_generated_programs_through_the_interpreter(text):
    for fast in (True, False):  # the vectorized fast path and the general interpreter
        tp = guarded(interpret, text, "fz.ngc", FUZZ_GCODE, fast=fast)
        check_toolpath(tp, "fz.ngc", text)


@settings(CI, max_examples=60)
@given(programs())
@discard_known
def test_generated_programs_through_the_pipeline(text):
    rep = guarded(orthopost.check, "fz.ngc", text=text, options=FUZZ_OPTIONS)
    check_report(rep, "fz.ngc", text)


def _generator_counts() -> dict:
    """Error codes (and clean programs with arcs) over 300 derandomized generated programs."""
    import collections

    from hypothesis import Phase

    from orthopost.gcode.toolpath import SegmentKind

    seen = collections.Counter()

    @settings(CI, max_examples=300, phases=[Phase.generate])
    @given(programs())
    @discard_known
    def collect(text):
        tp = guarded(interpret, text, "x", FUZZ_GCODE)
        errors = {d.code for d in tp.diagnostics if d.severity >= 2}
        seen.update(errors)
        if not errors and (tp.kind == SegmentKind.ARC).any() and len(tp) >= 3:
            seen["clean with arcs"] += 1

    collect()
    return dict(seen)


def test_the_generator_makes_valid_and_invalid_programs():
    """The property tests above see both sides: clean programs with arcs, and each kind of error.

    Counted in a process of its own: Hypothesis also draws constants from the local modules
    loaded at the time (hypothesis.internal.constants_ast), so in-process the derandomized
    examples depend on which tests ran first (a full run once drew no unterminated comment
    where this module alone drew 14)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", "import json; from tests.reliability.test_fuzz import "
         "_generator_counts as g; print(json.dumps(g()))"],
        capture_output=True, text=True, timeout=600, cwd=root, check=False)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    for what in ("clean with arcs", "GC001", "GC002", "GC005", "GC006", "GC007", "GC009", "GC014"):
        assert seen.get(what, 0) >= 3, (what, seen)


SEEDS_OWN = corpus(linuxcnc=False)


@settings(CI, max_examples=200)
@given(st.sampled_from(SEEDS_OWN), st.randoms(use_true_random=False))
@discard_known
def test_mutated_sample_programs_through_the_interpreter(seed, rnd):
    name, data = seed
    guarded(decode_and_interpret, mutate(data, random.Random(rnd.random())), name)


@settings(CI, max_examples=40)
@given(st.sampled_from(SEEDS_OWN), st.randoms(use_true_random=False))
@discard_known
def test_mutated_sample_programs_through_the_pipeline(seed, rnd):
    name, data = seed
    text = mutate(data, random.Random(rnd.random())).decode("utf-8", "replace")
    check_report(guarded(orthopost.check, name, text=text, options=FUZZ_OPTIONS), name, text)


@pytest.mark.rs274  # the sample programs come with LinuxCNC (installed with rs274)
@pytest.mark.slow
def test_mutated_linuxcnc_programs_through_interpreter_and_pipeline():
    seeds = [s for s in corpus() if not s[0] in {n for n, _ in SEEDS_OWN}]
    assert len(seeds) > 50, f"LinuxCNC sample programs missing from {LINUXCNC_NCFILES}"
    rng = random.Random(7)
    known = 0

    def one(call, *args, **kwargs):
        nonlocal known
        try:
            return guarded(call, *args, **kwargs)
        except _Known:
            known += 1

    for name, data in seeds:  # every file once unmutated, then mutants
        one(decode_and_interpret, data, name)
    for _ in range(300):
        name, data = rng.choice(seeds)
        one(decode_and_interpret, mutate(data, rng), name)
    for _ in range(25):
        name, data = rng.choice(seeds)
        text = mutate(data, rng).decode("utf-8", "replace")
        rep = one(orthopost.check, name, text=text, options=FUZZ_OPTIONS)
        if rep is not None:
            check_report(rep, name, text)
    assert known < 10  # a known bug is rare here; many would hide other findings
