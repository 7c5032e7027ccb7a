"""The time law as it was at a given commit, importable beside today's (for same-run ratios).

``load(commit)`` reads ``orthopost/timing/*.py`` of that commit with ``git show`` into a
temporary package (relative imports of the rest of orthopost pointed at today's package)
and returns it; ``load(commit).plan`` is that commit's ``orthopost.timing.plan``.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: The last commit of the numpy time law (before the compiled kernels).
NUMPY_LAW = "6e24839"


def _rewrite(src: str) -> str:
    src = re.sub(r"^(\s*)from \.\. import ", r"\1from orthopost import ", src, flags=re.M)
    return re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)


def load(commit: str = NUMPY_LAW):
    name = "timing_baseline_" + commit[:10]
    if name in sys.modules:
        return sys.modules[name]
    files = subprocess.run(["git", "ls-tree", "--name-only", commit, "orthopost/timing/"],
                           cwd=ROOT, check=True, capture_output=True, text=True).stdout.split()
    folder = tempfile.mkdtemp(prefix="timing-baseline-")
    pkg = os.path.join(folder, name)
    os.mkdir(pkg)
    for path in files:
        if not path.endswith(".py"):
            continue
        src = subprocess.run(["git", "show", f"{commit}:{path}"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
        with open(os.path.join(pkg, os.path.basename(path)), "w") as out:
            out.write(_rewrite(src))
    sys.path.insert(0, folder)
    return importlib.import_module(name)
