"""What a benchmark ran on, in one line: ``x86_64 (AMD EPYC), 2 cores, Python 3.11.7``.

The CPU's model is part of it because figures measured on two machines are not comparable (the
same network runs twice as fast on one CPU as on another), and the machines this project runs on
change between sessions. Standard library only.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux; platform.processor() elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def describe() -> str:
    return f"{platform.machine()} ({cpu_model()}), {os.cpu_count()} cores, Python {platform.python_version()}"
