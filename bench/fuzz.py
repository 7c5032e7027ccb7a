"""Fuzz the G-code reader and interpreter (and optionally the whole pipeline).

Inputs are bytes: the seed programs (samples/programs/*.ngc and LinuxCNC's
/usr/share/linuxcnc/ncfiles/*.ngc) mutated by libFuzzer through atheris
(coverage-guided over ``orthopost.gcode``), or by our own byte mutator
(``--engine random``, no extra package).  Each input goes through what
``read_program`` does with a file's bytes (decode, then ``interpret``) and must
satisfy the invariants of tests/reliability/_fuzz.py: no exception, every error
diagnostic names the file and a line, finite coordinates when there is no error.
``--pipeline K`` also runs every K-th input through ``orthopost.check``.

A failure does not stop the run: each distinct failure (exception type and the
innermost orthopost frame) is printed once with its reproducer (the input as a
Python bytes literal, and a file under ``--out``), then the run goes on.

Usage::

    python bench/fuzz.py [--runs 100000] [--seconds 300] [--engine atheris|random]
                         [--pipeline 0] [--seed 1] [--out /tmp/orthopost-fuzz]

Prints inputs/s, the number of inputs and of distinct failures; exit 1 if any.
``pip install atheris`` gives the coverage-guided engine.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


class Stats:
    def __init__(self, out: Path, pipeline: int, limit_runs: int, limit_seconds: float):
        self.out, self.pipeline = out, pipeline
        self.limit_runs, self.limit_seconds = limit_runs, limit_seconds
        self.n = self.n_pipeline = self.n_text = 0
        self.t0 = time.perf_counter()
        self.failures: dict[str, bytes] = {}
        self.codes: dict[str, int] = {}

    def done(self) -> bool:
        return self.n >= self.limit_runs or time.perf_counter() - self.t0 >= self.limit_seconds

    def fail(self, data: bytes, exc: BaseException, where: str) -> None:
        tb = traceback.extract_tb(exc.__traceback__)
        own = [f for f in tb if "orthopost" in f.filename] or tb[-1:]
        site = f"{type(exc).__name__} at {own[-1].filename.split('orthopost/')[-1]}:{own[-1].lineno}" \
            if own else type(exc).__name__
        if isinstance(exc, AssertionError) and "InvariantBroken" in type(exc).__name__:
            site = f"invariant: {str(exc)[:80]}"
        if site in self.failures:
            return
        self.failures[site] = data
        self.out.mkdir(parents=True, exist_ok=True)
        name = self.out / f"crash-{hashlib.sha256(data).hexdigest()[:12]}.ngc"
        name.write_bytes(data)
        print(f"\n=== failure {len(self.failures)} ({where}): {site}\n"
              f"reproducer: {name}\ninput: {data[:400]!r}{' ...' if len(data) > 400 else ''}\n"
              + "".join(traceback.format_exception(exc)[-6:]), flush=True)

    def report(self) -> int:
        dt = time.perf_counter() - self.t0
        print(f"\n{self.n} inputs in {dt:.1f} s: {self.n / dt:,.0f} inputs/s "
              f"({self.n_text} decoded as text, {self.n_pipeline} also through the pipeline); "
              f"{len(self.failures)} distinct failure(s)")
        top = sorted(self.codes.items(), key=lambda kv: -kv[1])[:12]
        print("diagnostic codes seen (inputs with the code):", ", ".join(f"{c} {n}" for c, n in top))
        for site in self.failures:
            print(f"  {site}")
        return 1 if self.failures else 0


def make_target(stats: Stats):
    from tests.reliability import _fuzz
    import orthopost

    from dataclasses import replace

    # tighter than the CI slice's limits: a mutant that loops costs at most ~0.1 s
    gcode = replace(_fuzz.FUZZ_GCODE, max_loop_iterations=100, max_blocks=5000)

    def one(data: bytes) -> None:
        stats.n += 1
        name = "fuzz.ngc"
        try:
            tp, diags = _fuzz.decode_and_interpret(data, name, gcode)
        except Exception as exc:  # noqa: BLE001 - every escape is a finding
            stats.fail(data, exc, "interpreter")
            return
        for c in {d.code for d in diags}:
            stats.codes[c] = stats.codes.get(c, 0) + 1
        if tp is None:
            return
        stats.n_text += 1
        if stats.pipeline and stats.n % stats.pipeline == 0:
            stats.n_pipeline += 1
            text = data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
            try:
                rep = orthopost.check(name, text=text, options=_fuzz.FUZZ_OPTIONS)
                _fuzz.check_report(rep, name, text)
            except Exception as exc:  # noqa: BLE001
                stats.fail(data, exc, "pipeline")

    return one


def run_random(stats: Stats, seed: int) -> None:
    from tests.reliability import _fuzz

    seeds = [d for _, d in _fuzz.corpus()]
    rng = random.Random(seed)
    one = make_target(stats)
    pool = list(seeds)
    while not stats.done():
        data = _fuzz.mutate(rng.choice(pool), rng)
        one(data)
        if len(data) < 20_000 and rng.random() < 0.01:
            pool.append(data)  # grow the pool a little: mutants of mutants
            if len(pool) > 5000:
                pool.pop(len(seeds) + rng.randrange(len(pool) - len(seeds)))


def run_atheris(stats: Stats, seed: int) -> None:
    import atheris

    with atheris.instrument_imports(include=["orthopost.gcode", "tests.reliability._fuzz"]):
        from tests.reliability import _fuzz  # noqa: F401  (instrumented import)
        import orthopost.gcode  # noqa: F401
    one = make_target(stats)

    def target(data: bytes) -> None:
        one(data)
        if stats.done():
            sys.stdout.flush()
            os._exit(stats.report())  # libFuzzer would call a SystemExit a crash

    corpus = Path(tempfile.mkdtemp(prefix="orthopost-fuzz-corpus-"))
    for name, data in _fuzz.corpus():
        (corpus / name).write_bytes(data)
    args = [sys.argv[0], f"-seed={seed}", f"-runs={stats.limit_runs + 1000}", "-max_len=16384",
            "-rss_limit_mb=4096", "-timeout=30", str(corpus)]
    atheris.Setup(args, target)
    atheris.Fuzz()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=100_000)
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--engine", choices=("atheris", "random"), default=None,
                    help="default: atheris if installed, else random")
    ap.add_argument("--pipeline", type=int, default=0, metavar="K",
                    help="also run every K-th decodable input through orthopost.check (0: never)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "orthopost-fuzz")
    a = ap.parse_args(argv)
    engine = a.engine
    if engine is None:
        try:
            import atheris  # noqa: F401
            engine = "atheris"
        except ImportError:
            engine = "random"
    stats = Stats(a.out, a.pipeline, a.runs, a.seconds)
    print(f"engine {engine}, seed {a.seed}, up to {a.runs} inputs or {a.seconds:g} s", flush=True)
    if engine == "atheris":
        try:
            run_atheris(stats, a.seed)
        except SystemExit as exc:
            return int(exc.code or 0)
    else:
        run_random(stats, a.seed)
    return stats.report()


if __name__ == "__main__":
    raise SystemExit(main())
