"""What stored numbers depend on besides the code: the machine (CPU, numpy and numba), so that a
bit-for-bit comparison (trajectory digests, shipped references) is made on the machine that stored them."""

from __future__ import annotations

import platform
from pathlib import Path

import hashlib

import llvmlite.binding as llvm
import numba
import numpy as np


def machine() -> dict[str, str]:
    """The CPU model, architecture, numpy and numba versions of this machine, and the CPU numba compiles
    for: LLVM's name for it and a digest of its enabled features. A virtual machine's model name
    ("AMD EPYC") can stand for several generations whose vector code rounds differently (AVX2 against
    AVX-512), so the name alone does not tell two machines apart."""
    info = Path("/proc/cpuinfo")
    models = [ln.split(":", 1)[1].strip() for ln in info.read_text().splitlines() if ln.startswith("model name")] \
        if info.exists() else []
    features = ",".join(sorted(name for name, on in llvm.get_host_cpu_features().items() if on))
    return {"machine": platform.machine(), "cpu": models[0] if models else platform.processor(), "numpy": np.__version__,
            "numba": numba.__version__, "cpu_target": llvm.get_host_cpu_name(),
            "cpu_features": hashlib.sha256(features.encode()).hexdigest()[:16]}
