"""What stored numbers depend on besides the code: the machine (CPU, numpy and numba), so that a
bit-for-bit comparison (trajectory digests, shipped references) is made on the machine that stored them."""

from __future__ import annotations

import platform
from pathlib import Path

import numba
import numpy as np


def machine() -> dict[str, str]:
    """The CPU model, architecture, numpy and numba versions of this machine."""
    info = Path("/proc/cpuinfo")
    models = [ln.split(":", 1)[1].strip() for ln in info.read_text().splitlines() if ln.startswith("model name")] \
        if info.exists() else []
    return {"machine": platform.machine(), "cpu": models[0] if models else platform.processor(), "numpy": np.__version__,
            "numba": numba.__version__}
