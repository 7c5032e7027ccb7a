"""The machine: an Orthoglide's parameters, loaded from TOML and validated.

>>> from orthopost.machine import default_machine
>>> default_machine().L
310.0
"""

from .load import DEFAULT_MACHINE_FILE, default_machine, load_machine
from .model import SECTIONS, Machine

__all__ = ["Machine", "SECTIONS", "load_machine", "default_machine", "DEFAULT_MACHINE_FILE"]
