"""densify and the kinematics stage as they were at a given commit, importable beside today's.

``load(commit)`` reads ``orthopost/densify.py`` (and ``orthopost/_densify_kernels.py``
where the commit has it) and ``orthopost/kinematics/*.py`` of that commit with ``git show`` into a temporary package (imports of the rest
of orthopost pointed at today's package) and returns ``(densify_module,
kinematics_package)``.  ``load_chain(commit)`` adds that commit's ``orthopost/checks``
and ``orthopost/geometry/workspace.py`` (the WS001 margin), wired to its kinematics, and
returns ``(densify, kinematics, checks)``: the per-sample chain of a streamed run as it
was.  For same-run before/after ratios in bench/bench_kinematics.py only; nothing in
orthopost imports it.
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


def _write(path: str, src: str) -> None:
    """Write ``src`` unless the file already holds it (numba's cache keys on its mtime)."""
    if os.path.exists(path):
        with open(path) as f:
            if f.read() == src:
                return
    with open(path, "w") as f:
        f.write(src)


def load(commit: str = BASELINE):
    name = "kin_baseline_" + commit[:10]
    if name not in sys.modules:
        # one folder per commit, kept: numba's cache (next to the modules) then holds the
        # commit's compiled kernels for every later process (a fresh folder would compile)
        folder = os.path.join(tempfile.gettempdir(), f"orthopost-kin-baseline-{os.getuid()}",
                              commit[:10])
        pkg = os.path.join(folder, name)
        os.makedirs(os.path.join(pkg, "kinematics"), exist_ok=True)
        _write(os.path.join(pkg, "__init__.py"), "")
        # densify and, from the compiled ones on, its kernel module (imported as ._densify_kernels)
        for fn in ("densify.py", "_densify_kernels.py"):
            if fn != "densify.py" and fn not in _files(commit, "orthopost"):
                continue
            src = _show(commit, f"orthopost/{fn}")
            src = re.sub(r"^from \. import ", "from orthopost import ", src, flags=re.M)
            src = re.sub(r"^from \.(?!_densify_kernels)(\w)", r"from orthopost.\1", src,
                         flags=re.M)
            _write(os.path.join(pkg, fn), src)
        for fn in _files(commit, "orthopost/kinematics"):
            src = _show(commit, f"orthopost/kinematics/{fn}")
            src = re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)
            _write(os.path.join(pkg, "kinematics", fn), src)
        sys.path.insert(0, folder)
    return (importlib.import_module(name + ".densify"),
            importlib.import_module(name + ".kinematics"))


def load_chain(commit: str):
    """``(densify, kinematics, checks)`` of ``commit``: :func:`load`'s two and the checks
    package, whose WS001 margin runs that commit's ``geometry/workspace.py`` on that
    commit's kinematics (the rest of orthopost is today's)."""
    d, k = load(commit)
    name = "kin_baseline_" + commit[:10]
    pkg = os.path.dirname(k.__file__).rsplit(os.sep, 1)[0]
    if name + ".checks" not in sys.modules:
        os.makedirs(os.path.join(pkg, "checks"), exist_ok=True)
        os.makedirs(os.path.join(pkg, "geometry"), exist_ok=True)
        _write(os.path.join(pkg, "geometry", "__init__.py"), "")
        src = _show(commit, "orthopost/geometry/workspace.py")
        src = re.sub(r"^from \.\.kinematics", f"from {name}.kinematics", src, flags=re.M)
        src = re.sub(r"^from \.(\w)", r"from orthopost.geometry.\1", src, flags=re.M)
        for fn in _files(commit, "orthopost/geometry"):
            if fn.startswith("_margin"):  # the commit's own private margin modules
                _write(os.path.join(pkg, "geometry", fn), _show(commit, f"orthopost/geometry/{fn}").replace(
                        "from .._jit", "from orthopost._jit"))
                src = src.replace(f"from orthopost.geometry.{fn[:-3]}", f"from .{fn[:-3]}")
        _write(os.path.join(pkg, "geometry", "workspace.py"), src)
        for fn in _files(commit, "orthopost/checks"):
            src = _show(commit, f"orthopost/checks/{fn}")
            src = re.sub(r"^(\s*)from \.\.geometry\.workspace", rf"\1from {name}.geometry.workspace",
                         src, flags=re.M)
            src = re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)
            src = re.sub(r"^(\s*)from \.\. import", r"\1from orthopost import", src, flags=re.M)
            _write(os.path.join(pkg, "checks", fn), src)
    return d, k, importlib.import_module(name + ".checks")
