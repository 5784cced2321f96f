"""A SHA-256 digest of every array the simulator keeps, cycle by cycle, over whole days: a check
that a refactor or an optimisation of the kernels changed no bit.

    python scripts/trajectory_digest.py > before.txt      # then change the code, and:
    python scripts/trajectory_digest.py | diff before.txt -

One line per case: both plants, the breakdown models, the merge rules, the override off, dark
signals, both scenarios, the serial (n < 32) and the parallel driver, random greens (dark ones
included) and random active masks. Digests depend on the machine (BLAS, CPU): compare runs of one
machine only.
"""

from __future__ import annotations

import hashlib

import numpy as np

from ramp_env.dynamics import SimConfig, Simulator
from ramp_env.network import paper_network
from ramp_env.scenarios import load_scenario

CASES = (
    ("nominal", SimConfig(), 64), ("nominal", SimConfig(), 1), ("lane-drop", SimConfig(), 40),
    ("nominal", SimConfig(breakdown="deterministic"), 33),
    ("lane-drop", SimConfig(merge="proportional", override_fraction=None), 8),
    ("nominal", SimConfig(metering=False), 5), ("nominal", SimConfig(model="metanet"), 40),
    ("lane-drop", SimConfig(model="metanet"), 3),
)


def digest(scenario: str, config: SimConfig, n: int) -> str:
    """Digest of every row array of a simulator running ``n`` days of ``scenario`` to the end."""
    sim = Simulator(paper_network(), load_scenario(scenario), config, n=n)
    sim.reset([np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(99)
    h = hashlib.sha256()
    cycle = 0
    while not sim.done.all():
        green = rng.uniform(10.0, 45.0, (n, 3))  # below the minimum, above the maximum, dark (>= 40 s)
        active = (rng.random(n) < 0.9) & ~sim.done
        sim.step(green, active if cycle % 3 else (None if not sim.done.any() else ~sim.done))
        for _, a in sorted(sim._row_arrays().items()):
            h.update(np.ascontiguousarray(a).tobytes())
        cycle += 1
    return h.hexdigest()


if __name__ == "__main__":
    for scenario, config, n in CASES:
        print(f"{scenario:10s} {config.model:8s} {config.breakdown:13s} {config.merge:12s} override={config.override_fraction} "
              f"metering={config.metering} n={n:3d} {digest(scenario, config, n)}")
