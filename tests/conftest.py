"""Shared test configuration.

Tests marked ``rs274`` need LinuxCNC's rs274 and tests marked ``node`` need
Node.js with tests/node/node_modules (``.ci/run`` installs both).  Outside CI a
missing program skips those tests with the reason; in CI (``CI`` set) it fails
them, so a missing install step can never pass silently.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples" / "programs"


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
