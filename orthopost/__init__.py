"""orthopost: validate and post-process G-code for the Orthoglide parallel kinematic machine.

Library use (the CLI is built on the same calls)::

    import orthopost
    result = orthopost.run("part.ngc")            # embedded default machine
    result.passed, result.plan.cycle_time
    for d in result.diagnostics:
        print(d.format())

See docs/architecture.md for the stages and their outputs.
"""

from ._version import __version__
from .diagnostics import CODES, Diagnostic, Severity
from .machine import Machine, default_machine, load_machine

__all__ = ["__version__", "run", "Options", "Result", "Machine", "default_machine", "load_machine",
           "Diagnostic", "Severity", "CODES"]


def __getattr__(name):
    # the pipeline imports every stage: load it on first use, not at `import orthopost`
    if name in ("run", "Options", "Result"):
        from . import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'orthopost' has no attribute {name!r}")
