"""Simulator core throughput (cycles/s), one scenario and batches; prints JSON.

    python benchmarks/bench_simulator.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ramp_env.dynamics import SimConfig, Simulator
from ramp_env.network import paper_network
from ramp_env.scenarios import load_scenario


def cycles_per_second(n: int, seconds: float) -> float:
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=n)
    rngs = [np.random.default_rng(i) for i in range(n)]
    green = np.full((n, 3), 20.0)
    sim.reset(rngs)
    sim.step(green)  # compile / warm up
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if sim.done[0]:
            sim.reset(rngs)
        sim.step(green)
        steps += 1
    return steps * n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    args = ap.parse_args()
    out = {f"batch_{n}_scenario_cycles_per_s": round(cycles_per_second(n, args.seconds)) for n in (1, 64, 1024)}
    out["targets"] = {"batch_1_scenario_cycles_per_s": 20000, "batch_1024_scenario_cycles_per_s": 1000000}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
