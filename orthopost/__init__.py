"""orthopost: validate and post-process G-code for the Orthoglide parallel kinematic machine.

Library use (the CLI is built on the same calls; docs/api.md)::

    import orthopost
    report = orthopost.check("part.ngc")              # embedded default machine
    report.verdict, report.cycle_time
    for d in report.diagnostics:
        print(d.format())
    orthopost.post("part.ngc", "part-joints.ngc", trace="part.mcap")
    result = orthopost.run("part.ngc")                # every stage's output

See docs/architecture.md for the stages and their outputs.
"""

from ._version import __version__
from .diagnostics import CODES, Diagnostic, Severity
from .machine import Machine, default_machine, load_machine

__all__ = ["__version__", "check", "post", "Report", "run", "Options", "Result", "Machine", "default_machine", "load_machine",
           "Diagnostic", "Severity", "CODES"]


def __getattr__(name):
    # the pipeline imports every stage: load it on first use, not at `import orthopost`
    if name in ("run", "Options", "Result"):
        from . import pipeline

        return getattr(pipeline, name)
    if name in ("check", "post", "Report"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'orthopost' has no attribute {name!r}")
