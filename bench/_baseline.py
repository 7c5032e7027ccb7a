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

FILES = ("trace.py", "_trace_json.py", "_trace_layout.py", "_trace_mcap.py", "_trace_scene.py")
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
    folder = tempfile.mkdtemp(prefix="trace-baseline-")
    pkg = os.path.join(folder, name)
    os.mkdir(pkg)
    open(os.path.join(pkg, "__init__.py"), "w").close()
    for f in FILES:
        src = subprocess.run(["git", "show", f"{commit}:orthopost/outputs/{f}"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
        with open(os.path.join(pkg, f), "w") as out:
            out.write(_rewrite(src))
    sys.path.insert(0, folder)
    return importlib.import_module(name + ".trace")
