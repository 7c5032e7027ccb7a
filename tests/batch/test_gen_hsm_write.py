"""bench/gen_hsm.write (how bench/e2e.py makes its 1 M / 10 M-line programs) writes the
text of gen_hsm.generate, across its flushes of whole lines."""

from tests.conftest import gen_hsm


def test_write_gives_the_text_of_generate(tmp_path):
    g = gen_hsm()
    lines = g._Writer.FLUSH + 4_321  # one flush, then the rest
    for kw in ({"seed": 7}, {"seed": 2, "header": True, "inch": True}):
        g.write(tmp_path / "w.ngc", lines, **kw)
        text = g.generate(lines, **kw)
        assert (tmp_path / "w.ngc").read_text() == text
        assert text.count("\n") >= lines
