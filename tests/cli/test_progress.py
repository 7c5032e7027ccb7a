"""The progress bar of a streamed check / post: by source line, filled at the end."""

import io

import pytest

import orthopost
from orthopost.cli._run import LineProgress
from tests.conftest import SAMPLES


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_the_bar_follows_the_chunks_source_lines_and_ends_full():
    src = SAMPLES / "pocket.ngc"
    n_lines = src.read_text().count("\n")
    seen = []
    out = _Tty()
    bar = LineProgress(str(src), stream=out, ncols=100)
    bar._bar.delay = bar._bar.mininterval = 0  # draw at every chunk (the CLI waits a second)

    def each(chunk):
        bar(chunk)
        seen.append((bar._bar.n, bar._bar.total))

    rep = orthopost.check(src, stream=True, on_chunk=each, chunk_samples=500)
    assert rep.verdict == "pass" and len(seen) >= 3
    positions = [n for n, _ in seen]
    assert positions == sorted(positions) and 0 < positions[0] < positions[-1] <= n_lines
    assert all(total == n_lines for _, total in seen)
    bar.close()
    assert bar._bar.n == n_lines  # filled at the end
    assert "line" in out.getvalue()  # it drew


@pytest.mark.parametrize("command", ["check", "post"])
def test_no_bar_off_a_terminal(tmp_path, command):
    from click.testing import CliRunner

    from orthopost.cli import main

    args = [command, str(SAMPLES / "pocket.ngc")]
    if command == "post":
        args += ["-o", str(tmp_path / "j.ngc")]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert "line/s" not in res.output and "it/s" not in res.output
