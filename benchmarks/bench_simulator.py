"""Simulator core throughput (scenario-cycles/s) for 1, 64 and 1024 scenarios per batch; prints JSON.

    python benchmarks/bench_simulator.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import json

from agents.bench import simulator_report

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per case (s)")
    print(json.dumps(simulator_report(ap.parse_args().seconds), indent=2))
