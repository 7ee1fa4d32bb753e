"""The one-line description of the machine that every benchmark prints with its figures."""

from __future__ import annotations

import os
import platform

import numpy as np


def describe() -> str:
    """CPU model, core count, Python and numpy versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:  # not Linux: keep what platform knows
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"
