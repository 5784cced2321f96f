"""A SHA-256 digest of every array the simulator keeps, cycle by cycle, over whole days: a check
that a refactor or an optimisation of the kernels changed no bit.

    python scripts/trajectory_digest.py > before.txt      # then change the code, and:
    python scripts/trajectory_digest.py | diff before.txt -
    python scripts/trajectory_digest.py --write           # store them in tests/fixtures (this machine)

One line per case: both plants, the breakdown models, the merge rules, the override off, dark
signals, both scenarios, the serial (n < 32) and the parallel driver, random greens (dark ones
included) and random active masks. Digests depend on the machine (BLAS, CPU, numpy and numba
versions): compare runs of one machine only. Beside each digest a *checksum*, the sum of every float
row array over the day, moves only in its last bits on another CPU: compared within
:data:`CHECKSUM_RTOL` there. ``--write`` stores both with the machine they come from (:data:`STORED`);
``tests/test_trajectory_digests.py`` compares the digests on that machine, the checksums on any.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from agents.files import write_text
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.plants import CtmParams
from ramp_env.road.provenance import machine
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario

STORED = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "trajectory_digests.json"

#: (label, scenario, configuration, days); the labels name the stored digests.
CASES = (
    ("nominal ctm stochastic priority override=0.8 metering=True n=64", "nominal", SimConfig(), 64),
    ("nominal ctm stochastic priority override=0.8 metering=True n=1", "nominal", SimConfig(), 1),
    ("lane-drop ctm stochastic priority override=0.8 metering=True n=40", "lane-drop", SimConfig(), 40),
    ("nominal ctm deterministic priority override=0.8 metering=True n=33", "nominal", SimConfig(params=CtmParams(breakdown="deterministic")), 33),
    ("lane-drop ctm stochastic proportional override=None metering=True n=8", "lane-drop",
     SimConfig(params=CtmParams(merge="proportional"), override_fraction=None), 8),
    ("nominal ctm stochastic priority override=0.8 metering=False n=5", "nominal", SimConfig(metering=False), 5),
    ("nominal metanet override=0.8 metering=True n=40", "nominal", SimConfig(plant="metanet"), 40),
    ("lane-drop metanet override=0.8 metering=True n=3", "lane-drop", SimConfig(plant="metanet"), 3),
)


#: How far (relative) a case's checksum may move on another machine (the plant's floats move by about 1e-15).
CHECKSUM_RTOL = 1e-9


def digest(scenario: str, config: SimConfig, n: int) -> tuple[str, float]:
    """Digest of every row array of a simulator running ``n`` days of ``scenario`` to the end, and the
    checksum: the sum of its float arrays over every cycle."""
    sim = Simulator(paper_network(), load_scenario(scenario), config, n=n)
    sim.reset([np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(99)
    h = hashlib.sha256()
    cycle, checksum = 0, 0.0
    while not sim.done.all():
        green = rng.uniform(10.0, 45.0, (n, 3))  # below the minimum, above the maximum, dark (>= 40 s)
        active = (rng.random(n) < 0.9) & ~sim.done
        sim.step(green, active if cycle % 3 else (None if not sim.done.any() else ~sim.done))
        for _, a in sorted(sim.row_arrays().items()):
            h.update(np.ascontiguousarray(a).tobytes())
            if np.issubdtype(a.dtype, np.floating):
                checksum += float(np.sum(a, dtype=np.float64))
        cycle += 1
    return h.hexdigest(), checksum


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help=f"store the digests and this machine in {STORED.name}")
    write = ap.parse_args().write
    digests, checksums = {}, {}
    for label, scenario, config, n in CASES:
        digests[label], checksums[label] = digest(scenario, config, n)
        print(f"{label:72s} {digests[label]} {checksums[label]!r}")
    if write:
        write_text(STORED, json.dumps({"note": "bit-for-bit regression: SHA-256 of every simulator row array, cycle by cycle "
                                       "(scripts/trajectory_digest.py); valid on this machine only; the checksums on any "
                                       f"machine within {CHECKSUM_RTOL:g}", "machine": machine(), "digests": digests,
                                       "checksums": checksums}, indent=2) + "\n")
