"""Shared test configuration.

Tests marked ``rs274`` need LinuxCNC's rs274 and tests marked ``node`` need
Node.js with tests/node/node_modules (``.ci/run`` installs both).  Outside CI a
missing program skips those tests with the reason; in CI (``CI`` set) it fails
them, so a missing install step can never pass silently.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples" / "programs"


@functools.cache
def gen_hsm():
    """bench/gen_hsm.py (the CAM-style program generator the tests read) as a module."""
    spec = importlib.util.spec_from_file_location("gen_hsm", ROOT / "bench" / "gen_hsm.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _missing(item) -> str | None:
    if item.get_closest_marker("rs274") and shutil.which("rs274") is None:
        return "LinuxCNC's rs274 is not installed (apt-get install linuxcnc-uspace)"
    if item.get_closest_marker("node"):
        if shutil.which("node") is None:
            return "Node.js is not installed"
        if not (ROOT / "tests" / "node" / "node_modules").is_dir():
            return "tests/node/node_modules is missing (cd tests/node && npm ci)"
    return None


def pytest_runtest_setup(item):
    reason = _missing(item)
    if reason:
        if os.environ.get("CI"):
            pytest.fail(f"required by this test in CI: {reason}")
        pytest.skip(reason)


@pytest.fixture
def samples_dir() -> Path:
    return SAMPLES
