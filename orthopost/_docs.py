"""Render the docs pages that come from tables in code (run ``python -m orthopost._docs``).

docs/diagnostics.md comes from :data:`orthopost.diagnostics.CODES`;
docs/machine.md from the machine model's field metadata.  A test keeps both
in step with the code.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .diagnostics import CODES
from .machine import default_machine


def _cell(x) -> str:
    return str(x).replace("|", "\\|")


def diagnostics_md() -> str:
    lines = [
        "# Diagnostic codes",
        "",
        "Every problem orthopost finds is a diagnostic: a code, a severity, a message, the",
        "file:line:column it concerns, and for sample-based checks the first, worst and last sample",
        "of the violating run with the measured value and the limit. Consecutive violating samples",
        "of one segment are one diagnostic. Errors of the `IO`, `MF` and `GC` families mean bad",
        "input (exit code 2); other errors mean a check failed (exit code 1).",
        "",
        "This page is generated from `orthopost/diagnostics.py` (`python -m orthopost._docs`).",
        "",
        "| code | severity | check | meaning |",
        "| --- | --- | --- | --- |",
    ]
    for c in CODES.values():
        lines.append(f"| {c.code} | {c.severity} | {c.check} | {_cell(c.title)} |")
    return "\n".join(lines) + "\n"


def machine_md() -> str:
    m = default_machine()
    lines = [
        "# Machine files",
        "",
        "A machine file is TOML. It overlays the embedded default `orthoglide`",
        "(`orthopost/machine/orthoglide.toml`, copied to `samples/machines/orthoglide.toml`): give",
        "only the keys you change. Every value is validated; a bad value is a diagnostic naming its",
        "key (`MF` codes in [diagnostics.md](diagnostics.md)); unknown keys are warned about.",
        "`orthopost machine show [--machine FILE]` prints the merged result with units.",
        "",
        "Provenance: *seed* — the seed paper; *derived* — computed from the model",
        "([kinematics.md](kinematics.md)); *assumed* — an engineering choice to override with your",
        "machine's real value.",
        "",
        "This page is generated from `orthopost/machine/model.py` (`python -m orthopost._docs`).",
        "",
    ]
    current = None
    for section, key, value, meta in m.iter_parameters():
        if section != current:
            lines += ["", f"## [{section}]", "", "| key | default | unit | meaning | provenance |",
                      "| --- | --- | --- | --- | --- |"]
            current = section
        v = value if not isinstance(value, float) else f"{value:g}"
        lines.append(f"| `{key}` | `{_cell(v)}` | {meta['unit']} | {_cell(meta['doc'])} | "
                     f"{_cell(meta['provenance'])} |")
    return "\n".join(lines) + "\n"


PAGES = {"diagnostics.md": diagnostics_md, "machine.md": machine_md}


def main(docs: Path) -> None:
    for name, fn in PAGES.items():
        (docs / name).write_text(fn(), encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "docs")
