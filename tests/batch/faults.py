"""Fault-injecting runners for batch tests (importable, so spawned workers can unpickle them)."""

import os
import time

from orthopost.batch import check_one


def crash_or_hang(path, bo):
    name = os.path.basename(path)
    if name.startswith("crash"):
        os._exit(9)  # the worker dies as a segfault or an OOM kill would
    if name.startswith("hang"):
        time.sleep(3600)
    if name.startswith("raise"):
        raise RuntimeError("boom")
    return check_one(path, bo)
