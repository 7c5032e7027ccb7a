"""The trace writer as it was at a given commit, importable beside today's (for same-run ratios).

``load(commit)`` reads ``orthopost/outputs/{trace,_trace_*}.py`` of that commit
with ``git show`` into a temporary package (relative imports of the rest of
orthopost pointed at today's package) and returns its ``trace`` module.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import tempfile

FILES = ("trace.py", "_trace_json.py", "_trace_layout.py", "_trace_mcap.py", "_trace_scene.py", "_trace_kernels.py",
         "_trace_proto.py", "_trace_proto_kernels.py", "_trace_body.py")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _rewrite(src: str) -> str:
    src = re.sub(r"^(\s*)from \.\. import ", r"\1from orthopost import ", src, flags=re.M)
    src = re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)
    src = re.sub(r"^(\s*)from \.atomic import", r"\1from orthopost.outputs.atomic import", src, flags=re.M)
    return src.replace("resources.files(__package__)", 'resources.files("orthopost.outputs")')


def load(commit: str):
    name = "trace_baseline_" + commit[:10]
    if name in sys.modules:
        return importlib.import_module(name + ".trace")
    # one folder per commit, files rewritten only when they differ: numba's cache of the
    # commit's compiled kernels (keyed by file and modification time) then serves every run
    folder = os.path.join(tempfile.gettempdir(), f"trace-baseline-{commit}-{os.getuid()}")
    pkg = os.path.join(folder, name)
    os.makedirs(pkg, exist_ok=True)
    open(os.path.join(pkg, "__init__.py"), "a").close()
    for f in FILES:
        got = subprocess.run(["git", "show", f"{commit}:orthopost/outputs/{f}"], cwd=ROOT,
                             capture_output=True, text=True)
        if got.returncode:  # a file the commit does not have (the kernels came later)
            continue
        src = got.stdout
        target, text = os.path.join(pkg, f), _rewrite(src)
        if not os.path.exists(target) or open(target).read() != text:
            with open(target, "w") as out:
                out.write(text)
    sys.path.insert(0, folder)
    return importlib.import_module(name + ".trace")
