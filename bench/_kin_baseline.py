"""densify and the kinematics stage as they were at a given commit, importable beside today's.

``load(commit)`` reads ``orthopost/densify.py`` (and ``orthopost/_densify_kernels.py``
where the commit has it) and ``orthopost/kinematics/*.py`` of that commit with ``git show`` into a temporary package (imports of the rest
of orthopost pointed at today's package) and returns ``(densify_module,
kinematics_package)``.  For same-run before/after ratios in
bench/bench_kinematics.py only; nothing in orthopost imports it.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: The last commit before the fused kernels (2026-12-12).
BASELINE = "297768e8ca44409fc941a4cbfec132255ac64c9d"


def _show(commit: str, path: str) -> str:
    return subprocess.run(["git", "show", f"{commit}:{path}"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout


def _files(commit: str, folder: str) -> list[str]:
    out = subprocess.run(["git", "ls-tree", "--name-only", f"{commit}:{folder}"], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout
    return [f for f in out.split() if f.endswith(".py")]


def load(commit: str = BASELINE):
    name = "kin_baseline_" + commit[:10]
    if name not in sys.modules:
        folder = tempfile.mkdtemp(prefix="kin-baseline-")
        pkg = os.path.join(folder, name)
        os.makedirs(os.path.join(pkg, "kinematics"))
        open(os.path.join(pkg, "__init__.py"), "w").close()
        # densify and, from the compiled ones on, its kernel module (imported as ._densify_kernels)
        for fn in ("densify.py", "_densify_kernels.py"):
            if fn != "densify.py" and fn not in _files(commit, "orthopost"):
                continue
            src = _show(commit, f"orthopost/{fn}")
            src = re.sub(r"^from \. import ", "from orthopost import ", src, flags=re.M)
            src = re.sub(r"^from \.(?!_densify_kernels)(\w)", r"from orthopost.\1", src,
                         flags=re.M)
            with open(os.path.join(pkg, fn), "w") as f:
                f.write(src)
        for fn in _files(commit, "orthopost/kinematics"):
            src = _show(commit, f"orthopost/kinematics/{fn}")
            src = re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)
            with open(os.path.join(pkg, "kinematics", fn), "w") as f:
                f.write(src)
        sys.path.insert(0, folder)
    return (importlib.import_module(name + ".densify"),
            importlib.import_module(name + ".kinematics"))
